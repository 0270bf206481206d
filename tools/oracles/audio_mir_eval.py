#!/usr/bin/env python3
"""mir_eval oracle for choreo_audio::beat_eval and beat_continuity (test reference only).

Reads JSON from stdin: a list of cases, each {"reference": [...], "estimated": [...]} plus
either "window": 0.07 (mir_eval.beat.f_measure, printed as a float) or "metric": "continuity"
with optional "phase_threshold" / "period_threshold" (default 0.175; mir_eval.beat.continuity,
printed as the list [CMLc, CMLt, AMLc, AMLt]). Prints a JSON list, one entry per case
(no trimming).
"""
import json
import sys
import warnings

import numpy as np
import mir_eval


def main():
    cases = json.load(sys.stdin)
    out = []
    for c in cases:
        ref = np.asarray(c["reference"], dtype=float)
        est = np.asarray(c["estimated"], dtype=float)
        if c.get("metric") == "continuity":
            with warnings.catch_warnings():
                # Empty and one-beat lists warn (and score 0); that is what is being tested.
                warnings.simplefilter("ignore")
                scores = mir_eval.beat.continuity(
                    ref,
                    est,
                    continuity_phase_threshold=c.get("phase_threshold", 0.175),
                    continuity_period_threshold=c.get("period_threshold", 0.175),
                )
            out.append([float(s) for s in scores])
        else:
            out.append(float(mir_eval.beat.f_measure(ref, est, f_measure_threshold=c["window"])))
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
