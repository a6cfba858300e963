"""bpy-free tests of the shot setup: scene building (setup.py), the Blender force mapping
(forces.py) and the wisp runner (runner.py), against the real `wisp` binary.

    WISP_BIN=target/release/wisp python -m pytest tests/blender/test_setup.py
"""

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "blender_addon"))
sys.path.insert(0, HERE)

import shot_meshes  # noqa: E402
from wisp_blender import cache, forces, runner, setup  # noqa: E402


@pytest.fixture(scope="module")
def wisp_bin():
    path = os.environ.get("WISP_BIN") or os.path.join(ROOT, "target", "release", "wisp")
    assert os.access(
        path, os.X_OK
    ), f"no wisp binary at {path}: cargo build --release -p wisp-cli, or set WISP_BIN"
    return path


def validate(wisp_bin, scene_path):
    return subprocess.run([wisp_bin, "validate", scene_path], capture_output=True, text=True)


# --- axes and time -----------------------------------------------------------------------


def test_z_up_to_y_up_is_the_inverse_of_the_importer():
    p = np.array([[1.0, 2.0, 3.0], [-4.0, 0.5, -6.0]])
    wisp = setup.points_to_y_up(p)
    assert wisp.tolist() == [[1.0, 3.0, -2.0], [-4.0, -6.0, -0.5]]
    assert setup.to_y_up((1, 2, 3)) == [1.0, 3.0, -2.0]
    # The importer's FrameData.to_z_up: wisp (x, y, z) -> Blender (x, -z, y).
    back = cache.FrameData(positions=wisp, colors=np.ones((2, 4), np.float32)).to_z_up()
    np.testing.assert_array_equal(back.positions, p.astype(np.float32))


def test_time_mapping():
    t = setup.Timing(frame_start=10, frame_end=57, fps=24.0)
    assert t.frames == 48
    assert t.time(10) == 0.0 and t.time(34) == 1.0
    assert t.cache_frame(10) == 1 and t.cache_frame(57) == 48


# --- the force mapping --------------------------------------------------------------------


def field(kind, **kw):
    return forces.FieldRecord(name="F", type=kind, **kw)


def test_wind_with_flow_is_blenders_acceleration():
    entries, warn = forces.map_field(field("WIND", strength=3.0, flow=2.0, axis=(0, 0, 2)))
    assert warn is None
    (wind,) = entries
    # Blender: a = strength * dir - flow * v; wisp: a = s (V - v), so s = flow, V = dir * strength / flow.
    assert wind == {"wind": {"velocity": [0.0, 1.5, -0.0], "strength": 2.0}}
    v = np.array([0.3, -0.2, 0.1])
    a_wisp = wind["wind"]["strength"] * (np.array(wind["wind"]["velocity"]) - v)
    a_blender_y_up = 3.0 * np.array([0, 1, 0]) - 2.0 * v
    np.testing.assert_allclose(a_wisp, a_blender_y_up)


def test_wind_without_flow_is_a_constant_push():
    entries, _ = forces.map_field(field("WIND", strength=2.0, flow=0.0, axis=(1, 0, 0)))
    assert entries == [{"buoyancy": {"acceleration": [2.0, 0.0, -0.0]}}]


def test_turbulence_size_is_the_inverse_frequency_and_flow_is_drag():
    entries, _ = forces.map_field(field("TURBULENCE", strength=1.5, size=0.5, seed=7, flow=0.4))
    assert entries == [
        {"turbulence": {"amplitude": 1.5, "frequency": 2.0, "evolution": 0.0, "seed": 7}},
        {"drag": {"linear": 0.4}},
    ]
    with pytest.raises(setup.ExportError, match="'F'.size"):
        forces.map_field(field("TURBULENCE", size=0.0))


def test_vortex_axis_centre_and_falloff():
    entries, _ = forces.map_field(
        field("VORTEX", strength=2.0, location=(1, 2, 3), axis=(0, 0, 5), falloff_power=1.5)
    )
    assert entries == [
        {
            "vortex": {
                "center": [1.0, 3.0, -2.0],
                "axis": [0.0, 1.0, -0.0],
                "strength": 2.0,
                "falloff": 1.5,
            }
        }
    ]
    with pytest.raises(setup.ExportError, match="zero length"):
        forces.map_field(field("VORTEX", axis=(0, 0, 0)))


def test_force_positive_strength_pushes_away_so_the_attractor_is_negative():
    entries, _ = forces.map_field(field("FORCE", strength=4.0, location=(0, -1, 2), falloff_power=2.0))
    assert entries == [{"attractor": {"center": [0.0, 2.0, 1.0], "strength": -4.0, "falloff": 2.0}}]


def test_drag_field_and_unsupported_types():
    entries, _ = forces.map_field(field("DRAG", linear_drag=0.5, quadratic_drag=0.1))
    assert entries == [{"drag": {"linear": 0.5, "quadratic": 0.1}}]
    entries, warn = forces.map_field(field("MAGNET"))
    assert entries == [] and "MAGNET" in warn and "'F'" in warn


def test_gravity_and_collision():
    assert forces.map_gravity(True, (0, 0, -9.81)) == [{"gravity": {"acceleration": [0.0, -9.81, -0.0]}}]
    assert forces.map_gravity(False, (0, 0, -9.81)) == []
    assert forces.map_collision(0.25, 0.6) == (0.75, 0.6)
    assert forces.map_collision(2.0, -1.0) == (0.0, 0.0)


# --- scenes --------------------------------------------------------------------------------

TORUS = dict(center=(0.0, 0.0, 1.0), major=0.8, minor=0.25)


def mesh(name, arrays):
    return setup.MeshData(name=name, vertices=arrays[0], triangles=arrays[1])


def every_kind_shot():
    """One shot using every group field, keyframe kind, force type and a collider."""
    sphere = mesh("Emitter Sphere", shot_meshes.uv_sphere((0, 0, 1.0), 0.3))
    target = mesh("Torus", shot_meshes.torus(**TORUS))
    floor = mesh("Floor", shot_meshes.uv_sphere((0, 0, -5.0), 4.5))
    t = setup.Timing(frame_start=1, frame_end=48, fps=24.0)
    k = setup.KeyframeRecord
    keys = [
        k(
            "BOUNDARY",
            "smoke",
            5,
            30,
            hold_frames=6,
            target=target,
            sampling="BLUE_NOISE",
            assignment="NEAREST",
            scaling="SMOOTH",
            randomness=0.3,
            plausibility=setup.Plausibility(attempts=2, lookahead=4, target=0.5),
        ),
        k("POSITION", "smoke", 37, 44, target=target, assignment="IN_ORDER", select_fraction=0.5),
        k("POSITION", "smoke", 44, 46, scaling="EASE_IN"),
        k("DENSITY", "dust", 2, 20, target=target, select_fraction=0.5),
        k("COLOR", "smoke", 1, 20, color_to=(0.2, 0.4, 1.0, 1.0), randomness=0.5),
        k("ALPHA", "smoke", 20, 40, alpha_to=0.5),
        k("RADIUS", "dust", 20, 40, radius_to=0.02, select_fraction=0.25),
    ]
    fields = [
        field("WIND", strength=1.0, flow=0.5, axis=(1, 0, 0)),
        field("TURBULENCE", strength=1.0, size=0.5),
        field("VORTEX", strength=0.5),
        field("FORCE", strength=-1.0, location=(0, 0, 1)),
        field("DRAG", linear_drag=0.2),
    ]
    force_entries = forces.map_gravity(True, (0, 0, -9.81))
    for f in fields:
        force_entries += forces.map_field(f)[0]
    bounce, friction = forces.map_collision(0.3, 0.2)
    return setup.Shot(
        timing=t,
        seed=5,
        substeps=3,
        groups=[
            setup.GroupRecord(
                "smoke",
                300,
                sphere,
                color=(1, 0.5, 0.2, 1),
                radius=0.02,
                velocity=(0, 0, 1),
                velocity_jitter=0.1,
            ),
            setup.GroupRecord("dust", 200, sphere, fill="SURFACE"),
        ],
        keyframes=keys,
        forces=force_entries,
        colliders=[setup.ColliderRecord(floor, bounce, friction)],
    )


def test_every_field_maps_and_the_scene_validates(tmp_path, wisp_bin):
    path = str(tmp_path / "shot.json")
    scene = setup.write_shot(every_kind_shot(), path)
    result = validate(wisp_bin, path)
    assert result.returncode == 0, result.stderr
    assert (
        scene["frames"] == 48 and scene["fps"] == 24.0 and scene["seed"] == 5 and scene["substeps"] == 3
    )
    smoke, dust = scene["groups"]
    assert smoke["emit"] == {"mesh": {"path": "meshes/Emitter_Sphere.ply", "fill": "volume"}}
    assert dust["emit"] == {"mesh": {"path": "meshes/Emitter_Sphere.ply", "fill": "surface"}}
    assert (
        smoke["velocity"] == [0.0, 1.0, 0.0]
        and smoke["velocity_jitter"] == 0.1
        and smoke["radius"] == 0.02
    )
    boundary = scene["keyframes"][0]["boundary"]
    # Times as wisp reads them (f32): frame F is (F - frame_start) / fps seconds.
    f32 = np.float32
    assert [f32(boundary[k]) for k in ("start", "end", "hold")] == [
        f32(4 / 24),
        f32(29 / 24),
        f32(6 / 24),
    ]
    assert boundary["sampling"] == "blue_noise" and boundary["assignment"] == "nearest"
    assert boundary["scaling"] == "smooth" and boundary["randomness"] == 0.3
    assert boundary["plausibility"] == {
        "attempts": 2,
        "lookahead": 4,
        "accept": 0.5,
        "sigma_d": 0.3,
        "k": 10.0,
        "c": 1.0,
        "target": 0.5,
    }
    position = scene["keyframes"][1]["position"]
    assert position["target"] == {"points": "meshes/Torus_points.ply"} and position["select"] == {
        "fraction": 0.5
    }
    assert scene["keyframes"][2]["position"]["target"] == "initial"
    density = scene["keyframes"][3]["density"]
    assert density["select"] == {"count": 100} and density["targets"][0]["count"] == 100
    assert scene["keyframes"][4]["color"]["to"] == [0.2, 0.4, 1.0, 1.0]
    assert scene["keyframes"][5]["alpha"]["to"] == 0.5 and scene["keyframes"][6]["radius"]["to"] == 0.02
    assert [next(iter(f)) for f in scene["forces"]] == [
        "gravity",
        "wind",
        "turbulence",
        "vortex",
        "attractor",
        "drag",
    ]
    assert scene["colliders"] == [{"mesh": {"path": "meshes/Floor.ply"}, "bounce": 0.7, "friction": 0.2}]
    assert sorted(os.listdir(tmp_path / "meshes")) == [
        "Emitter_Sphere.ply",
        "Floor.ply",
        "Torus.ply",
        "Torus_points.ply",
    ]


def test_numbers_are_written_as_the_f32_wisp_reads_shortest(tmp_path):
    shot = every_kind_shot()
    shot.groups[0].color = tuple(
        np.float32([1.0, 0.45, 0.15, 1.0]).tolist()
    )  # what Blender's props hold
    setup.write_shot(shot, str(tmp_path / "s.json"))
    text = open(tmp_path / "s.json").read()
    assert "0.45," in text and "0.44999998" not in text and "-0.0" not in text
    assert '"start": 0.16666667' in text  # frame 5 at 24 fps


def test_the_same_shot_writes_the_same_bytes(tmp_path):
    a, b = str(tmp_path / "a" / "s.json"), str(tmp_path / "b" / "s.json")
    setup.write_shot(every_kind_shot(), a)
    setup.write_shot(every_kind_shot(), b)
    for rel in ("s.json", "meshes/Torus.ply", "meshes/Torus_points.ply"):
        with open(os.path.join(os.path.dirname(a), rel), "rb") as fa, open(
            os.path.join(os.path.dirname(b), rel), "rb"
        ) as fb:
            assert fa.read() == fb.read(), rel


def test_a_bad_shot_names_the_setting_and_writes_nothing(tmp_path):
    shot = every_kind_shot()
    shot.keyframes[0].target = None
    with pytest.raises(
        setup.ExportError, match=r"keyframes\[0\] \(boundary on 'smoke'\).target: no object set"
    ):
        setup.write_shot(shot, str(tmp_path / "s.json"))
    shot = every_kind_shot()
    shot.keyframes[1].frame_end = shot.keyframes[1].frame_start
    with pytest.raises(setup.ExportError, match=r"keyframes\[1\].*frame_end"):
        setup.write_shot(shot, str(tmp_path / "s.json"))
    assert os.listdir(tmp_path) == []


def boundary_shot(count=400, frames=30, end=24):
    sphere = mesh("Sphere", shot_meshes.uv_sphere((0, 0, 2.0), 0.4))
    target = mesh("Torus", shot_meshes.torus(**TORUS))
    return setup.Shot(
        timing=setup.Timing(frame_start=1, frame_end=frames, fps=24.0),
        seed=3,
        substeps=2,
        groups=[setup.GroupRecord("smoke", count, sphere, velocity_jitter=0.3)],
        keyframes=[setup.KeyframeRecord("BOUNDARY", "smoke", 4, end, target=target)],
        forces=forces.map_field(field("TURBULENCE", strength=2.0, size=0.5))[0]
        + forces.map_gravity(True, (0, 0, -9.81)),
    )


def test_run_puts_every_particle_inside_the_torus_at_the_end_frame(tmp_path, wisp_bin):
    path = str(tmp_path / "shot.json")
    setup.write_shot(boundary_shot(), path)
    subprocess.run([wisp_bin, "run", path, "-q"], check=True)
    manifest = cache.load_manifest(str(tmp_path / "shot"))
    at_end = cache.read_frame(manifest, setup.Timing(1, 30, 24.0).cache_frame(24)).to_z_up().positions
    assert len(at_end) == 400
    assert shot_meshes.inside_torus(at_end, tolerance=0.01, **TORUS).all()
    before = cache.read_frame(manifest, 2).to_z_up().positions
    assert not shot_meshes.inside_torus(before, tolerance=0.01, **TORUS).any()


# --- the runner ----------------------------------------------------------------------------


def test_find_binary_order(tmp_path, monkeypatch, wisp_bin):
    monkeypatch.setenv("WISP_BIN", wisp_bin)
    assert runner.find_binary("") == wisp_bin
    assert runner.find_binary(wisp_bin) == wisp_bin
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("WISP_BIN")
    with pytest.raises(runner.RunnerError, match="no `wisp` on PATH"):
        runner.find_binary("")
    with pytest.raises(runner.RunnerError, match="preferences names '/nope/wisp'"):
        runner.find_binary("/nope/wisp")


def test_job_reports_progress_and_errors(tmp_path, wisp_bin):
    path = str(tmp_path / "shot.json")
    setup.write_shot(boundary_shot(count=50), path)
    job = runner.Job(wisp_bin, path)
    assert job.wait(120) == 0 and job.progress() == 1.0
    scene = json.load(open(path))
    scene["substeps"] = 0
    json.dump(scene, open(path, "w"))
    job = runner.Job(wisp_bin, path)
    assert job.wait(120) == 2
    assert "shot.json: substeps" in job.error_text()


def test_cancel_removes_the_partial_cache(tmp_path, wisp_bin):
    path = str(tmp_path / "shot.json")
    setup.write_shot(boundary_shot(count=200_000, frames=400, end=390), path)
    job = runner.Job(wisp_bin, path, ["--threads", "1"])
    deadline = time.time() + 120
    while job.progress() == 0.0 and time.time() < deadline:
        time.sleep(0.05)
    assert job.running and 0 < job.progress() < 1, job.error_text()
    assert job.cancel() is True
    assert job.proc.returncode != 0
    # Nothing but the scene and its meshes: no cache, no hidden partial folder.
    assert sorted(os.listdir(tmp_path)) == ["meshes", "shot.json"]


def test_the_exported_scene_shards_and_merges_like_one_run(tmp_path, wisp_bin):
    # `wisp farm` runs a scene as --shard I/N jobs and a merge: the exported file must do so as it is.
    path = str(tmp_path / "shot.json")
    setup.write_shot(boundary_shot(count=300, frames=20, end=16), path)
    subprocess.run([wisp_bin, "run", path, "-q", "--out", str(tmp_path / "whole")], check=True)
    for i in (0, 1):
        subprocess.run([wisp_bin, "run", path, "-q", "--shard", f"{i}/2"], check=True)
    shards = sorted(str(p) for p in tmp_path.glob("shot.shard-*-of-2"))
    assert len(shards) == 2, os.listdir(tmp_path)
    subprocess.run([wisp_bin, "merge", *shards, "--out", str(tmp_path / "merged"), "-q"], check=True)
    frames = sorted(p.name for p in (tmp_path / "whole").iterdir() if p.suffix == ".glb")
    assert len(frames) == 20
    for name in frames:
        assert (tmp_path / "whole" / name).read_bytes() == (
            tmp_path / "merged" / name
        ).read_bytes(), name


# --- births and deaths --------------------------------------------------------------------


def life_shot(frames=40, substeps=2, **group):
    """One group born over Blender frames and dying, no forces: frame 1 is Blender frame 1."""
    sphere = mesh("Sphere", shot_meshes.uv_sphere((0, 0, 1.0), 0.4))
    return setup.Shot(
        timing=setup.Timing(frame_start=1, frame_end=frames, fps=24.0),
        seed=9,
        substeps=substeps,
        groups=[setup.GroupRecord("sparks", 100, sphere, velocity_jitter=0.2, **group)],
    )


def manifest_counts(wisp_bin, path):
    subprocess.run([wisp_bin, "run", path, "-q"], check=True)
    manifest = cache.load_manifest(path[: -len(".json")])
    return manifest, [f.count for f in manifest.frames]


def test_emission_and_lifetime_map_to_wisp_seconds(tmp_path, wisp_bin):
    shot = life_shot(
        use_emission=True,
        emission_frame_start=5,
        emission_frame_end=29,
        emission_rate=48.0,
        use_lifetime=True,
        lifetime_frames=12.0,
    )
    jittered = setup.GroupRecord(
        "embers",
        60,
        shot.groups[0].emitter,
        use_emission=True,
        emission_frame_start=1,
        emission_frame_end=13,
        use_lifetime=True,
        lifetime_frames=18.0,
        lifetime_jitter_frames=6.0,
    )
    shot.groups.append(jittered)
    path = str(tmp_path / "life.json")
    scene = setup.write_shot(shot, path)
    sparks, embers = scene["groups"]
    # Frame F is (F - 1) / 24 s; a rate writes no count (wisp makes round(48 * 1.0) = 48).
    assert sparks["emission"] == {"rate": 48.0, "start": 0.16666667, "end": 1.1666666}
    assert "count" not in sparks and sparks["lifetime"] == 0.5
    assert embers["count"] == 60 and embers["emission"] == {"start": 0.0, "end": 0.5}
    assert embers["lifetime"] == {"mean": 0.75, "jitter": 0.25}
    result = validate(wisp_bin, path)
    assert result.returncode == 0, result.stderr
    manifest, counts = manifest_counts(wisp_bin, path)
    assert not manifest.fixed_count and manifest.particle_count == max(counts) < 48 + 60
    assert sum(f["births"] for f in manifest.raw["frames"]) == 48 + 60  # every one born in the run


def test_frame_counts_grow_then_shrink_as_the_law_says(tmp_path, wisp_bin):
    # rate r over [a, b) s, every particle living L s: r * (min(t, b) - max(a, t - L)) alive at t.
    r, a, b, L = 120.0, 0.0, 1.0, 0.5
    shot = life_shot(
        use_emission=True,
        emission_frame_start=1,
        emission_frame_end=25,
        emission_rate=r,
        use_lifetime=True,
        lifetime_frames=12.0,
    )
    path = str(tmp_path / "life.json")
    setup.write_shot(shot, path)
    manifest, counts = manifest_counts(wisp_bin, path)
    times = [(n - 1) / 24 for n in range(1, 41)]
    law = [round(r * max(0.0, min(t, b) - max(a, t - L)), 9) for t in times]
    assert len(counts) == 40
    assert max(abs(c - e) for c, e in zip(counts, law)) <= 2, list(zip(counts, law))
    rising = [c for c, t in zip(counts, times) if t <= L]  # births only: 5 more every frame
    falling = [c for c, t in zip(counts, times) if b <= t <= b + L]  # deaths only
    assert len(rising) == 13 and rising == sorted(set(rising))
    assert len(falling) == 13 and falling == sorted(set(falling), reverse=True) and falling[-1] == 0
    peak = counts.index(max(counts))
    # setup's own reading of the law (what density keyframes count) is wisp's, frame by frame.
    assert [setup.alive_at(shot.groups[0], f, shot) for f in range(1, 41)] == counts
    # The frames are the real thing: the glb of the peak frame holds that many points.
    assert cache.read_frame(manifest, peak + 1).count == counts[peak]


def test_a_density_keyframe_takes_the_particles_alive_at_its_start(tmp_path, wisp_bin):
    shot = life_shot(
        frames=30,
        use_emission=True,
        emission_frame_start=1,
        emission_frame_end=21,
        emission_rate=150.0,
        use_lifetime=True,
        lifetime_frames=20.0,
    )
    target = mesh("Torus", shot_meshes.torus(**TORUS))
    shot.keyframes = [
        setup.KeyframeRecord("DENSITY", "sparks", 9, 24, target=target, select_fraction=0.5)
    ]
    path = str(tmp_path / "life.json")
    scene = setup.write_shot(shot, path)
    density = scene["keyframes"][0]["density"]
    _, counts = manifest_counts(wisp_bin, path)  # the run succeeds: the targets fit the living
    alive = counts[8]  # Blender frame 9 is cache frame 9
    assert 0 < alive < 125
    assert density["select"] == {"count": round(alive / 2)}
    assert density["targets"][0]["count"] == round(alive / 2)


def test_bad_emission_and_lifetime_settings_name_the_setting(tmp_path):
    def fails(match, **group):
        with pytest.raises(setup.ExportError, match=match):
            setup.write_shot(life_shot(**group), str(tmp_path / "s.json"))

    window = dict(use_emission=True, emission_frame_start=1, emission_frame_end=10)
    fails(
        r"groups\[0\] 'sparks'.emission_frame_start: 0 is before",
        **{**window, "emission_frame_start": 0},
    )
    fails(
        r"emission_frame_end: 1 must be after", **{**window, "emission_frame_end": 1, "emission_rate": 5}
    )
    fails(
        r"emission_frame_end: 0.5 is before",
        **{**window, "emission_frame_start": 2, "emission_frame_end": 0.5},
    )
    fails(r"emission_rate: 0.1 per second .* gives no particle", **window, emission_rate=0.1)
    fails(r"lifetime_frames: 0 must be above 0", use_lifetime=True, lifetime_frames=0.0)
    fails(
        r"lifetime_jitter_frames: 5 must be below lifetime_frames 5",
        use_lifetime=True,
        lifetime_frames=5.0,
        lifetime_jitter_frames=5.0,
    )
    shot = life_shot(use_lifetime=True, lifetime_frames=30.0, lifetime_jitter_frames=3.0)
    target = mesh("Torus", shot_meshes.torus(**TORUS))
    shot.keyframes = [setup.KeyframeRecord("DENSITY", "sparks", 5, 20, target=target)]
    with pytest.raises(
        setup.ExportError, match=r"keyframes\[0\].*\.group: 'sparks' has a Lifetime Jitter"
    ):
        setup.write_shot(shot, str(tmp_path / "s.json"))
    assert os.listdir(tmp_path) == []
