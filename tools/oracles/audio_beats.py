#!/usr/bin/env python3
"""Beat accuracy oracle (mir_eval) for `cargo xtask beat-eval` (test/report tool only).

For every input `X.f32` (raw float32 mono at 44.1 kHz) the folder must also hold `X.ref.txt`
(ground-truth beat times, one per line) and `X.choreo.txt` (choreo's beats). Prints one JSON
object per input with mir_eval F-measures (70 ms window, beats before 5 s trimmed as in
mir_eval.beat.evaluate) for:
  choreo          the beats choreo found
  librosa_441     librosa.beat.beat_track(y=y, sr=44100, hop_length=441) (choreo's exact setting)
  librosa_default librosa's everyday use: resample to 22050 Hz, beat_track(y=y, sr=22050)
"""
import json
import os
import sys

import numpy as np
import librosa
import mir_eval


def f(ref, est):
    ref = mir_eval.beat.trim_beats(np.asarray(ref, dtype=float))
    est = mir_eval.beat.trim_beats(np.asarray(est, dtype=float))
    return float(mir_eval.beat.f_measure(ref, est, f_measure_threshold=0.07))


def load_txt(path):
    with open(path) as fh:
        return [float(x) for x in fh.read().split()]


def main():
    for path in sys.argv[1:]:
        stem = os.path.splitext(path)[0]
        y = np.fromfile(path, dtype="<f4")
        ref = load_txt(stem + ".ref.txt")
        ours = load_txt(stem + ".choreo.txt")
        _, b441 = librosa.beat.beat_track(y=y, sr=44100, hop_length=441, units="time")
        y22 = librosa.resample(y, orig_sr=44100, target_sr=22050)
        tempo, bdef = librosa.beat.beat_track(y=y22, sr=22050, units="time")
        print(json.dumps(dict(
            name=os.path.basename(stem),
            choreo=f(ref, ours),
            librosa_441=f(ref, b441),
            librosa_default=f(ref, bdef),
            librosa_default_bpm=float(np.atleast_1d(tempo)[0]),
        )), flush=True)


if __name__ == "__main__":
    main()
