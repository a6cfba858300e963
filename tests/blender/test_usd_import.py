"""Blender's own USD importer on a wisp USD cache (bpy 4.5 / 5.0).

    BPY_VENV/bin/python test_usd_import.py USD_CACHE [GLB_CACHE]

Imports USD_CACHE's stage with `bpy.ops.wm.usd_import` and checks, at the first, middle and last
frame, that every group's point cloud holds the glb frames' points of GLB_CACHE (default
USD_CACHE) in Blender's Z-up axes (the object's matrix turns the Y-up stage), with their radii
(USD widths / 2) and colours (displayColor, displayOpacity). Prints one line per check and
'N passed, N failed'; exits 1 when any failed.
"""

import json
import os
import re
import sys

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.normpath(os.path.join(HERE, "..", "..", "blender_addon")))

from wisp_blender import cache  # noqa: E402


def attribute(data, name, n, width):
    values = np.zeros(n * width, np.float32)
    if n:
        field = {1: "value", 3: "vector", 4: "color"}[width]
        data.attributes[name].data.foreach_get(field, values)
    return values.reshape(n, width) if width > 1 else values


def imported_frame(objects, frame):
    """Points (world space, Z-up), radii and RGBA of every imported point cloud at `frame`."""
    bpy.context.scene.frame_set(frame)
    graph = bpy.context.evaluated_depsgraph_get()
    parts = []
    for obj in objects:
        data = obj.evaluated_get(graph).data
        n = len(data.points)
        local = attribute(data, "position", n, 3)
        m = np.array(obj.matrix_world, np.float64)
        world = local @ m[:3, :3].T + m[:3, 3]
        rgba = np.concatenate([attribute(data, "displayColor", n, 4)[:, :3],
                               attribute(data, "displayOpacity", n, 1)[:, None]], axis=1)
        parts.append((world, attribute(data, "radius", n, 1), rgba))
    return [np.concatenate([p[i] for p in parts]) for i in range(3)]


def main(argv):
    usd_cache = argv[0]
    glb_cache = argv[1] if len(argv) > 1 else usd_cache
    with open(os.path.join(usd_cache, "manifest.json"), encoding="utf-8") as fh:
        stage = os.path.join(usd_cache, json.load(fh)["formats"]["usd"]["stage"])
    m = cache.load_manifest(glb_cache)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.wm.usd_import(filepath=stage)
    # The groups' prims in stage order (the groups' id order), read from the text stage.
    with open(stage, encoding="utf-8") as fh:
        prims = re.findall(r'def Points "([^"]+)"', fh.read())
    clouds = {o.name: o for o in bpy.data.objects if o.type == "POINTCLOUD"}
    objects = [clouds[p] for p in prims if p in clouds]
    passed = failed = 0

    def report(ok, what):
        nonlocal passed, failed
        print(("ok   " if ok else "FAIL ") + what)
        passed, failed = passed + ok, failed + (not ok)

    report(result == {"FINISHED"} and len(objects) == len(clouds) == len(m.raw["groups"]),
           f"{bpy.app.version_string}: usd_import of {os.path.basename(stage)} gives "
           f"{len(clouds)} point cloud(s) for {len(m.raw['groups'])} group(s)")
    for frame in (m.frame_start, (m.frame_start + m.frame_end) // 2, m.frame_end):
        want = cache.read_frame(m, frame).to_z_up()
        order = np.argsort(want.ids, kind="stable") if want.count else np.zeros(0, int)
        points, radii, rgba = imported_frame(objects, frame)
        same = points.shape == (want.count, 3) and np.allclose(points, want.positions[order], atol=1e-6, rtol=0)
        report(same, f"frame {frame}: {len(points)} points equal the glb frame's {want.count} (Z-up)")
        if want.count and want.radius is not None:
            report(np.allclose(radii, want.radius[order], rtol=1e-6, atol=0), f"frame {frame}: radii = widths / 2")
        if want.count:
            report(np.allclose(rgba, want.colors[order], atol=1e-6), f"frame {frame}: colours and opacity")
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    code = main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
    sys.stdout.flush()
    os._exit(code)  # bpy 4.5 can hang at interpreter exit
