#!/usr/bin/env python3
"""librosa timing for `cargo xtask bench-audio --librosa` (benchmark reference only).

Times the same work choreo does for one song, best of --repeat runs after a warm-up (numba
compiles on first use and that is not counted):
  features  MFCC 13 + delta (hop 1837, the integer hop nearest 24 fps at 44.1 kHz), onset
            strength, and beat_track(hop 441) on a float32 44.1 kHz signal already in memory;
  total     librosa.load(FILE, sr=44100) (decode + soxr resample) plus the features.
Prints one JSON object with seconds.
"""
import argparse
import json
import time

import numpy as np
import librosa


def features(y, sr, hop):
    mel = librosa.feature.melspectrogram(y=y, sr=sr, n_fft=2048, hop_length=hop)
    S = librosa.power_to_db(mel)
    mfcc = librosa.feature.mfcc(S=S, n_mfcc=13)
    librosa.feature.delta(mfcc, width=9)
    librosa.onset.onset_strength(y=y, sr=sr, hop_length=hop)
    librosa.beat.beat_track(y=y, sr=sr, hop_length=441)


def best(fn, repeat):
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--audio", required=True, help="raw float32 mono 44.1 kHz samples")
    ap.add_argument("--file", required=True, help="the original song file")
    ap.add_argument("--fps", type=float, default=24.0)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    sr = 44100
    hop = int(round(sr / a.fps))
    y = np.fromfile(a.audio, dtype="<f4")
    features(y[: sr * 10], sr, hop)  # warm-up (numba JIT)
    t_feat = best(lambda: features(y, sr, hop), a.repeat)

    def total():
        yy, _ = librosa.load(a.file, sr=sr, mono=True)
        features(yy, sr, hop)

    t_total = best(total, a.repeat)
    print(json.dumps(dict(features_s=t_feat, total_s=t_total, seconds_of_audio=len(y) / sr, hop=hop)))


if __name__ == "__main__":
    main()
