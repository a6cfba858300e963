"""Blender's own glTF importer on wisp's instanced glb frames (`output.instance`).

Run inside bpy 4.5 or 5.0 (their importer reads EXT_mesh_gpu_instancing):

    python test_gltf_instancing.py CACHE FRAME...

For each frame, the importer must make one object per particle, each where the
frame's TRANSLATION puts it, turned by its ROTATION and scaled by its SCALE, all
converted from glTF's +Y up to Blender's +Z up. Exits non-zero on the first
mismatch.
"""

import json
import math
import struct
import sys
from pathlib import Path

import bpy
import mathutils


def instances(path):
    """The frame's instance attributes, read straight from the glb."""
    data = Path(path).read_bytes()
    json_len = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + json_len])
    bin_at = 20 + json_len + 8
    node = doc["nodes"][0]
    attrs = node["extensions"]["EXT_mesh_gpu_instancing"]["attributes"]

    def read(name, width):
        acc = doc["accessors"][attrs[name]]
        view = doc["bufferViews"][acc["bufferView"]]
        start = bin_at + view["byteOffset"] + acc.get("byteOffset", 0)
        flat = struct.unpack_from("<%df" % (acc["count"] * width), data, start)
        return [flat[i : i + width] for i in range(0, len(flat), width)]

    return read("TRANSLATION", 3), read("ROTATION", 4), read("SCALE", 3)


def z_up(v):
    """glTF (+Y up) to Blender (+Z up): (x, y, z) -> (x, -z, y)."""
    return mathutils.Vector((v[0], -v[2], v[1]))


def check_frame(path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=str(path))
    translations, rotations, scales = instances(path)
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    assert len(meshes) == len(translations), (len(meshes), len(translations))
    # Match objects to instances by position (the importer's order is its own).
    wanted = {}
    for t, q, s in zip(translations, rotations, scales):
        key = tuple(round(c, 4) for c in z_up(t))
        wanted[key] = (q, s)
    for o in meshes:
        m = o.matrix_world
        key = tuple(round(c, 4) for c in m.to_translation())
        assert key in wanted, f"{path.name}: {o.name} at {key} is no particle's position"
        q, s = wanted[key]
        # The rotation, conjugated into Z-up: vector part as a position, w kept.
        v = z_up(q[:3])
        want = mathutils.Quaternion((q[3], v.x, v.y, v.z))
        got = m.to_quaternion()
        angle = got.rotation_difference(want).angle
        angle = min(angle, 2 * math.pi - angle)  # q and -q are one rotation
        assert angle < 1e-3, f"{path.name}: {o.name} turned {angle} rad off"
        for a, b in zip(m.to_scale(), (s[0], s[2], s[1])):
            assert abs(a - b) < 1e-5 * max(1.0, abs(b)), f"{o.name}: scale {a} vs {b}"
    print(f"ok {path.name}: {len(meshes)} instances placed, turned and scaled as the cache says")


def main():
    args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    cache, frames = Path(args[0]), args[1:]
    for f in frames:
        check_frame(cache / ("frame_%04d.glb" % int(f)))


if __name__ == "__main__":
    main()
