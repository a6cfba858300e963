"""Checks wisp's USD stages with Pixar's own library (usd-core's `pxr`).

    python check_usd.py stage USD_CACHE [GLB_CACHE]   the stage against the glb frames
    python check_usd.py same STAGE WANT_STAGE          same points and ids at every frame
    python check_usd.py instancer USD_CACHE|STAGE WANT.json  the point instancers hold WANT's frames

`stage`: the stage of USD_CACHE opens; its metadata (up axis, units, time codes per second,
start and end) is the manifest's; every group is one UsdGeomPoints prim; every frame's time
sample of points, ids, velocities, widths (2 x radius), displayColor/displayOpacity and age
equals the glb frame of GLB_CACHE (default USD_CACHE) exactly, matched by id; and USD's own
validation (UsdValidation with every registered validator, or UsdUtils.ComplianceChecker on
releases before it) reports no error.

`same`: the two stages (say a referencing stage over shards and the single run's stage) hold,
at every time code of WANT_STAGE, the same set of (id, point) over all Points prims under /wisp.

`instancer`: the stage of USD_CACHE (or STAGE) has one UsdGeomPointInstancer per Points prim, each
instancing one Mesh prototype beneath it; at every frame of WANT.json (`{"frames": {"N": {"ids":
[...], "positions": [[x, y, z]...], "orientations": [[x, y, z, w]...], "scales": [...]}}}`, from
the glb frames) its protoIndices are 0, its ids, positions and scales (radius x instance scale on
every axis) are WANT's exactly and its orientations (quath: real part GetReal(), imaginary part
GetImaginary()) are WANT's x y z w to half precision; USD's validation reports no error.

Prints one line per check and exits 1 at the first failure. Run it with the py-usd venv that
scripts/blender/install.sh makes.
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np
from pxr import Usd, UsdGeom

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.normpath(os.path.join(HERE, "..", "..", "blender_addon")))

from wisp_blender import cache  # noqa: E402  (bpy-free reader of glb frames)


def fail(message: str) -> None:
    print(f"FAIL {message}")
    sys.exit(1)


def check(cond: bool, message: str) -> None:
    if not cond:
        fail(message)


def points_prims(stage: Usd.Stage) -> list:
    return [UsdGeom.Points(p) for p in stage.Traverse() if p.IsA(UsdGeom.Points)]


def gather(stage: Usd.Stage, t: float, what=("points", "ids")) -> dict:
    """The attributes `what` of every Points prim at time `t`, concatenated, sorted by id."""
    parts = {w: [] for w in what}
    getters = {
        "points": lambda p: p.GetPointsAttr(),
        "ids": lambda p: p.GetIdsAttr(),
        "velocities": lambda p: p.GetVelocitiesAttr(),
        "widths": lambda p: p.GetWidthsAttr(),
        "color": lambda p: p.GetDisplayColorAttr(),
        "opacity": lambda p: p.GetDisplayOpacityAttr(),
        "age": lambda p: p.GetPrim().GetAttribute("primvars:age"),
    }
    for p in points_prims(stage):
        for w in what:
            v = getters[w](p).Get(t)
            parts[w].append(np.asarray(v if v is not None else [], dtype=np.float64))
    out = {}
    for w in what:
        arrays = [a.reshape(len(a), -1) if a.size else a.reshape(0, 1 if w in ("ids", "widths", "opacity", "age") else 3) for a in parts[w]]
        out[w] = np.concatenate(arrays) if arrays else np.zeros((0, 1))
    order = np.argsort(out["ids"][:, 0], kind="stable")
    return {w: a[order] for w, a in out.items()}


def validate(stage: Usd.Stage) -> None:
    try:
        from pxr import UsdValidation

        registry = UsdValidation.ValidationRegistry()
        ctx = UsdValidation.ValidationContext(registry.GetOrLoadAllValidators())
        errors = [f"{e.GetName()}: {e.GetMessage()}" for e in ctx.Validate(stage)]
        how = "UsdValidation (all registered validators)"
    except ImportError:
        from pxr import UsdUtils

        checker = UsdUtils.ComplianceChecker()
        checker.CheckCompliance(stage.GetRootLayer().identifier)
        errors = list(checker.GetErrors()) + list(checker.GetFailedChecks())
        how = "UsdUtils.ComplianceChecker"
    check(not errors, f"{how} reports {len(errors)} error(s): {errors[:3]}")
    print(f"ok   {how}: no errors")


def check_stage(usd_cache: str, glb_cache: str) -> None:
    with open(os.path.join(usd_cache, "manifest.json"), encoding="utf-8") as fh:
        usd_manifest = json.load(fh)  # the addon's reader wants glb frames: read it plainly
    stage_file = os.path.join(usd_cache, usd_manifest["formats"]["usd"]["stage"])
    stage = Usd.Stage.Open(stage_file)
    check(stage is not None, f"{stage_file}: USD cannot open it")
    m = cache.load_manifest(glb_cache)
    check(UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y, "upAxis is not Y")
    check(UsdGeom.GetStageMetersPerUnit(stage) == 1.0, "metersPerUnit is not 1")
    check(abs(stage.GetTimeCodesPerSecond() - m.fps) < 1e-9, "timeCodesPerSecond != fps")
    check(abs(stage.GetFramesPerSecond() - m.fps) < 1e-9, "framesPerSecond != fps")
    check(stage.GetStartTimeCode() == m.frame_start, "startTimeCode != frame_start")
    check(stage.GetEndTimeCode() == m.frame_end, "endTimeCode != frame_end")
    check(stage.GetDefaultPrim().GetPath() == "/wisp", "defaultPrim is not /wisp")
    prims = points_prims(stage)
    check(len(prims) == len(m.raw["groups"]), f"{len(prims)} Points prims for {len(m.raw['groups'])} groups")
    frames = list(range(m.frame_start, m.frame_end + 1))
    samples = prims[0].GetPointsAttr().GetTimeSamples()
    check([int(s) for s in samples] == frames, f"points time samples {samples[:5]}... != frames")
    print(f"ok   {stage_file}: metadata, {len(prims)} Points prim(s), time samples {frames[0]}..{frames[-1]}")
    what = ("points", "ids", "velocities", "widths", "color", "opacity", "age")
    counts = set()
    for f in frames:
        got = gather(stage, f, what)
        want = cache.read_frame(m, f)
        counts.add(want.count)
        if want.count == 0:
            check(all(len(a) == 0 for a in got.values()), f"frame {f}: points in an empty frame")
            continue
        order = np.argsort(want.ids, kind="stable")
        check(np.array_equal(got["ids"][:, 0], want.ids[order]), f"frame {f}: ids differ")
        pairs = [
            ("points", want.positions), ("velocities", want.velocities), ("widths", 2 * want.radius[:, None]),
            ("color", want.colors[:, :3]), ("opacity", want.colors[:, 3:]), ("age", want.age[:, None]),
        ]
        for name, w in pairs:
            w = np.asarray(w, np.float32)[order].astype(np.float64)
            check(got[name].shape == w.shape and np.array_equal(got[name], w), f"frame {f}: {name} differ")
    print(f"ok   {len(frames)} frames equal the glb frames (points, ids, velocities, widths, colour, opacity, age; counts {sorted(counts)})")
    validate(stage)


def check_same(path: str, want_path: str) -> None:
    stage, want = Usd.Stage.Open(path), Usd.Stage.Open(want_path)
    check(stage is not None and want is not None, "a stage does not open")
    start, end = int(want.GetStartTimeCode()), int(want.GetEndTimeCode())
    check((stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (start, end), "time ranges differ")
    for f in range(start, end + 1):
        a, b = gather(stage, f), gather(want, f)
        check(np.array_equal(a["ids"], b["ids"]), f"frame {f}: ids differ")
        check(np.array_equal(a["points"], b["points"]), f"frame {f}: points differ")
    print(f"ok   {path}: frames {start}..{end} hold the points and ids of {want_path}")
    validate(stage)


def gather_instances(stage: Usd.Stage, t: float) -> dict:
    """ids, positions, orientations (x y z w), scales and protoIndices of every instancer at `t`, by id."""
    parts = {k: [] for k in ("ids", "positions", "orientations", "scales", "proto")}
    for p in stage.Traverse():
        if not p.IsA(UsdGeom.PointInstancer):
            continue
        inst = UsdGeom.PointInstancer(p)
        quats = inst.GetOrientationsAttr().Get(t) or []
        parts["orientations"].append(np.array([[*q.GetImaginary(), q.GetReal()] for q in quats], np.float64).reshape(-1, 4))
        parts["ids"].append(np.asarray(inst.GetIdsAttr().Get(t) or [], np.int64))
        parts["positions"].append(np.asarray(inst.GetPositionsAttr().Get(t) or [], np.float64).reshape(-1, 3))
        parts["scales"].append(np.asarray(inst.GetScalesAttr().Get(t) or [], np.float64).reshape(-1, 3))
        parts["proto"].append(np.asarray(inst.GetProtoIndicesAttr().Get(t) or [], np.int64))
    out = {k: np.concatenate(v) for k, v in parts.items()}
    order = np.argsort(out["ids"], kind="stable")
    return {k: v[order] for k, v in out.items()}


def check_instancer(usd_cache: str, want_file: str) -> None:
    stage_file = usd_cache
    if os.path.isdir(usd_cache):
        with open(os.path.join(usd_cache, "manifest.json"), encoding="utf-8") as fh:
            stage_file = os.path.join(usd_cache, json.load(fh)["formats"]["usd"]["stage"])
    stage = Usd.Stage.Open(stage_file)
    check(stage is not None, f"{stage_file}: USD cannot open it")
    instancers = [UsdGeom.PointInstancer(p) for p in stage.Traverse() if p.IsA(UsdGeom.PointInstancer)]
    check(len(instancers) == len(points_prims(stage)), f"{len(instancers)} instancers for {len(points_prims(stage))} Points prims")
    for inst in instancers:
        targets = inst.GetPrototypesRel().GetTargets()
        check(len(targets) == 1, f"{inst.GetPath()}: {len(targets)} prototypes")
        proto = stage.GetPrimAtPath(targets[0])
        check(proto.IsA(UsdGeom.Mesh) and targets[0].HasPrefix(inst.GetPath()), f"{targets[0]} is not a Mesh beneath {inst.GetPath()}")
        check(len(UsdGeom.Mesh(proto).GetPointsAttr().Get()) >= 3, f"{targets[0]}: no points")
    with open(want_file, encoding="utf-8") as fh:
        want = json.load(fh)["frames"]
    worst = 0.0
    for f, w in sorted(want.items(), key=lambda kv: int(kv[0])):
        got = gather_instances(stage, float(f))
        ids = np.asarray(w["ids"], np.int64)
        order = np.argsort(ids, kind="stable")
        check(np.array_equal(got["ids"], ids[order]), f"frame {f}: ids differ")
        check(np.all(got["proto"] == 0) and len(got["proto"]) == len(ids), f"frame {f}: protoIndices")
        pos = np.asarray(w["positions"], np.float32)[order].astype(np.float64)
        check(np.array_equal(got["positions"], pos), f"frame {f}: positions differ")
        scales = np.repeat(np.asarray(w["scales"], np.float32)[order].astype(np.float64)[:, None], 3, axis=1)
        check(np.array_equal(got["scales"], scales), f"frame {f}: scales differ")
        q = np.asarray(w["orientations"], np.float64)[order]
        err = float(np.abs(got["orientations"] - q).max()) if len(q) else 0.0
        worst = max(worst, err)
        # Half floats keep 11 significant bits: |q| <= 1 rounds by at most 2^-12.
        check(err <= 2.0 ** -12 + 1e-9, f"frame {f}: orientations differ by {err}")
    print(f"ok   {stage_file}: {len(instancers)} instancer(s), frames {sorted(int(k) for k in want)} equal the glb frames (orientations to {worst:.2e})")
    validate(stage)


def main(argv: list) -> int:
    if len(argv) >= 2 and argv[0] == "stage":
        check_stage(argv[1], argv[2] if len(argv) > 2 else argv[1])
    elif len(argv) == 3 and argv[0] == "same":
        check_same(argv[1], argv[2])
    elif len(argv) == 3 and argv[0] == "instancer":
        check_instancer(argv[1], argv[2])
    else:
        print(__doc__)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
