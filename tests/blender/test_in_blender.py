"""Headless tests of the wisp addon inside a real Blender.

    blender -b --factory-startup --python-exit-code 1 -P test_in_blender.py -- [CACHE]
    BPY_VENV/bin/python test_in_blender.py [CACHE]

CACHE is any wisp cache (a real `wisp run` output or a fixture); without it the fixture
writer makes one whose particle count changes halfway. The render tests always use a fixture
of known shape (a red disc left, a blue disc right). Prints one line per test and a closing
'N passed, N failed, N skipped'; exits 1 when any test failed.
"""

import os
import shutil
import sys
import tempfile
import traceback

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ADDON_PARENT = os.path.normpath(os.path.join(HERE, "..", "..", "blender_addon"))
for p in (HERE, ADDON_PARENT):
    if p not in sys.path:
        sys.path.insert(0, p)

import wisp_blender  # noqa: E402
import wisp_fixture as fx  # noqa: E402
from wisp_blender import cache  # noqa: E402

HANDLER_NAME = "wisp_on_frame_change"


class Skip(Exception):
    """Raised by a test that cannot run here (says why)."""


def wisp_handlers():
    return [h for h in bpy.app.handlers.frame_change_pre if getattr(h, "__name__", "") == HANDLER_NAME]


def ensure_registered():
    if getattr(bpy.types, "WISP_OT_import_cache", None) is None:
        wisp_blender.register()


def fresh_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ensure_registered()
    return bpy.context.scene


def import_points(path, smoke=False):
    """Import through the File > Import operator; returns the points object."""
    before = set(bpy.data.objects)
    result = bpy.ops.wisp.import_cache(filepath=os.path.join(path, "manifest.json"), smoke=smoke)
    assert result == {"FINISHED"}, result
    made = [o for o in bpy.data.objects if o not in before and o.wisp.role == "POINTS"]
    assert len(made) == 1, [o.name for o in made]
    return made[0]


def mesh_arrays(mesh):
    n = len(mesh.vertices)
    co = np.empty(n * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    out = {"co": co.reshape(n, 3)}
    for name, key, width, dtype in (
        ("Cd", "color", 4, np.float32),
        ("pscale", "value", 1, np.float32),
        ("velocity", "vector", 3, np.float32),
        ("id", "value", 1, np.int32),
    ):
        attr = mesh.attributes[name]
        assert attr.domain == "POINT", (name, attr.domain)
        buf = np.empty(n * width, dtype)
        attr.data.foreach_get(key, buf)
        out[name] = buf.reshape(n, width) if width > 1 else buf
    return out


def z_up(v):
    """The axis conversion, written out independently of the addon: (x, y, z) -> (x, -z, y)."""
    v = np.asarray(v, np.float64)
    return np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)


def assert_mesh_holds(obj, manifest, frame):
    raw = cache.read_frame(manifest, frame)  # +Y up, as stored
    got = mesh_arrays(obj.data)
    assert got["co"].shape[0] == raw.count, (frame, got["co"].shape[0], raw.count)
    np.testing.assert_allclose(got["co"], z_up(raw.positions), rtol=0, atol=0, err_msg=f"co, frame {frame}")
    np.testing.assert_array_equal(got["Cd"], raw.colors, err_msg=f"Cd, frame {frame}")
    if raw.velocities is not None:
        np.testing.assert_allclose(got["velocity"], z_up(raw.velocities), atol=0, err_msg=f"velocity {frame}")
    if raw.radius is not None:
        np.testing.assert_array_equal(got["pscale"], raw.radius, err_msg=f"pscale, frame {frame}")
    if raw.ids is not None:
        expect = (raw.ids & 0xFFFFFFFF).astype(np.uint32).view(np.int32)
        np.testing.assert_array_equal(got["id"], expect, err_msg=f"id, frame {frame}")
    assert obj.wisp.loaded_frame == frame and not obj.wisp.last_error, (obj.wisp.loaded_frame, obj.wisp.last_error)


def frames_to_check(manifest):
    """First, last, a middle one, and each frame where the count changes (and the one before)."""
    picks = {manifest.frame_start, manifest.frame_end, (manifest.frame_start + manifest.frame_end) // 2}
    for prev, info in zip(manifest.frames, manifest.frames[1:]):
        if info.count != prev.count:
            picks.update((prev.frame, info.frame))
    return sorted(picks)


# ---------------------------------------------------------------------------------------
# tests


def test_register_installs_one_handler(ctx):
    fresh_scene()
    assert len(wisp_handlers()) == 1, wisp_handlers()
    wisp_blender.unregister()
    wisp_blender.register()
    assert len(wisp_handlers()) == 1, "re-registering must not add a second handler"
    assert hasattr(bpy.types.Object, "wisp")


def test_import_builds_collection_object_nodes_material(ctx):
    scene = fresh_scene()
    manifest = cache.load_manifest(ctx.cache)
    obj = import_points(ctx.cache)
    assert manifest.name in bpy.data.collections, list(bpy.data.collections.keys())
    assert obj.name in bpy.data.collections[manifest.name].objects
    assert obj.type == "MESH" and len(obj.data.edges) == 0 and len(obj.data.polygons) == 0
    mod = obj.modifiers["wisp points"]
    kinds = {n.bl_idname for n in mod.node_group.nodes}
    assert {"GeometryNodeMeshToPoints", "GeometryNodeSetMaterial", "GeometryNodeInputNamedAttribute"} <= kinds, kinds
    mat = next(n for n in mod.node_group.nodes if n.bl_idname == "GeometryNodeSetMaterial").inputs["Material"].default_value
    attr = next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeAttribute")
    assert attr.attribute_name == "Cd"
    assert attr.outputs["Color"].is_linked
    assert (scene.frame_start, scene.frame_end) == (manifest.frame_start, manifest.frame_end)
    assert abs(scene.render.fps / scene.render.fps_base - manifest.fps) < 1e-6
    assert scene.render.use_lock_interface is True
    attrs = obj.data.attributes
    types = {name: attrs[name].data_type for name in ("Cd", "pscale", "velocity", "id")}
    assert types == {"Cd": "FLOAT_COLOR", "pscale": "FLOAT", "velocity": "FLOAT_VECTOR", "id": "INT"}, types


def test_frame_set_loads_exact_positions_and_colours(ctx):
    scene = fresh_scene()
    manifest = cache.load_manifest(ctx.cache)
    obj = import_points(ctx.cache)
    picks = frames_to_check(manifest)
    # Visit out of order and back again: each frame_set must load exactly its frame.
    for frame in picks + picks[::-1]:
        scene.frame_set(frame)
        assert_mesh_holds(obj, manifest, frame)
    ctx.notes.append(f"frames checked {picks} (counts {[manifest.frame_info(f).count for f in picks]})")


def test_count_change_is_followed(ctx):
    scene = fresh_scene()
    manifest = cache.load_manifest(ctx.cache)
    changes = [(a, b) for a, b in zip(manifest.frames, manifest.frames[1:]) if a.count != b.count]
    if not changes:
        raise Skip("the cache has a fixed particle count")
    obj = import_points(ctx.cache)
    before, after = changes[0]
    scene.frame_set(before.frame)
    assert len(obj.data.vertices) == before.count
    scene.frame_set(after.frame)
    assert len(obj.data.vertices) == after.count
    assert_mesh_holds(obj, manifest, after.frame)


def test_frame_offset_and_clamping(ctx):
    scene = fresh_scene()
    manifest = cache.load_manifest(ctx.cache)
    obj = import_points(ctx.cache)
    obj.wisp.frame_offset = 2
    scene.frame_set(manifest.frame_start + 3)
    assert obj.wisp.loaded_frame == manifest.frame_start + 1, obj.wisp.loaded_frame
    assert_mesh_holds(obj, manifest, manifest.frame_start + 1)
    scene.frame_set(manifest.frame_end + 50)  # past the end: hold the last frame
    assert obj.wisp.loaded_frame == manifest.frame_end
    obj.wisp.frame_offset = 0


def test_corrupt_or_missing_frame_keeps_previous(ctx):
    scene = fresh_scene()
    work = os.path.join(ctx.tmp, "damaged")
    shutil.copytree(ctx.cache, work)
    manifest = cache.load_manifest(work)
    if manifest.frame_end - manifest.frame_start < 3:
        raise Skip("needs a cache of at least 4 frames")
    obj = import_points(work)
    f0 = manifest.frame_start
    scene.frame_set(f0)
    assert_mesh_holds(obj, manifest, f0)
    bad = manifest.frame_path(f0 + 1)
    with open(bad, "rb") as fh:
        blob = fh.read()
    with open(bad, "wb") as fh:
        fh.write(blob[: len(blob) // 2])
    os.remove(manifest.frame_path(f0 + 2))

    scene.frame_set(f0 + 1)  # must not raise
    assert "truncated" in obj.wisp.last_error, obj.wisp.last_error
    assert obj.wisp.loaded_frame == f0
    assert_mesh_holds_except_error(obj, manifest, f0)
    scene.frame_set(f0 + 2)
    assert "missing" in obj.wisp.last_error, obj.wisp.last_error
    assert_mesh_holds_except_error(obj, manifest, f0)
    scene.frame_set(f0 + 3)  # a good frame clears the error
    assert_mesh_holds(obj, manifest, f0 + 3)


def assert_mesh_holds_except_error(obj, manifest, frame):
    error = obj.wisp.last_error
    obj.wisp.last_error = ""
    try:
        assert_mesh_holds(obj, manifest, frame)
    finally:
        obj.wisp.last_error = error


def test_panel_settings_reach_nodes_and_material(ctx):
    fresh_scene()
    obj = import_points(ctx.cache)
    from wisp_blender import build

    obj.wisp.radius_scale = 2.5
    mod = obj.modifiers["wisp points"]
    ident = build._input_identifier(mod.node_group, "Radius Scale")
    assert abs(mod[ident] - 2.5) < 1e-6, mod[ident]
    mat = obj.data.materials[0]
    bsdf = mat.node_tree.nodes["wisp_bsdf"]
    obj.wisp.single_color = (0.1, 0.2, 0.3, 1.0)
    obj.wisp.color_source = "SINGLE"
    assert not bsdf.inputs["Base Color"].is_linked
    assert tuple(round(v, 5) for v in bsdf.inputs["Base Color"].default_value) == (0.1, 0.2, 0.3, 1.0)
    obj.wisp.color_source = "CACHE"
    assert bsdf.inputs["Base Color"].is_linked
    # Reload re-reads and succeeds; with the points object active it polls true.
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.wisp.reload() == {"FINISHED"}


def test_bad_cache_reports_instead_of_raising(ctx):
    fresh_scene()
    bad = os.path.join(ctx.tmp, "newer")
    shutil.copytree(ctx.shape, bad)
    path = os.path.join(bad, "manifest.json")
    with open(path, encoding="utf-8") as fh:
        text = fh.read().replace('"format_version": 1', '"format_version": 2')
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    before = len(bpy.data.objects)
    try:
        result = bpy.ops.wisp.import_cache(filepath=path)
    except RuntimeError as err:  # operators that report ERROR raise RuntimeError in background mode
        assert "format_version 2" in str(err), err
    else:
        assert result == {"CANCELLED"}, result
    assert len(bpy.data.objects) == before, "a refused cache must create nothing"


def test_smoke_points_to_volume(ctx):
    scene = fresh_scene()
    obj = import_points(ctx.shape, smoke=True)
    smoke = obj.wisp.smoke_object
    assert smoke is not None and smoke.wisp.role == "SMOKE" and smoke.wisp.source_object == obj
    assert smoke.data == obj.data, "the GN smoke shares the points mesh"
    kinds = {n.bl_idname for n in smoke.modifiers["wisp smoke"].node_group.nodes}
    assert "GeometryNodePointsToVolume" in kinds, kinds
    obj.wisp.smoke_density = 7.0
    mat = next(n for n in smoke.modifiers["wisp smoke"].node_group.nodes
               if n.bl_idname == "GeometryNodeSetMaterial").inputs["Material"].default_value
    # Smoke Density multiplies the normalisation: one puff of the default radius is
    # PUFF_DEPTH thick optically, whatever the particle count.
    from wisp_blender import build

    scale = mat["wisp_density_scale"]
    assert abs(scale - build.PUFF_DEPTH / (2.0 * obj.wisp.smoke_radius)) < 1e-6 * scale, scale
    density = mat.node_tree.nodes["wisp_density"].inputs[1].default_value
    assert abs(density - 7.0 * scale) < 1e-5 * density, (density, scale)
    scene.frame_set(2)
    assert obj.wisp.loaded_frame == 2


def test_smoke_vdb_sequence(ctx):
    if ctx.vdb is None:
        try:
            import pyopenvdb  # noqa: F401
        except ImportError:
            raise Skip("no VDB cache given (--vdb) and pyopenvdb is not importable here") from None
        ctx.vdb = os.path.join(ctx.tmp, "vdb")
        shutil.copytree(ctx.shape, ctx.vdb)
        fx.add_density_vdbs(ctx.vdb)
    scene = fresh_scene()
    obj = import_points(ctx.vdb, smoke=True)
    smoke = obj.wisp.smoke_object
    assert smoke.type == "VOLUME", smoke.type
    assert smoke.wisp.role == "SMOKE" and smoke.wisp.source_object == obj
    assert smoke.data.is_sequence
    # The grids are +Y up like everything in the cache: +90 degrees about X.
    assert abs(smoke.rotation_euler[0] - np.pi / 2) < 1e-6
    assert smoke.material_slots[0].material.node_tree.nodes.get("wisp_volume") is not None
    manifest = cache.load_manifest(ctx.vdb)
    for offset, scene_frame, shown in ((0, 2, 2), (0, 1, 1), (1, 2, 1), (0, 99, manifest.frame_end)):
        obj.wisp.frame_offset = offset
        scene.frame_set(scene_frame)
        grids = smoke.data.grids
        assert grids.load(), grids.error_message
        assert os.path.basename(grids.frame_filepath) == "density_%04d.vdb" % shown, (
            offset, scene_frame, grids.frame_filepath)
        assert "density" in [g.name for g in grids], [g.name for g in grids]
    obj.wisp.frame_offset = 0


def load_png(path):
    img = bpy.data.images.load(path)
    w, h = img.size
    px = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return px.reshape(h, w, 4)[:, :, :3]  # rows bottom-up, as world_to_camera_view's y


def srgb(linear):
    return 1.055 * linear ** (1 / 2.4) - 0.055 if linear > 0.0031308 else 12.92 * linear


def projected_pixels(scene, positions_z_up, w, h):
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    out = []
    for p in positions_z_up:
        v = world_to_camera_view(scene, scene.camera, Vector(p))
        out.append((v.x * w, v.y * h))
    return np.array(out)


def test_render_shows_particles_and_colours(ctx):
    from wisp_blender import render

    out = os.path.join(ctx.tmp, "render")
    code = render.main(["--cache", ctx.shape, "--out", out, "--frames", "1..1",
                        "--size", "96x72", "--samples", "8"])
    assert code == 0, code
    path = os.path.join(out, "frame_0001.png")
    assert os.path.isfile(path), os.listdir(out)
    img = load_png(path)
    h, w, _ = img.shape
    assert (w, h) == (96, 72)
    scene = bpy.context.scene
    data = cache.read_frame(cache.load_manifest(ctx.shape), 1).to_z_up()
    uv = projected_pixels(scene, data.positions, w, h)
    background = srgb(render.BACKGROUND[0])

    # Far from every projected particle (6 px; a particle is ~2 px across): the world colour.
    yy, xx = np.mgrid[0:h, 0:w]
    centers = np.stack([xx.ravel() + 0.5, yy.ravel() + 0.5], axis=1)
    dist = np.min(np.linalg.norm(centers[:, None, :] - uv[None, :, :], axis=2), axis=1).reshape(h, w)
    far = dist > 6.0
    assert far.sum() > 0.4 * w * h, far.sum()
    err = np.abs(img[far] - background).max()
    assert err <= 1.5 / 255, f"far pixels differ from the background by {err * 255:.1f}/255"

    # Where particles project: not the background, and red on the red disc, blue on the blue.
    red = data.colors[:, 0] > data.colors[:, 2]
    for mask, channel, other, name in ((red, 0, 2, "red"), (~red, 2, 0, "blue")):
        cols = np.clip(uv[mask].astype(int), 0, [w - 1, h - 1])
        px = img[cols[:, 1], cols[:, 0]]
        differs = np.abs(px - background).max(axis=1) > 0.1
        assert differs.mean() > 0.9, f"{name}: only {differs.mean():.0%} of particle pixels differ from the background"
        assert (px[:, channel] > px[:, other] + 0.15).mean() > 0.9, f"{name} disc is not {name}: {px.mean(axis=0)}"
    ctx.notes.append(f"render: {far.sum()} far pixels within {err * 255:.2f}/255 of the background")


def test_render_smoke(ctx):
    from wisp_blender import render

    out = os.path.join(ctx.tmp, "render_smoke")
    code = render.main(["--cache", ctx.shape, "--out", out, "--frames", "1..1",
                        "--size", "96x72", "--samples", "8", "--smoke"])
    assert code == 0, code
    plain = load_png(os.path.join(ctx.tmp, "render", "frame_0001.png"))
    smoky = load_png(os.path.join(out, "frame_0001.png"))
    diff = np.abs(smoky - plain).max(axis=2)
    # The volume around the discs changes pixels; the picture's corners stay background.
    assert (diff > 0.05).sum() > 50, (diff > 0.05).sum()
    for y, x in ((0, 0), (0, -1), (-1, 0), (-1, -1)):
        assert diff[y, x] < 2 / 255, (y, x, diff[y, x])


def test_render_looks_and_cameras(ctx):
    """Every look renders something; --eye/--look-at place the camera (wisp space, +Y up);
    --camera-from appends a camera saved in a .blend; --motion-blur turns Cycles' blur on."""
    from wisp_blender import render

    from mathutils import Vector

    blend = os.path.join(ctx.tmp, "cams.blend")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    data = bpy.data.cameras.new("Placed")
    placed = bpy.data.objects.new("Placed", data)
    center = Vector(cache.load_manifest(ctx.shape).bounds.to_z_up().center)
    where = center + Vector((0.3, -4.0, 0.6))
    placed.location = where
    placed.rotation_euler = (center - where).to_track_quat("-Z", "Y").to_euler()
    bpy.context.scene.collection.objects.link(placed)
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    background = srgb(render.BACKGROUND[0])
    for look, extra in (
        ("sand", []),
        ("glow", ["--motion-blur", "0.5"]),
        ("points", ["--eye=0.1,0.5,3", "--look-at=0,0.5,0", "--fov", "30"]),
        ("points", ["--camera-from", blend + ":Placed"]),
    ):
        out = os.path.join(ctx.tmp, "look_" + look + str(len(extra)))
        code = render.main(["--cache", ctx.shape, "--out", out, "--frames", "1..1", "--size", "48x36",
                            "--samples", "2", "--look", look] + extra)
        assert code == 0, (look, extra, code)
        img = load_png(os.path.join(out, "frame_0001.png"))
        drawn = (np.abs(img - background).max(axis=2) > 0.1).mean()
        assert drawn > 0.01, (look, extra, drawn)
        scene = bpy.context.scene
        if "--eye=0.1,0.5,3" in extra:
            assert np.allclose(tuple(scene.camera.location), (0.1, -3.0, 0.5), atol=1e-5)
        if "--camera-from" in extra:
            assert scene.camera.name.startswith("Placed"), scene.camera.name
            assert np.allclose(tuple(scene.camera.location), tuple(where), atol=1e-5)
        if "--motion-blur" in extra:
            assert scene.render.use_motion_blur and abs(scene.render.motion_blur_shutter - 0.5) < 1e-6


def test_render_rejects_bad_arguments(ctx):
    from wisp_blender import render

    code = render.main(["--cache", ctx.shape, "--out", os.path.join(ctx.tmp, "r"), "--frames", "5..9"])
    assert code == 2, code
    code = render.main(["--cache", os.path.join(ctx.tmp, "nope"), "--out", os.path.join(ctx.tmp, "r")])
    assert code == 2, code
    code = render.main(["--cache", ctx.shape, "--out", os.path.join(ctx.tmp, "r"),
                        "--camera-from", os.path.join(ctx.tmp, "none.blend")])
    assert code == 2, code


def test_unregister_removes_handler_and_classes(ctx):
    ensure_registered()
    assert len(wisp_handlers()) == 1
    wisp_blender.unregister()
    assert wisp_handlers() == [], wisp_handlers()
    assert getattr(bpy.types, "WISP_OT_import_cache", None) is None
    assert getattr(bpy.types, "WISP_PT_cache", None) is None
    assert not hasattr(bpy.types.Object, "wisp")


TESTS = [
    test_register_installs_one_handler,
    test_import_builds_collection_object_nodes_material,
    test_frame_set_loads_exact_positions_and_colours,
    test_count_change_is_followed,
    test_frame_offset_and_clamping,
    test_corrupt_or_missing_frame_keeps_previous,
    test_panel_settings_reach_nodes_and_material,
    test_bad_cache_reports_instead_of_raising,
    test_smoke_points_to_volume,
    test_smoke_vdb_sequence,
    test_render_shows_particles_and_colours,
    test_render_smoke,
    test_render_looks_and_cameras,
    test_render_rejects_bad_arguments,
    test_unregister_removes_handler_and_classes,
]


class Context:
    def __init__(self, cache_dir, tmp, vdb):
        self.cache = cache_dir
        self.tmp = tmp
        self.vdb = vdb
        self.shape = os.path.join(tmp, "shape")
        self.notes = []


def main(argv):
    if "--" in argv:
        argv = argv[argv.index("--") + 1 :]
    elif argv and argv[0].endswith(".py"):  # python test_in_blender.py CACHE (bpy module)
        argv = argv[1:]
    else:  # blender ... -P test_in_blender.py with nothing after --
        argv = []
    import argparse

    parser = argparse.ArgumentParser(prog="test_in_blender.py")
    parser.add_argument("cache", nargs="?", help="a wisp cache (default: a fixture)")
    parser.add_argument("--vdb", help="a cache with VDB density grids (formats.vdb.density)")
    args = parser.parse_args(argv)
    tmp = tempfile.mkdtemp(prefix="wisp-blender-test-")
    label = f"Blender {bpy.app.version_string}"
    passed = failed = skipped = 0
    try:
        if args.cache:
            cache_dir = os.path.abspath(args.cache)
        else:
            cache_dir = os.path.join(tmp, "anim")
            fx.write_cache(cache_dir, fx.anim_frames(empty_last=True))
        fx.write_cache(os.path.join(tmp, "shape"), fx.shape_frames())
        ctx = Context(cache_dir, tmp, os.path.abspath(args.vdb) if args.vdb else None)
        print(f"{label}: testing with cache {cache_dir}")
        for test in TESTS:
            try:
                test(ctx)
            except Skip as why:
                skipped += 1
                print(f"SKIP {test.__name__}: {why}")
            except Exception:  # report every failure, then go on with the next test
                failed += 1
                print(f"FAIL {test.__name__}\n{traceback.format_exc()}")
            else:
                passed += 1
                print(f"PASS {test.__name__}")
        for note in ctx.notes:
            print(f"     {note}")
    finally:
        # bpy 4.5 as a module hangs at exit while a frame_change_pre handler is registered.
        if getattr(bpy.types, "WISP_OT_import_cache", None) is not None:
            wisp_blender.unregister()
        shutil.rmtree(tmp, ignore_errors=True)
    tag = "blender-" + bpy.app.version_string.split()[0]
    print(f"{tag}: {passed} passed, {failed} failed, {skipped} skipped")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
