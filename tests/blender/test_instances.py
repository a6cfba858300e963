"""The addon's Instance Object option inside a real Blender (3.4, 4.5, 5.0).

    blender -b --factory-startup --python-exit-code 1 -P test_instances.py -- CACHE [CACHE...]
    BPY_VENV/bin/python test_instances.py CACHE [CACHE...]

Each CACHE is a wisp cache with orientations (a real `wisp run` of scenes/blender_spin.json,
points or instanced glb, or a wisp_fixture.py spin cache). It is imported with a cube as the
instance object; at the first, a middle, the last frame (and every frame where all particles
hold one orientation keyframe's target) the evaluated instances must sit on the cache's
positions with its quaternions converted to Z-up (within 1e-4) and scale radius x Instance
Scale. The conversion is written out here as a matrix conjugation, independently of the addon.
Prints one line per test and 'N passed, N failed'; exits 1 when any failed.
"""

import os
import sys
import traceback

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
for _p in (HERE, os.path.normpath(os.path.join(HERE, "..", "..", "blender_addon"))):
    if _p not in sys.path:
        sys.path.insert(0, _p)

import wisp_blender  # noqa: E402
import wisp_fixture as fx  # noqa: E402
from wisp_blender import cache  # noqa: E402

SCALE = 1.7
TOLERANCE = 1e-4
# +Y up (glTF) -> +Z up (Blender) as a rotation matrix: (x, y, z) -> (x, -z, y).
AXES = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def quat_matrices(q):
    """(N, 4) quaternions x, y, z, w -> (N, 3, 3) rotation matrices."""
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1),
    ], axis=1)


def fresh_scene_with_cube():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if getattr(bpy.types, "WISP_OT_import_cache", None) is None:
        wisp_blender.register()
    mesh = bpy.data.meshes.new("Cube")
    cube = bpy.data.objects.new("Cube", mesh)
    # Placed, turned and scaled in the scene: none of it may reach the instances.
    cube.location, cube.rotation_euler, cube.scale = (5.0, 1.0, 0.0), (0.3, 0.2, 0.1), (2.0, 2.0, 2.0)
    bpy.context.scene.collection.objects.link(cube)
    import bmesh

    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=2.0)
    bm.to_mesh(mesh)
    bm.free()
    return bpy.context.scene, cube


def import_with(path, **kw):
    before = set(bpy.data.objects)
    result = bpy.ops.wisp.import_cache(filepath=os.path.join(path, "manifest.json"), **kw)
    assert result == {"FINISHED"}, result
    made = [o for o in bpy.data.objects if o not in before and o.wisp.role == "POINTS"]
    assert len(made) == 1, [o.name for o in made]
    return made[0]


def instances_of(obj):
    """World matrices (N, 4, 4) of the evaluated mesh instances the points object makes (plain
    points come out as one point-cloud instance, which is not counted)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mats = [np.array(inst.matrix_world, np.float64) for inst in depsgraph.object_instances
            if inst.is_instance and inst.parent is not None and inst.parent.original == obj
            and inst.object.type == "MESH"]
    return np.array(mats).reshape(-1, 4, 4)


def match(locations, positions):
    """Index into ``positions`` of each instance location (nearest; must be a bijection)."""
    d = np.linalg.norm(locations[:, None, :] - positions[None, :, :], axis=2)
    order = d.argmin(axis=1)
    assert d[np.arange(len(order)), order].max() < 1e-5, d[np.arange(len(order)), order].max()
    assert len(set(order.tolist())) == len(order), "two instances on one particle"
    return order


def check_frame(obj, manifest, frame, scale):
    """The instances at ``frame`` against the cache's frame; returns the largest rotation error."""
    raw = cache.read_frame(manifest, frame)  # +Y up, as stored
    mats = instances_of(obj)
    assert mats.shape[0] == raw.count, (frame, mats.shape[0], raw.count)
    positions = raw.positions.astype(np.float64) @ AXES.T
    idx = match(mats[:, :3, 3], positions)
    lin = mats[:, :3, :3]
    sizes = np.linalg.norm(lin, axis=1)  # column norms: the scale on each local axis
    want = raw.radius[idx].astype(np.float64) * scale
    np.testing.assert_allclose(sizes, np.repeat(want[:, None], 3, axis=1), rtol=1e-5,
                               err_msg=f"instance scale, frame {frame}")
    rot = lin / sizes[:, None, :]
    # A rotation q of the +Y-up world is C q C^T in Blender's axes.
    expect = AXES @ quat_matrices(raw.orientations[idx]) @ AXES.T
    err = float(np.abs(rot - expect).max())
    assert err < TOLERANCE, f"frame {frame}: rotation differs by {err}"
    return err


def check_colours(obj, manifest, frame):
    """Cd reaches the instances as an instance attribute (read where bpy can: 4.3+)."""
    if not hasattr(obj, "evaluated_geometry"):
        return False
    depsgraph = bpy.context.evaluated_depsgraph_get()
    geometry = obj.evaluated_get(depsgraph).evaluated_geometry()  # must outlive ``cloud``
    cloud = geometry.instances_pointcloud()
    n = len(cloud.points)
    cd = np.empty(n * 4, np.float32)
    cloud.attributes["Cd"].data.foreach_get("color", cd)
    ids = np.empty(n, np.int32)
    cloud.attributes["id"].data.foreach_get("value", ids)
    raw = cache.read_frame(manifest, frame)
    assert raw.ids is not None and n == raw.count, (n, raw.count)
    idx = np.searchsorted(raw.ids, ids)  # a fixed-count cache stores ids in increasing order
    np.testing.assert_array_equal(raw.ids[idx], ids)
    np.testing.assert_array_equal(cd.reshape(n, 4), raw.colors[idx])
    return True


def frames_to_check(manifest):
    """First, middle, last, and the first frame where every orientation is one (a held
    orientation keyframe's target)."""
    picks = {manifest.frame_start, (manifest.frame_start + manifest.frame_end) // 2, manifest.frame_end}
    for info in manifest.frames:
        q = cache.read_frame(manifest, info.frame).orientations
        if info.count > 1 and np.abs(q - q[0]).max() < 1e-6:
            picks.add(info.frame)
            break
    return sorted(picks)


# ---------------------------------------------------------------------------------------
# tests (each takes the cache path and returns a note)


def test_instances_follow_the_cache(path):
    scene, cube = fresh_scene_with_cube()
    manifest = cache.load_manifest(path)
    assert "orientation" in manifest.attributes, "the cache must carry orientation"
    obj = import_with(path, instance_object=cube.name, instance_scale=SCALE)
    assert obj.wisp.instance_object == cube and abs(obj.wisp.instance_scale - SCALE) < 1e-6
    kinds = {n.bl_idname for n in obj.modifiers["wisp instances"].node_group.nodes}
    assert {"GeometryNodeInstanceOnPoints", "GeometryNodeObjectInfo"} <= kinds, kinds
    picks = frames_to_check(manifest)
    errors = []
    for frame in picks + picks[:1]:  # and back to the first: the handler moves them
        scene.frame_set(frame)
        errors.append(check_frame(obj, manifest, frame, SCALE))
    coloured = check_colours(obj, manifest, picks[0])  # the frame last set
    return (f"frames {picks}: largest rotation error {max(errors):.2e}"
            + (", Cd on the instances" if coloured else ", Cd not readable from bpy here"))


def test_settings_change_instances(path):
    scene, cube = fresh_scene_with_cube()
    manifest = cache.load_manifest(path)
    obj = import_with(path)  # no instance object: plain points, no instances
    assert "wisp instances" not in obj.modifiers
    assert instances_of(obj).shape[0] == 0
    obj.wisp.instance_object = cube  # set later, in the panel
    obj.wisp.instance_scale = 0.5
    frame = manifest.frame_end
    scene.frame_set(frame)
    check_frame(obj, manifest, frame, 0.5)
    obj.wisp.instance_object = None  # back to points
    assert not obj.modifiers["wisp instances"].show_viewport
    assert instances_of(obj).shape[0] == 0
    return "panel: set, rescaled, cleared"


def test_cache_gaining_orientation_on_reload(path):
    """Without orientation the copies are unturned; after the cache is rewritten with it,
    Reload rebuilds the node tree and the copies turn. (Uses its own fixture, not ``path``.)"""
    scene, cube = fresh_scene_with_cube()
    import shutil
    import tempfile

    tmp = tempfile.mkdtemp(prefix="wisp-instances-")
    work = os.path.join(tmp, "reload")
    frames = fx.spin_frames()
    fx.write_cache(work, [{k: v for k, v in f.items() if k != "orientations"} for f in frames])
    obj = import_with(work, instance_object=cube.name, instance_scale=2.0)
    scene.frame_set(2)
    mats = instances_of(obj)
    assert mats.shape[0] == len(frames[1]["ids"]), mats.shape
    eye = np.broadcast_to(np.eye(3), (mats.shape[0], 3, 3))
    sizes = np.linalg.norm(mats[:, :3, :3], axis=1)
    np.testing.assert_allclose(mats[:, :3, :3] / sizes[:, None, :], eye, atol=1e-6)
    fx.write_cache(work, frames)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.wisp.reload() == {"FINISHED"}
    err = check_frame(obj, cache.load_manifest(work), 2, 2.0)
    shutil.rmtree(tmp, ignore_errors=True)
    return f"unturned, then turned after Reload (error {err:.1e})"


def test_unknown_instance_object_refused(path):
    fresh_scene_with_cube()
    before = len(bpy.data.objects)
    try:
        result = bpy.ops.wisp.import_cache(filepath=os.path.join(path, "manifest.json"),
                                           instance_object="No Such Object")
    except RuntimeError as err:  # an operator reporting ERROR raises in background mode
        assert "No Such Object" in str(err), err
    else:
        assert result == {"CANCELLED"}, result
    assert len(bpy.data.objects) == before, "a refused import must create nothing"
    return "refused"


TESTS = [test_instances_follow_the_cache, test_settings_change_instances,
         test_cache_gaining_orientation_on_reload, test_unknown_instance_object_refused]


def main(argv):
    if "--" in argv:
        argv = argv[argv.index("--") + 1:]
    elif argv and argv[0].endswith(".py"):
        argv = argv[1:]
    label = "blender-" + bpy.app.version_string.split()[0]
    passed = failed = 0
    try:
        for path in argv:
            path = os.path.abspath(path)
            print(f"{label}: instances of {path}")
            for test in TESTS:
                try:
                    note = test(path)
                except Exception:  # report every failure, then go on
                    failed += 1
                    print(f"FAIL {test.__name__}\n{traceback.format_exc()}")
                else:
                    passed += 1
                    print(f"PASS {test.__name__}: {note}")
    finally:
        # bpy 4.5 as a module hangs at exit while a frame_change_pre handler is registered.
        if getattr(bpy.types, "WISP_OT_import_cache", None) is not None:
            wisp_blender.unregister()
    print(f"{label}: {passed} passed, {failed} failed")
    sys.stdout.flush()
    return 1 if failed or not argv else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
