#!/usr/bin/env python3
"""Builds assets/sample-song.flac, choreo's CC0 demo song, from two sonic-pi loops.

The loops come from the Debian package `sonic-pi-samples`, fetched into .data/loops by
scripts/fetch-test-data; /usr/share/doc/sonic-pi-samples/copyright lists both as CC0
(loop_mika: 2013 mika55, freesound 188551; loop_garzul: 2014 Garzul, freesound 213524).
Both last exactly 8.0 s = 16 beats at 120 BPM, so they layer in time: the drum loop plays four
times, the garzul loop joins from the second repeat. 32 s, mono, 44.1 kHz, 16-bit FLAC.

    python3 assets/make-sample-song.py [DATA_DIR]
"""
import os
import sys

import numpy as np
import soundfile as sf

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
data = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("CHOREO_DATA_DIR", os.path.join(root, ".data"))


def loop(name):
    x, sr = sf.read(os.path.join(data, "loops", f"loop_{name}.flac"), dtype="float64")
    assert sr == 44100, f"{name}: {sr} Hz"
    return x.mean(axis=1) if x.ndim == 2 else x


drums, garzul = loop("mika"), loop("garzul")
n = min(len(drums), len(garzul))
repeats = 4
song = np.zeros(n * repeats)
for r in range(repeats):
    seg = slice(r * n, (r + 1) * n)
    song[seg] += drums[:n]
    if r >= 1:
        song[seg] += 0.8 * garzul[:n]
song *= 0.89 / np.max(np.abs(song))  # peak -1 dBFS
out = os.path.join(root, "assets", "sample-song.flac")
tmp = out + ".tmp.flac"
sf.write(tmp, song.astype(np.float32), 44100, subtype="PCM_16")
os.replace(tmp, out)
print(f"{out}: {len(song) / 44100:.1f} s, 120 BPM")
