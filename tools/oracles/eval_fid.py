#!/usr/bin/env python3
"""Oracle for choreo-eval's FID: the reference `calculate_frechet_distance` (pytorch-fid,
as used by FACT/Bailando/EDGE) with scipy.linalg.sqrtm.

Usage: eval_fid.py INPUT.json  ->  prints {"fid": ..., "fid_sqrtm_eps": ...}
INPUT.json = {"a": [[...], ...], "b": [[...], ...]} (rows = samples).
"""
import json
import sys

import numpy as np
from scipy import linalg


def calculate_frechet_distance(mu1, sigma1, mu2, sigma2, eps=1e-6):
    diff = mu1 - mu2
    covmean, _ = linalg.sqrtm(sigma1.dot(sigma2), disp=False)
    if not np.isfinite(covmean).all():
        offset = np.eye(sigma1.shape[0]) * eps
        covmean = linalg.sqrtm((sigma1 + offset).dot(sigma2 + offset))
    if np.iscomplexobj(covmean):
        covmean = covmean.real
    return float(diff.dot(diff) + np.trace(sigma1) + np.trace(sigma2) - 2 * np.trace(covmean))


def main():
    with open(sys.argv[1]) as f:
        data = json.load(f)
    a = np.asarray(data["a"], dtype=np.float64)
    b = np.asarray(data["b"], dtype=np.float64)
    fid = calculate_frechet_distance(
        a.mean(axis=0), np.cov(a, rowvar=False), b.mean(axis=0), np.cov(b, rowvar=False)
    )
    print(json.dumps({"fid": fid}))


if __name__ == "__main__":
    main()
