"""Imports a BVH or a GLB into Blender (headless) the way an animator would and writes what the
rig does, as JSON, for choreo's export tests to compare with choreo's own joint positions.

  blender -b --factory-startup --python-exit-code 1 --python blender_import.py -- IN OUT.json

OUT.json: {"fps": scene fps, "frame_end": last scene frame, "joints": [names], "frames": [[[x, y,
z] per joint] per keyed frame] (each bone's head in world space, converted back to the BVH's own y-up
axes), "root_rotation": [3x3 world rotation of the root bone per frame, BVH axes, row-major],
"twist_deg": {bone: largest twist about its own axis over the clip, degrees}}. A BVH joint whose
children all start where it does (a branching joint whose children hang from helpers) has no
direction of its own: Blender makes one up ("zero length bone found"), and its twist about it
means nothing.

Debian's Blender 3.4 importers need two patches, made here at run time (the installed files
are left alone): the BVH importer opens files with mode 'rU', which Python 3.11 removed, and
the glTF importer uses `numpy.bool`, which numpy 1.24 removed.
"""
import builtins
import json
import math
import sys

import numpy

numpy.bool = bool

import bpy  # noqa: E402
import io_anim_bvh.import_bvh as import_bvh  # noqa: E402
from mathutils import Vector  # noqa: E402


def open_without_u(path, mode="r", *args, **kwargs):
    return builtins.open(path, mode.replace("U", ""), *args, **kwargs)


def to_bvh_axes(v):
    # The importer maps BVH (x, y, z) to Blender (x, -z, y) (forward -Z, up Y).
    return [v[0], v[2], -v[1]]


def main():
    argv = sys.argv[sys.argv.index("--") + 1:]
    src, out = argv[0], argv[1]
    if src.lower().endswith(".glb"):
        # glTF is y-up like BVH; the importer applies the same axis map.
        bpy.ops.import_scene.gltf(filepath=src)
    else:
        import_bvh.open = open_without_u
        bpy.ops.import_anim.bvh(
            filepath=src,
            global_scale=1.0,
            frame_start=1,
            use_fps_scale=False,
            update_scene_fps=True,
            update_scene_duration=True,
            rotate_mode="NATIVE",
            axis_forward="-Z",
            axis_up="Y",
        )
    arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    scene = bpy.context.scene
    bones = list(arm.pose.bones)
    root = next(b for b in bones if b.parent is None)
    frames, root_rot = [], []
    twist = {b.name: 0.0 for b in bones}
    # The keyed frames (the importer sets the scene's end one frame past the last key).
    first, last = (round(x) for x in arm.animation_data.action.frame_range)
    for f in range(first, last + 1):
        scene.frame_set(f)
        frames.append([to_bvh_axes(arm.matrix_world @ b.head) for b in bones])
        # The root's turn from its rest pose in world space, then in BVH axes:
        # R_bvh = C^-1 R C, C the BVH-to-Blender axis map; columns are R_bvh applied to e_i.
        posed = (arm.matrix_world @ root.matrix).to_3x3()
        rest = (arm.matrix_world @ root.bone.matrix_local).to_3x3()
        m = posed @ rest.inverted()
        cols = [to_bvh_axes(m @ Vector(v)) for v in ((1, 0, 0), (0, 0, 1), (0, -1, 0))]
        root_rot.append([[cols[c][r] for c in range(3)] for r in range(3)])
        for b in bones:
            # matrix_basis: the pose relative to the rest bone, in bone space (y along the bone).
            q = b.matrix_basis.to_quaternion()
            t = abs(math.degrees(2.0 * math.atan2(q.y, q.w)))
            t = min(t, 360.0 - t)
            twist[b.name] = max(twist[b.name], t)
    with open(out, "w") as fh:
        json.dump(
            {
                "fps": scene.render.fps / scene.render.fps_base,
                "frame_end": scene.frame_end,
                "joints": [b.name for b in bones],
                "frames": frames,
                "root_rotation": root_rot,
                "twist_deg": twist,
            },
            fh,
        )


main()
