#!/usr/bin/env python3
"""librosa 0.11 oracle for choreo's audio features (test reference only, never shipped).

Each input is a raw little-endian float32 mono file at --sr Hz (choreo's own resampled and
normalised signal, so resampler differences never enter the comparison). For every input
`X.f32` it writes `X.npz` into --out with:

  mel_db  (T, 128) float32  power_to_db(melspectrogram(...)), top_db 80
  mfcc    (T, 13)           librosa.feature.mfcc(S=mel_db, n_mfcc=13)
  delta   (T, 13)           librosa.feature.delta(mfcc, width=9)
  onset   (T,)              onset_strength (aggregate mean) on the feature grid
  beat_onset (Tb,)          onset_strength(aggregate=np.median) at hop 441 (100 fps)
  tempo   ()                librosa.feature.tempo on beat_onset (what beat_track uses)
  beats   (B,) int64        librosa.beat.beat_track(y=y, sr=44100, hop_length=441) frames

Frame grid (--fps): when sr / fps is an integer hop, everything is plain librosa called on y
(`--frames librosa`). For a fractional hop (44100 / 24 = 1837.5) librosa cannot place frames at
k / fps, so `--frames exact` builds the same centred, zero-padded, periodic-Hann frames at
sample round(k * sr / fps) with numpy and hands the power spectrogram to librosa
(melspectrogram(S=...), mfcc(S=...), onset_strength(S=...)); only the framing is ours there.
"""
import argparse
import os
import sys

import numpy as np
import scipy.signal
import librosa

N_FFT = 2048
BEAT_HOP = 441


def exact_power(y, sr, fps):
    n = len(y)
    num = 1 + int(np.floor(n * fps / sr))
    centres = np.floor(np.arange(num) * sr / fps + 0.5).astype(np.int64)
    pad = N_FFT // 2
    yp = np.concatenate([np.zeros(pad, np.float32), y, np.zeros(N_FFT + int(np.ceil(sr / fps)), np.float32)])
    win = scipy.signal.get_window("hann", N_FFT, fftbins=True)
    idx = centres[:, None] + np.arange(N_FFT)[None, :]
    frames = (yp[idx] * win).T  # (n_fft, T), float64 like librosa's window * y
    spec = np.fft.rfft(frames, axis=0).astype(np.complex64)
    return np.abs(spec) ** 2


def analyse(y, sr, fps, mode):
    hop_f = sr / fps
    if mode == "librosa":
        hop = int(round(hop_f))
        assert hop == hop_f, "--frames librosa needs an integer hop"
        mel = librosa.feature.melspectrogram(y=y, sr=sr, n_fft=N_FFT, hop_length=hop)
        onset = librosa.onset.onset_strength(y=y, sr=sr, hop_length=hop)
    else:
        S = exact_power(y, sr, fps)
        mel = librosa.feature.melspectrogram(S=S, sr=sr, n_fft=N_FFT)
        onset = librosa.onset.onset_strength(S=librosa.power_to_db(mel), sr=sr, n_fft=N_FFT, hop_length=hop_f)
    mel_db = librosa.power_to_db(mel)
    mfcc = librosa.feature.mfcc(S=mel_db, n_mfcc=13)
    delta = librosa.feature.delta(mfcc, width=9)
    beat_onset = librosa.onset.onset_strength(y=y, sr=sr, hop_length=BEAT_HOP, aggregate=np.median)
    tempo = librosa.feature.tempo(onset_envelope=beat_onset, sr=sr, hop_length=BEAT_HOP)
    _, beats = librosa.beat.beat_track(y=y, sr=sr, hop_length=BEAT_HOP)
    return dict(
        mel_db=np.ascontiguousarray(mel_db.T, dtype=np.float32),
        mfcc=np.ascontiguousarray(mfcc.T, dtype=np.float32),
        delta=np.ascontiguousarray(delta.T, dtype=np.float32),
        onset=onset.astype(np.float32),
        beat_onset=beat_onset.astype(np.float32),
        tempo=np.float64(np.atleast_1d(tempo)[0]),
        beats=np.asarray(beats, dtype=np.int64),
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("inputs", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--sr", type=int, default=44100)
    ap.add_argument("--fps", type=float, default=100.0)
    ap.add_argument("--frames", choices=["librosa", "exact"], default="librosa")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    for path in a.inputs:
        y = np.fromfile(path, dtype="<f4")
        res = analyse(y, a.sr, a.fps, a.frames)
        name = os.path.splitext(os.path.basename(path))[0]
        np.savez(os.path.join(a.out, name + ".npz"), **res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
