#!/usr/bin/env python3
"""mir_eval oracle for choreo_audio::beat_eval (test reference only).

Reads JSON from stdin: a list of {"reference": [...], "estimated": [...], "window": 0.07};
prints a JSON list of mir_eval.beat.f_measure values (no trimming).
"""
import json
import sys

import numpy as np
import mir_eval


def main():
    cases = json.load(sys.stdin)
    out = []
    for c in cases:
        ref = np.asarray(c["reference"], dtype=float)
        est = np.asarray(c["estimated"], dtype=float)
        out.append(float(mir_eval.beat.f_measure(ref, est, f_measure_threshold=c["window"])))
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
