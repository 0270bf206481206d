#!/usr/bin/env python3
"""Oracle for choreo-eval's Beat Align Scores, the two published formulas verbatim
(numpy + scipy), with the 60 fps constants scaled to the motion's frame rate exactly as
choreo does (order 10 -> round(10 fps/60), sigma 5 -> 5 fps/60, sigma 3 -> 3 fps/60).

FACT/AIST++ (aist_plusplus `motion_peak_onehot` + `alignment_score`) and Bailando
(`calc_db` + `BA`).

Usage: eval_bas.py INPUT.json -> prints per-sequence results as JSON.
INPUT.json = {"fps": 24, "sequences": [{"positions": [T][J][3], "music_beats": [seconds]}]}
"""
import json
import sys

import numpy as np
from scipy.ndimage import gaussian_filter
from scipy.signal import argrelextrema


def fact_beats(joints, order):
    velocity = np.zeros_like(joints, dtype=np.float64)
    velocity[1:] = joints[1:] - joints[:-1]
    envelope = np.sum(np.linalg.norm(velocity, axis=2), axis=1)
    return argrelextrema(envelope, np.less, axis=0, order=order)[0]


def fact_score(music_beat_idxs, motion_beat_idxs, sigma):
    if len(motion_beat_idxs) == 0 or len(music_beat_idxs) == 0:
        return 0.0
    score_all = []
    for m in motion_beat_idxs:
        dists = np.abs(music_beat_idxs - m).astype(np.float64)
        score_all.append(np.exp(-np.min(dists) ** 2 / 2 / sigma**2))
    return float(sum(score_all) / len(score_all))


def bailando_beats(keypoints, sigma):
    kinetic_vel = np.mean(np.sqrt(np.sum((keypoints[1:] - keypoints[:-1]) ** 2, axis=2)), axis=1)
    kinetic_vel = gaussian_filter(kinetic_vel, sigma)
    return argrelextrema(kinetic_vel, np.less)[0]


def bailando_score(music_beats, motion_beats, sigma):
    if len(motion_beats) == 0 or len(music_beats) == 0:
        return 0.0
    ba = 0.0
    for bb in music_beats:
        ba += np.exp(-np.min((motion_beats - bb) ** 2) / 2 / sigma**2)
    return float(ba / len(music_beats))


def main():
    with open(sys.argv[1]) as f:
        data = json.load(f)
    fps = float(data["fps"])
    order = max(1, int(round(10 * fps / 60)))
    sigma_smooth = 5 * fps / 60
    sigma_score = 3 * fps / 60
    out = []
    for seq in data["sequences"]:
        pos = np.asarray(seq["positions"], dtype=np.float64)
        n = pos.shape[0]
        music = np.array(
            [int(round(t * fps)) for t in seq["music_beats"] if t >= 0 and round(t * fps) < n],
            dtype=np.int64,
        )
        fb = fact_beats(pos, order)
        bb = bailando_beats(pos, sigma_smooth)
        out.append(
            {
                "fact_beats": fb.tolist(),
                "bailando_beats": bb.tolist(),
                "bas_fact": fact_score(music, fb, sigma_score),
                "bas_bailando": bailando_score(music, bb, sigma_score),
            }
        )
    print(json.dumps(out))


if __name__ == "__main__":
    main()
