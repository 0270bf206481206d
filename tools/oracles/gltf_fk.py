#!/usr/bin/env python3
"""Reads a GLB with pygltflib (an implementation independent of choreo's writer), plays its
first animation key by key with its own forward kinematics and skinning, and writes what it
finds as JSON, for choreo's export tests.

  gltf_fk.py IN.glb OUT.json

OUT.json: {"joints": [node names of the skin], "frames": [[[x, y, z] world position of each
skin joint] per key], "times": [key times, s], "skin_reach_m": the largest distance of a
skinned vertex from its joint's bones (the segments from the joint to its child joints, or
the joint itself for a leaf), checked every 10th key: the body's radius plus, at a leaf, its
end's length when the skin follows the skeleton, metres off when it does not}.
"""
import json
import sys

import numpy as np
from pygltflib import GLTF2

COMPONENTS = {5126: np.float32, 5123: np.uint16, 5125: np.uint32, 5121: np.uint8}
WIDTH = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def accessor(gltf, blob, index):
    a = gltf.accessors[index]
    view = gltf.bufferViews[a.bufferView]
    start = (view.byteOffset or 0) + (a.byteOffset or 0)
    dtype = COMPONENTS[a.componentType]
    count = a.count * WIDTH[a.type]
    data = np.frombuffer(blob, dtype=dtype, count=count, offset=start)
    return data.reshape(a.count, WIDTH[a.type])


def quat_matrix(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def main():
    src, out = sys.argv[1], sys.argv[2]
    gltf = GLTF2().load(src)
    blob = gltf.binary_blob()
    skin = gltf.skins[0]
    nodes = gltf.nodes
    parent = {c: i for i, n in enumerate(nodes) for c in (n.children or [])}
    anim = gltf.animations[0]
    tracks = {}
    times = None
    for ch in anim.channels:
        s = anim.samplers[ch.sampler]
        t = accessor(gltf, blob, s.input)[:, 0]
        times = t if times is None else times
        tracks[(ch.target.node, ch.target.path)] = accessor(gltf, blob, s.output)
    ibm = accessor(gltf, blob, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    mesh_node = next(n for n in nodes if n.mesh is not None)
    prim = gltf.meshes[mesh_node.mesh].primitives[0]
    verts = accessor(gltf, blob, prim.attributes.POSITION)
    vjoint = accessor(gltf, blob, prim.attributes.JOINTS_0)[:, 0]

    def world(k):
        mats = {}

        def get(i):
            if i in mats:
                return mats[i]
            n = nodes[i]
            tr = tracks.get((i, "translation"))
            ro = tracks.get((i, "rotation"))
            m = np.eye(4)
            m[:3, :3] = quat_matrix(ro[k] if ro is not None else np.array(n.rotation or [0, 0, 0, 1]))
            m[:3, 3] = tr[k] if tr is not None else np.array(n.translation or [0, 0, 0])
            mats[i] = (get(parent[i]) @ m) if i in parent else m
            return mats[i]

        return [get(j) for j in skin.joints]

    frames, skin_error = [], 0.0
    children = {j: [c for c in (nodes[j].children or []) if c in skin.joints] for j in skin.joints}
    for k in range(len(times)):
        w = world(k)
        pos = [m[:3, 3].tolist() for m in w]
        frames.append(pos)
        if k % 10:
            continue
        # Skinning: each vertex by its one joint, then its distance from that joint's bones.
        jm = np.array([w[i] @ ibm[i] for i in range(len(w))])
        for v, ji in zip(verts, vjoint):
            p = (jm[ji] @ np.append(v, 1.0))[:3]
            a = w[ji][:3, 3]
            # Farthest the body reaches from a joint: its radius, around any of its bones or
            # around the joint itself (caps, end sites).
            ends = [w[skin.joints.index(c)][:3, 3] for c in children[skin.joints[ji]]]
            best = np.linalg.norm(p - a)
            for b in ends:
                ab = b - a
                if np.dot(ab, ab) < 1e-12:
                    continue
                s = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0, 1)
                best = min(best, np.linalg.norm(p - (a + s * ab)))
            skin_error = max(skin_error, best)
    with open(out, "w") as fh:
        json.dump({
            "joints": [nodes[j].name for j in skin.joints],
            "frames": frames,
            "times": [float(t) for t in times],
            "skin_reach_m": float(skin_error),
        }, fh)


main()
