"""Headless tests of the shot setup inside a real Blender: Scene.wisp_setup, export_scene, simulate.

    blender -b --factory-startup --python-exit-code 1 -P test_shot.py -- WISP_BIN
    BPY_VENV/bin/python test_shot.py WISP_BIN

An emitter sphere, a torus target and a turbulence field make a shot; `wisp run` of the exported
scene puts every particle inside the (analytic) torus at the keyframe's end frame, and
wisp.simulate() imports a points object holding that frame there; a group born over frames and
dying exports wisp's emission and lifetime, and its imported frames grow. A simulation cancelled
through the operator's cancel() leaves no cache and no process. Exits 1 when a test failed.
"""

import json
import os
import subprocess
import sys
import tempfile
import time
import traceback

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
for p in (HERE, os.path.normpath(os.path.join(HERE, "..", "..", "blender_addon"))):
    if p not in sys.path:
        sys.path.insert(0, p)

import shot_meshes  # noqa: E402
import wisp_blender  # noqa: E402
from wisp_blender import cache, shot_ops  # noqa: E402

TORUS = dict(center=(0.0, 0.0, 1.0), major=0.8, minor=0.25)
FRAME_START, FRAME_END, KEY_START, KEY_END = 5, 40, 8, 28


def fresh_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if getattr(bpy.types, "WISP_OT_simulate", None) is None:
        wisp_blender.register()
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = FRAME_START, FRAME_END
    scene.render.fps, scene.render.fps_base = 24, 1.0
    return scene


def make_shot(count=500):
    """The issue's shot: emitter sphere, closed torus target, a turbulence field, wisp_setup filled."""
    scene = fresh_scene()
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.3, location=(0.0, 0.0, 2.2))
    emitter = bpy.context.view_layer.objects.active
    bpy.ops.mesh.primitive_torus_add(
        major_radius=TORUS["major"],
        minor_radius=TORUS["minor"],
        major_segments=48,
        minor_segments=12,
        location=TORUS["center"],
    )
    torus = bpy.context.view_layer.objects.active
    bpy.ops.object.effector_add(type="TURBULENCE", location=(0.0, 0.0, 1.0))
    field = bpy.context.view_layer.objects.active.field
    field.strength, field.size = 2.0, 0.5
    setup = scene.wisp_setup
    setup.seed, setup.substeps = 7, 2
    bpy.ops.wisp.shot_add(which="GROUPS")
    group = setup.groups[0]
    group.name, group.count, group.emitter, group.velocity_jitter = "smoke", count, emitter, 0.3
    bpy.ops.wisp.shot_add(which="KEYFRAMES")
    key = setup.keyframes[0]
    key.kind, key.frame_start, key.frame_end, key.target = "BOUNDARY", KEY_START, KEY_END, torus
    assert key.group == "smoke", key.group  # the add operator picks the active group
    return scene


def wisp_bin():
    return os.environ["WISP_BIN"]


def cache_positions(cache_dir, blender_frame):
    manifest = cache.load_manifest(cache_dir)
    return cache.read_frame(manifest, blender_frame - FRAME_START + 1).to_z_up().positions


def evaluated_points(obj):
    """World positions of the points the evaluated object shows (its Geometry Nodes point cloud)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    for inst in depsgraph.object_instances:
        if (
            inst.object.original == obj
            and inst.object.type == "POINTCLOUD"
            or (inst.is_instance and inst.parent and inst.parent.original == obj)
        ):
            data = inst.object.data
            co = np.empty(len(data.points) * 3, np.float32)
            data.points.foreach_get("co", co)
            world = np.array(inst.matrix_world)
            return co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
    raise AssertionError(f"no evaluated point cloud of {obj.name}")


def test_export_then_wisp_run_fills_the_torus(tmp):
    make_shot()
    path = os.path.join(tmp, "shot.json")
    assert bpy.ops.wisp.export_scene(filepath=path) == {"FINISHED"}
    scene = json.load(open(path))
    assert scene["frames"] == FRAME_END - FRAME_START + 1 and scene["fps"] == 24.0
    key = scene["keyframes"][0]["boundary"]
    assert [np.float32(key["start"]), np.float32(key["end"])] == [
        np.float32((KEY_START - FRAME_START) / 24),
        np.float32((KEY_END - FRAME_START) / 24),
    ]
    assert [next(iter(f)) for f in scene["forces"]] == ["gravity", "turbulence"], scene["forces"]
    assert scene["forces"][1]["turbulence"]["frequency"] == 2.0
    run = subprocess.run([wisp_bin(), "run", path, "-q"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    at_end = cache_positions(os.path.join(tmp, "shot"), KEY_END)
    assert len(at_end) == 500
    inside = shot_meshes.inside_torus(at_end, tolerance=0.01, **TORUS)
    assert inside.all(), f"{(~inside).sum()} particles outside the torus"
    before = cache_positions(os.path.join(tmp, "shot"), KEY_START)
    assert not shot_meshes.inside_torus(before, tolerance=0.01, **TORUS).any()
    return at_end


def points_path(_scene):
    (obj,) = [o for o in bpy.data.objects if o.wisp.role == "POINTS"]
    return obj.wisp.cache_path


def test_simulate_imports_then_reloads(tmp, expected):
    scene = make_shot()
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(tmp, "shot.blend"))
    assert bpy.ops.wisp.simulate() == {"FINISHED"}
    cache_dir = os.path.join(tmp, "wisp", "Scene", "Scene")
    assert os.path.samefile(os.path.dirname(bpy.path.abspath(points_path(scene))), cache_dir)
    points = [o for o in bpy.data.objects if o.wisp.role == "POINTS"]
    assert len(points) == 1, points
    assert (scene.frame_start, scene.frame_end) == (FRAME_START, FRAME_END)  # the shot's range is kept
    scene.frame_set(KEY_END)
    np.testing.assert_allclose(evaluated_points(points[0]), expected, atol=1e-5)
    assert shot_meshes.inside_torus(evaluated_points(points[0]), tolerance=0.01, **TORUS).all()
    scene.frame_set(FRAME_START)
    first = cache_positions(cache_dir, FRAME_START)
    np.testing.assert_allclose(evaluated_points(points[0]), first, atol=1e-5)
    scene.wisp_setup.groups[0].count = 300
    assert bpy.ops.wisp.simulate() == {"FINISHED"}
    again = [o for o in bpy.data.objects if o.wisp.role == "POINTS"]
    assert again == points, again  # reloaded, not imported twice
    scene.frame_set(KEY_END)
    assert len(evaluated_points(points[0])) == 300
    assert "simulated" in scene.wisp_setup.status and not scene.wisp_setup.last_error


class OperatorStandIn:
    """What WISP_OT_simulate's methods use of ``self``: background Blender runs no modal loop, so
    the test drives the operator's own _start() and cancel() (what Esc calls) on this."""

    def __init__(self):
        self.reports = []

    def report(self, level, message):
        self.reports.append((level, message))


def child_pids():
    me, out = os.getpid(), []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat") as fh:
                stat = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(stat[1]) == me and stat[0] != "Z":
            out.append(int(pid))
    return out


def test_cancel_through_the_operator_leaves_nothing(tmp):
    scene = make_shot(count=200_000)
    scene.frame_end = 400
    scene.wisp_setup.keyframes[0].frame_end = 390
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(tmp, "cancel.blend"))
    op = OperatorStandIn()
    assert shot_ops.WISP_OT_simulate._start(op, bpy.context), op.reports
    job = op._job
    try:
        deadline = time.time() + 120
        while job.progress() == 0.0 and job.running and time.time() < deadline:
            time.sleep(0.05)
        assert job.running and 0 < job.progress() < 1, job.error_text()
        assert job.proc.pid in child_pids()
        shot_ops.WISP_OT_simulate.cancel(op, bpy.context)
    finally:
        job.cancel()  # a failed assertion must not leave wisp running
    assert job.proc.returncode is not None and job.proc.pid not in child_pids()
    assert op._job is None and "cancelled" in scene.wisp_setup.status, op.reports
    folder = os.path.join(tmp, "wisp", "Scene")
    assert sorted(os.listdir(folder)) == ["Scene.json", "meshes"], os.listdir(
        folder
    )  # no cache, no partial one


def test_missing_binary_is_reported(tmp):
    scene = make_shot(count=10)
    saved = dict(os.environ)
    os.environ["WISP_BIN"] = os.path.join(tmp, "no-such-wisp")
    os.environ["PATH"] = tmp
    try:
        bpy.ops.wisp.simulate()
        raise AssertionError("simulate() without a binary succeeded")
    except RuntimeError as err:
        assert "wisp binary not found" in str(err), err
    finally:
        os.environ.clear()
        os.environ.update(saved)
    assert "WISP_BIN names" in scene.wisp_setup.last_error, scene.wisp_setup.last_error


def test_fields_colliders_and_text_targets_export_valid(tmp):
    scene = make_shot(count=200)
    for kind, strength in (
        ("WIND", 1.0),
        ("VORTEX", 0.5),
        ("FORCE", 1.0),
        ("DRAG", 0.0),
        ("MAGNET", 1.0),
    ):
        bpy.ops.object.effector_add(type=kind, location=(0.0, 0.5, 1.0))
        field = bpy.context.view_layer.objects.active.field
        field.strength, field.flow = strength, 0.5
        if kind == "DRAG":
            field.linear_drag = 0.3
    bpy.ops.mesh.primitive_plane_add(size=8.0, location=(0.0, 0.0, -0.5))
    floor = bpy.context.view_layer.objects.active
    floor.modifiers.new("Collision", "COLLISION")
    floor.collision.damping_factor, floor.collision.friction_factor = 0.4, 0.1
    bpy.ops.object.text_add(location=(0.0, 0.0, 1.0))
    text = bpy.context.view_layer.objects.active
    text.data.body, text.data.extrude = "wisp", 0.05
    key = scene.wisp_setup.keyframes[0]
    key.target = text
    path = os.path.join(tmp, "fields.json")
    assert bpy.ops.wisp.export_scene(filepath=path) == {"FINISHED"}
    data = json.load(open(path))
    kinds = sorted(next(iter(f)) for f in data["forces"])
    # Vortex and Force add their flow as drag; the Drag field is a drag; the magnet is skipped.
    assert kinds == [
        "attractor",
        "drag",
        "drag",
        "drag",
        "gravity",
        "turbulence",
        "vortex",
        "wind",
    ], kinds
    drags = sorted(round(f["drag"]["linear"], 5) for f in data["forces"] if "drag" in f)
    assert drags == [0.3, 0.5, 0.5], drags
    (wind,) = [f["wind"] for f in data["forces"] if "wind" in f]
    np.testing.assert_allclose(
        wind["velocity"], [0.0, 2.0, 0.0], atol=1e-6
    )  # strength 1 / flow 0.5, along local +Z
    (attractor,) = [f["attractor"] for f in data["forces"] if "attractor" in f]
    assert attractor["strength"] == -1.0
    np.testing.assert_allclose(attractor["center"], [0.0, 1.0, -0.5], atol=1e-6)
    (collider,) = data["colliders"]
    assert collider["mesh"]["path"] == "meshes/Plane.ply"
    assert abs(collider["bounce"] - 0.6) < 1e-6 and abs(collider["friction"] - 0.1) < 1e-6
    assert data["keyframes"][0]["boundary"]["shape"]["mesh"]["path"] == "meshes/Text.ply"
    run = subprocess.run([wisp_bin(), "validate", path], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr


def test_emission_and_lifetime_export_and_simulate(tmp):
    scene = make_shot()
    group = scene.wisp_setup.groups[0]
    # Added groups are born over the scene's range until told otherwise.
    assert (group.emission_frame_start, group.emission_frame_end) == (FRAME_START, FRAME_END)
    group.use_emission, group.emission_rate = True, 240.0
    group.emission_frame_start, group.emission_frame_end = FRAME_START + 2, 20
    group.use_lifetime, group.lifetime_frames, group.lifetime_jitter_frames = True, 10.0, 2.0
    path = os.path.join(tmp, "life.json")
    assert bpy.ops.wisp.export_scene(filepath=path) == {"FINISHED"}
    (exported,) = json.load(open(path))["groups"]
    f32 = np.float32
    assert "count" not in exported, exported  # the rate makes it: round(240 * 13 / 24) = 130
    emission, lifetime = exported["emission"], exported["lifetime"]
    assert [emission["rate"], f32(emission["start"]), f32(emission["end"])] == [
        240.0,
        f32(2 / 24),
        f32(15 / 24),
    ]
    assert [f32(lifetime["mean"]), f32(lifetime["jitter"])] == [f32(10 / 24), f32(2 / 24)]
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(tmp, "life.blend"))
    assert bpy.ops.wisp.simulate() == {"FINISHED"}, scene.wisp_setup.last_error
    cache_dir = os.path.join(tmp, "wisp", "Scene", "Scene")
    manifest = cache.load_manifest(cache_dir)
    assert sum(f["births"] for f in manifest.raw["frames"]) == 130 and not manifest.fixed_count
    (points,) = [o for o in bpy.data.objects if o.wisp.role == "POINTS"]
    scene.frame_set(FRAME_START)  # cache frame 1: nobody born yet
    assert len(points.data.vertices) == 0 == manifest.frames[0].count
    later = FRAME_START + 8
    scene.frame_set(later)
    shown = evaluated_points(points)
    assert 0 < len(shown) == manifest.frames[later - FRAME_START].count < 130
    np.testing.assert_allclose(shown, cache_positions(cache_dir, later), atol=1e-5)


def test_unregister_removes_the_shot_setup(_tmp):
    fresh_scene()
    wisp_blender.unregister()
    try:
        for name in ("WISP_OT_simulate", "WISP_OT_export_scene", "WISP_PT_shot", "WISP_UL_groups"):
            assert getattr(bpy.types, name, None) is None, name
        assert not hasattr(bpy.types.Scene, "wisp_setup")
    finally:
        wisp_blender.register()


def main(argv):
    if argv:
        os.environ["WISP_BIN"] = os.path.abspath(argv[0])
    expected = {}
    tests = [
        (
            "export_scene then wisp run fills the torus",
            lambda t: expected.setdefault("end", test_export_then_wisp_run_fills_the_torus(t)),
        ),
        (
            "simulate imports a points object holding that frame, then reloads it",
            lambda t: test_simulate_imports_then_reloads(t, expected["end"]),
        ),
        (
            "force fields, a Collision modifier and a text target export valid",
            test_fields_colliders_and_text_targets_export_valid,
        ),
        (
            "emission and lifetime export, and simulate imports frames that grow",
            test_emission_and_lifetime_export_and_simulate,
        ),
        ("a missing binary is reported", test_missing_binary_is_reported),
        (
            "cancel through the operator leaves no cache and no process",
            test_cancel_through_the_operator_leaves_nothing,
        ),
        ("unregister removes the shot setup", test_unregister_removes_the_shot_setup),
    ]
    failed = 0
    for name, fn in tests:
        with tempfile.TemporaryDirectory(prefix="wisp-shot-") as tmp:
            try:
                fn(tmp)
                print(f"ok   {name}")
            except Exception:  # noqa: BLE001 - every failure is reported, then counted
                failed += 1
                print(f"FAIL {name}")
                traceback.print_exc()
    print(f"{len(tests) - failed} passed, {failed} failed")
    wisp_blender.unregister()
    return 1 if failed else 0


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(args))
