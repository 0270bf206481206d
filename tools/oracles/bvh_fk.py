#!/usr/bin/env python3
"""Independent BVH forward kinematics (numpy + scipy), the oracle for choreo's BVH reader.

Usage: python3 tools/oracles/bvh_fk.py FILE.bvh FRAME [FRAME ...]
Prints JSON {"joints": [names], "frames": {"FRAME": [[x, y, z] per joint]}} in file units.
Conventions: rotation channels compose in listed order as intrinsic rotations
(scipy's upper-case axis sequence), a joint's translation is OFFSET + position channels.
Only for well-formed files (it is a test oracle, not a robust reader).
"""
import json
import sys

import numpy as np
from scipy.spatial.transform import Rotation


def parse(path):
    toks = open(path).read().replace("{", " { ").replace("}", " } ").split()
    joints, stack, i = [], [], 0
    while toks[i] != "MOTION":
        t = toks[i]
        if t in ("ROOT", "JOINT"):
            joints.append({"name": toks[i + 1], "parent": stack[-1] if stack else None,
                           "offset": np.zeros(3), "channels": []})
            stack.append(len(joints) - 1)
            i += 3  # name and "{"
        elif t == "End":
            # End Site { OFFSET x y z }
            i += 8
        elif t == "OFFSET":
            joints[stack[-1]]["offset"] = np.array([float(v) for v in toks[i + 1:i + 4]])
            i += 4
        elif t == "CHANNELS":
            n = int(toks[i + 1])
            joints[stack[-1]]["channels"] = toks[i + 2:i + 2 + n]
            i += 2 + n
        elif t == "}":
            stack.pop()
            i += 1
        else:
            i += 1
    n_frames = int(toks[i + 2])
    data = np.array([float(v) for v in toks[i + 6:]])
    n_ch = sum(len(j["channels"]) for j in joints)
    return joints, data[: n_frames * n_ch].reshape(n_frames, n_ch)


def fk(joints, frame):
    pos, rot, k = [], [], 0
    for j in joints:
        t = j["offset"].copy()
        axes, angles = "", []
        for c in j["channels"]:
            v = frame[k]
            k += 1
            if c.endswith("position"):
                t["XYZ".index(c[0])] += v
            else:
                axes += c[0]
                angles.append(v)
        r = Rotation.from_euler(axes, angles, degrees=True) if axes else Rotation.identity()
        if j["parent"] is None:
            pos.append(t)
            rot.append(r)
        else:
            p = j["parent"]
            pos.append(pos[p] + rot[p].apply(t))
            rot.append(rot[p] * r)
    return pos


def main():
    joints, frames = parse(sys.argv[1])
    out = {"joints": [j["name"] for j in joints], "frames": {}}
    for f in sys.argv[2:]:
        out["frames"][f] = [list(map(float, p)) for p in fk(joints, frames[int(f)])]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
