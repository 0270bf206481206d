#!/usr/bin/env python3
"""Oracle for choreo-eval's AIST++ features and scores: the reference feature code
(`extract_kinetic_features`, `extract_manual_features` of FACT/Bailando/EDGE, EDGE's
`calc_physical_score`, `calculate_avg_distance`) rewritten in numpy with the joint names mapped
to the 17-joint H36M skeleton (toes -> ankles of the same side), the frame time taken from the
motion's fps, and the kinetic window scaled as choreo does (2 frames @ 60 fps). Beat
precision/recall uses mir_eval.util.match_events.

Usage: eval_features.py INPUT.json -> JSON on stdout.
INPUT.json = {"fps": 24, "sequences": [[T][17][3], ...],
              "beat_pairs": [{"reference": [frames], "estimated": [frames]}]}
"""
import json
import sys

import mir_eval
import numpy as np

H36M = ["root", "rhip", "rknee", "rankle", "lhip", "lknee", "lankle", "belly", "chest", "neck",
        "head", "lshoulder", "lelbow", "lwrist", "rshoulder", "relbow", "rwrist"]
ALIAS = {"ltoes": "lankle", "rtoes": "rankle"}
HL = np.linalg.norm(np.array([1.99113488e-01, 2.36807942e-01, -1.80702247e-02])
                    - np.array([4.54445392e-01, 2.21158922e-01, -4.10167128e-02]))
SW = np.linalg.norm(np.array([1.99113488e-01, 2.36807942e-01, -1.80702247e-02])
                    - np.array([-1.91692337e-01, 2.36928746e-01, -1.23055102e-02]))
HW = np.linalg.norm(np.array([5.64076714e-02, -3.23069185e-01, 1.09197125e-02])
                    - np.array([-6.24834076e-02, -3.31302464e-01, 1.50412619e-02]))


def kinetic(positions, fps):
    w = max(1, int(round(2 * fps / 60)))
    dt = 1.0 / fps
    n = len(positions)
    feats = []
    for j in range(positions.shape[1]):
        h = v = a = 0.0
        for i in range(1, n):
            vel = np.zeros(3)
            c = 0
            acc = np.zeros(3)
            ca = 0
            for k in range(i - w, i + w + 1):
                if k - 1 >= 0 and k < n:
                    vel += positions[k, j] - positions[k - 1, j]
                    c += 1
                if k - 1 >= 0 and k + 1 < n:
                    v2 = (positions[k + 1, j] - positions[k, j]) / dt
                    v1 = (positions[k, j] - positions[k - 1, j]) / dt
                    acc += (v2 - v1) / dt
                    ca += 1
            if c:
                vel = vel / (c * dt)
                h += vel[0] ** 2 + vel[2] ** 2
                v += vel[1] ** 2
            if ca:
                a += np.linalg.norm(acc / ca)
        feats += [h / (n - 1), v / (n - 1), a / (n - 1)]
    return feats


class Manual:
    def __init__(self, positions, fps):
        self.p = positions
        self.t = 1
        self.fps = fps

    def pos(self, name, t=None):
        t = self.t if t is None else t
        if name == "y_unit":
            return np.array([0.0, 1.0, 0.0])
        if name == "minus_y_unit":
            return np.array([0.0, -1.0, 0.0])
        if name == "zero":
            return np.zeros(3)
        if name == "y_min":
            return np.array([0.0, np.min(self.p[t, :, 1]), 0.0])
        return self.p[t, H36M.index(ALIAS.get(name, name))]

    def prev(self, name):
        return self.pos(name, self.t - 1)

    def _vel_along(self, j1, p, direction, thr):
        velocity = self.pos(p) - self.pos(j1) - (self.prev(p) - self.prev(j1))
        denom = np.linalg.norm(direction)
        if denom == 0:
            return False
        return np.dot(velocity, direction) / denom * self.fps > thr

    def move(self, j1, j2, j3, j4, thr):
        return self._vel_along(j1, j3, self.pos(j2) - self.pos(j1), thr)

    def nmove(self, j1, j2, j3, j4, thr):
        n = np.cross(self.pos(j3) - self.pos(j1), self.pos(j2) - self.pos(j1))
        return self._vel_along(j1, j4, n, thr)

    def plane(self, j1, j2, j3, j4, thr):
        a = self.pos(j1)
        cross = np.cross(self.pos(j3) - a, self.pos(j2) - a)
        d = np.linalg.norm(cross)
        return d != 0 and np.dot(cross, self.pos(j4) - a) / d > thr

    def nplane(self, j1, j2, j3, j4, thr):
        normal = self.pos(j2) - self.pos(j1)
        d = np.linalg.norm(normal)
        return d != 0 and np.dot(normal, self.pos(j4) - self.pos(j3)) / d > thr

    def angle(self, j1, j2, k1, k2, rng):
        j = self.pos(j2) - self.pos(j1)
        k = self.pos(k2) - self.pos(k1)
        d = np.linalg.norm(j) * np.linalg.norm(k)
        if d == 0:
            return False
        ang = np.degrees(np.arccos(np.clip(np.dot(j, k) / d, -1, 1)))
        return rng[0] < ang < rng[1]

    def fast(self, j, thr):
        return np.linalg.norm(self.pos(j) - self.prev(j)) * self.fps > thr


def manual(positions, fps):
    f = Manual(positions, fps)
    rows = []
    for _ in range(1, len(positions)):
        rows.append([
            f.nmove("neck", "rhip", "lhip", "rwrist", 1.8 * HL),
            f.nmove("neck", "lhip", "rhip", "lwrist", 1.8 * HL),
            f.nplane("chest", "neck", "neck", "rwrist", 0.2 * HL),
            f.nplane("chest", "neck", "neck", "lwrist", 0.2 * HL),
            f.move("belly", "chest", "chest", "rwrist", 1.8 * HL),
            f.move("belly", "chest", "chest", "lwrist", 1.8 * HL),
            f.angle("relbow", "rshoulder", "relbow", "rwrist", [0, 110]),
            f.angle("lelbow", "lshoulder", "lelbow", "lwrist", [0, 110]),
            f.nplane("lshoulder", "rshoulder", "lwrist", "rwrist", 2.5 * SW),
            f.move("lwrist", "rwrist", "rwrist", "lwrist", 1.4 * HL),
            f.move("rwrist", "root", "lwrist", "root", 1.4 * HL),
            f.move("lwrist", "root", "rwrist", "root", 1.4 * HL),
            f.fast("rwrist", 2.5 * HL),
            f.fast("lwrist", 2.5 * HL),
            f.plane("root", "lhip", "ltoes", "rankle", 0.38 * HL),
            f.plane("root", "rhip", "rtoes", "lankle", 0.38 * HL),
            f.nplane("zero", "y_unit", "y_min", "rankle", 1.2 * HL),
            f.nplane("zero", "y_unit", "y_min", "lankle", 1.2 * HL),
            f.nplane("lhip", "rhip", "lankle", "rankle", 2.1 * HW),
            f.angle("rknee", "rhip", "rknee", "rankle", [0, 110]),
            f.angle("lknee", "lhip", "lknee", "lankle", [0, 110]),
            f.fast("rankle", 2.5 * HL),
            f.fast("lankle", 2.5 * HL),
            f.angle("neck", "root", "rshoulder", "relbow", [25, 180]),
            f.angle("neck", "root", "lshoulder", "lelbow", [25, 180]),
            f.angle("neck", "root", "rhip", "rknee", [50, 180]),
            f.angle("neck", "root", "lhip", "lknee", [50, 180]),
            f.plane("rankle", "neck", "lankle", "root", 0.5 * HL),
            f.angle("neck", "root", "zero", "y_unit", [70, 110]),
            f.nplane("zero", "minus_y_unit", "y_min", "rwrist", -1.2 * HL),
            f.nplane("zero", "minus_y_unit", "y_min", "lwrist", -1.2 * HL),
            f.fast("root", 2.3 * HL),
        ])
        f.t += 1
    return np.mean(np.asarray(rows, dtype=np.float64), axis=0).tolist()


def pfc(joint3d, fps):
    dt = 1.0 / fps
    root_v = (joint3d[1:, 0, :] - joint3d[:-1, 0, :]) / dt
    root_a = (root_v[1:] - root_v[:-1]) / dt
    root_a[:, 1] = np.maximum(root_a[:, 1], 0)
    root_a = np.linalg.norm(root_a, axis=-1)
    scaling = root_a.max()
    if scaling == 0:
        return 0.0
    root_a /= scaling
    feet = joint3d[:, [H36M.index("lankle"), H36M.index("rankle")]]
    foot_v = np.linalg.norm(feet[2:, :, [0, 2]] - feet[1:-1, :, [0, 2]], axis=-1) * fps / 30
    return float((foot_v[:, 0] * foot_v[:, 1] * root_a).mean())


def avg_distance(features):
    features = np.asarray(features)
    n = len(features)
    dist = 0.0
    for i in range(n):
        for j in range(i + 1, n):
            dist += np.linalg.norm(features[i] - features[j])
    return float(dist / ((n * n - n) / 2))


def main():
    with open(sys.argv[1]) as f:
        data = json.load(f)
    fps = float(data["fps"])
    seqs = [np.asarray(s, dtype=np.float64) for s in data["sequences"]]
    kin = [kinetic(s, fps) for s in seqs]
    man = [manual(s, fps) for s in seqs]
    prf = []
    for pair in data.get("beat_pairs", []):
        ref = np.asarray(pair["reference"], dtype=np.float64)
        est = np.asarray(pair["estimated"], dtype=np.float64)
        matched = len(mir_eval.util.match_events(ref, est, 2.0)) if len(ref) and len(est) else 0
        prf.append({"matched": matched})
    print(json.dumps({
        "kinetic": kin,
        "manual": man,
        "pfc": [pfc(s, fps) for s in seqs],
        "div_kinetic": avg_distance(kin),
        "beat_matches": prf,
    }))


if __name__ == "__main__":
    main()
