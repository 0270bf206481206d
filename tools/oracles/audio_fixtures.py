#!/usr/bin/env python3
"""Writes the synthetic robustness fixtures of choreo's audio tests into a folder (never
committed: generated at test time; all content is synthetic, so no licence questions).

  clicks_120bpm_stereo.mp3   44.1 kHz, 2 ch, 8 s click train at 120 BPM (libsndfile MP3)
  clicks_120bpm_6ch.wav      48 kHz, 6 ch, 8 s (clicks in the front pair, hum elsewhere)
  clicks_120bpm_8k.wav       8 kHz, mono, 8 s
  clicks_120bpm_96k.flac     96 kHz, 2 ch, 8 s
  clicks_120bpm.aiff         22.05 kHz, mono, 8 s
  clicks_120bpm.ogg          44.1 kHz, 2 ch, 8 s Vorbis
  clicks_120bpm.opus         48 kHz, 2 ch, 8 s Ogg Opus (libsndfile's libopus encoder)
  clicks_120bpm_opus.f32     librosa.load of that Opus file (48 kHz mono float32): the decoder oracle
  silence.wav                44.1 kHz, mono, 10 s of zeros
"""
import os
import sys

import numpy as np
import soundfile as sf


def clicks(sr, secs=8.0, bpm=120.0):
    t = np.arange(int(sr * secs)) / sr
    ph = np.mod(t, 60.0 / bpm)
    burst = np.exp(-ph * 40.0) * np.sin(2 * np.pi * 880.0 * ph)
    return (0.5 * burst + 0.02 * np.sin(2 * np.pi * 220.0 * t)).astype(np.float32)


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    c44 = clicks(44100)
    sf.write(os.path.join(out, "clicks_120bpm_stereo.mp3"), np.stack([c44, c44], 1), 44100, format="MP3")
    c48 = clicks(48000)
    hum = 0.01 * np.sin(2 * np.pi * 100.0 * np.arange(len(c48)) / 48000).astype(np.float32)
    sf.write(os.path.join(out, "clicks_120bpm_6ch.wav"), np.stack([c48, c48, hum, hum, hum, hum], 1), 48000, subtype="PCM_16")
    sf.write(os.path.join(out, "clicks_120bpm_8k.wav"), clicks(8000), 8000, subtype="PCM_16")
    c96 = clicks(96000)
    sf.write(os.path.join(out, "clicks_120bpm_96k.flac"), np.stack([c96, c96], 1), 96000, subtype="PCM_24")
    sf.write(os.path.join(out, "clicks_120bpm.aiff"), clicks(22050), 22050, subtype="PCM_16")
    sf.write(os.path.join(out, "clicks_120bpm.ogg"), np.stack([c44, c44], 1), 44100, format="OGG", subtype="VORBIS")
    opus = os.path.join(out, "clicks_120bpm.opus")
    sf.write(opus, np.stack([c48, c48], 1), 48000, format="OGG", subtype="OPUS")
    import librosa
    y, _ = librosa.load(opus, sr=None, mono=True)
    y.astype(np.float32).tofile(os.path.join(out, "clicks_120bpm_opus.f32"))
    sf.write(os.path.join(out, "silence.wav"), np.zeros(441000, np.float32), 44100, subtype="PCM_16")


if __name__ == "__main__":
    main()
