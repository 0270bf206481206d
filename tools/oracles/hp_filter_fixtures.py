#!/usr/bin/env python3
"""Writes crates/motion/tests/fixtures/hp_filter.json: series and their Hodrick-Prescott
trends from statsmodels (the oracle for choreo_motion::filter::hp_filter).

Run from the workspace root: python3 tools/oracles/hp_filter_fixtures.py
The series are self-made (seeded noise, sine + noise, a random walk and a real-looking joint
trajectory shape), so the fixture has no licence strings attached.
"""
import json
import pathlib

import numpy as np
from statsmodels.tsa.filters.hp_filter import hpfilter

OUT = pathlib.Path(__file__).resolve().parents[2] / "crates/motion/tests/fixtures/hp_filter.json"


def main():
    rng = np.random.default_rng(20240601)
    cases = []
    series = {
        "noise_3": rng.normal(size=3),
        "noise_4": rng.normal(size=4),
        "noise_5": rng.normal(size=5),
        "sine_noise_64": np.sin(np.arange(64) * 0.2) + 0.1 * rng.normal(size=64),
        "random_walk_500": np.cumsum(rng.normal(size=500)),
        "jerky_joint_240": 0.9 + 0.05 * np.sin(np.arange(240) * 2 * np.pi / 48)
        + 0.01 * rng.standard_t(3, size=240),
    }
    for name, y in series.items():
        for lamb in (1.0, 100.0, 1600.0):
            _cycle, trend = hpfilter(y, lamb=lamb)
            cases.append(
                {
                    "name": name,
                    "lambda": lamb,
                    "series": [float(v) for v in y],
                    "trend": [float(v) for v in np.asarray(trend)],
                }
            )
    OUT.parent.mkdir(parents=True, exist_ok=True)
    tmp = OUT.with_suffix(".tmp")
    tmp.write_text(json.dumps({"oracle": "statsmodels.tsa.filters.hp_filter.hpfilter", "cases": cases}))
    tmp.replace(OUT)
    print(f"wrote {len(cases)} cases to {OUT}")


if __name__ == "__main__":
    main()
