"""A wisp scene file from plain records of a Blender shot (no bpy: tested in any Python).

The bpy layer (``shot_ops``) reads the objects and ``Scene.wisp_setup`` into the records below;
this module turns them into the scene JSON and the mesh files it references, in wisp's axes
(+Y up, metres). Blender is +Z up: a point (x, y, z) of Blender is (x, z, -y) in wisp, the
inverse of the importer's (x, y, z) -> (x, -z, y).

Time: Blender frame F is wisp time (F - frame_start) / fps, so the cache's frame N (time
(N - 1) / fps) is Blender frame frame_start + N - 1, and the run writes
frame_end - frame_start + 1 frames. Emission frames and lifetimes (in frames, as Blender's
particle settings have them) map the same way: a lifetime of L frames is L / fps seconds.
"""

import json
import os
import re
import tempfile
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

MESH_DIR = "meshes"
# A group's births and deaths: GroupRecord's and WispShotGroup's fields of the same names.
LIFE_FIELDS = (
    "use_emission",
    "emission_frame_start",
    "emission_frame_end",
    "emission_rate",
    "use_lifetime",
    "lifetime_frames",
    "lifetime_jitter_frames",
)
KINDS = ("POSITION", "BOUNDARY", "DENSITY", "COLOR", "ALPHA", "RADIUS")
# A density keyframe without a source object takes every particle of its group: a box far
# larger than any shot (shapes are limited to +-1e12 m).
DENSITY_EVERYWHERE = 1.0e6


class ExportError(Exception):
    """A shot that cannot become a scene; the message names the setting."""


def to_y_up(v):
    """A Blender (+Z up) point or direction in wisp's +Y-up axes."""
    x, y, z = (float(c) for c in v)
    return [x, z, -y]


def points_to_y_up(points):
    """(N, 3) Blender points -> (N, 3) float32 wisp points."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return np.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1).astype(np.float32)


@dataclass
class Timing:
    """The Blender scene's frame range and rate."""

    frame_start: int
    frame_end: int
    fps: float

    @property
    def frames(self):
        return self.frame_end - self.frame_start + 1

    def time(self, frame):
        """wisp time of Blender frame ``frame``, seconds."""
        return (frame - self.frame_start) / self.fps

    def cache_frame(self, frame):
        """The cache frame shown at Blender frame ``frame``."""
        return frame - self.frame_start + 1


@dataclass
class MeshData:
    """An object's evaluated mesh in world space, Blender axes: vertices (N, 3), triangles (M, 3)."""

    name: str
    vertices: np.ndarray
    triangles: np.ndarray


@dataclass
class GroupRecord:
    name: str
    count: int
    emitter: Optional[MeshData]
    fill: str = "VOLUME"
    color: tuple = (1.0, 1.0, 1.0, 1.0)
    radius: float = 0.01
    velocity: tuple = (0.0, 0.0, 0.0)
    velocity_jitter: float = 0.0
    # Births and deaths, in Blender frames like Blender's own particle settings.
    use_emission: bool = False
    emission_frame_start: float = 1.0
    emission_frame_end: float = 24.0
    emission_rate: float = 0.0  # particles per second; 0: `count` born evenly over the window
    use_lifetime: bool = False
    lifetime_frames: float = 50.0
    lifetime_jitter_frames: float = 0.0


@dataclass
class Plausibility:
    attempts: int = 4
    lookahead: int = 8
    accept: float = 0.5
    sigma_d: float = 0.3
    k: float = 10.0
    c: float = 1.0
    target: float = 0.0  # 0: every attempt (no target level)


@dataclass
class KeyframeRecord:
    kind: str
    group: str
    frame_start: int
    frame_end: int
    hold_frames: int = 0
    target: Optional[MeshData] = None
    fill: str = "VOLUME"
    source: Optional[MeshData] = None
    sampling: str = "UNIFORM"
    assignment: str = "RANDOM"
    scaling: str = "LINEAR"
    randomness: float = 0.0
    select_fraction: float = 1.0
    color_to: tuple = (1.0, 1.0, 1.0, 1.0)
    alpha_to: float = 1.0
    radius_to: float = 0.01
    plausibility: Optional[Plausibility] = None


@dataclass
class ColliderRecord:
    mesh: MeshData
    bounce: float = 0.2
    friction: float = 0.3


@dataclass
class Shot:
    timing: Timing
    seed: int = 0
    substeps: int = 4
    groups: List[GroupRecord] = field(default_factory=list)
    keyframes: List[KeyframeRecord] = field(default_factory=list)
    forces: List[dict] = field(default_factory=list)  # wisp force entries (forces.py), Y-up
    colliders: List[ColliderRecord] = field(default_factory=list)


class _Files:
    """The mesh and point files a scene references: one file per object and use, named after it."""

    def __init__(self):
        self.files = {}  # relative path -> (MeshData, with_faces)
        self._by_key = {}

    def add(self, mesh, with_faces):
        key = (mesh.name, with_faces)
        if key in self._by_key:
            return self._by_key[key]
        stem = re.sub(r"[^A-Za-z0-9._-]", "_", mesh.name).strip(".") or "object"
        stem = stem if with_faces else stem + "_points"
        path, n = f"{MESH_DIR}/{stem}.ply", 1
        while path in self.files:
            n += 1
            path = f"{MESH_DIR}/{stem}_{n}.ply"
        self.files[path] = (mesh, with_faces)
        self._by_key[key] = path
        return path


def _mesh_shape(files, mesh, fill, where):
    if mesh is None:
        raise ExportError(f"{where}: no object set")
    if len(mesh.triangles) == 0:
        raise ExportError(f"{where}: object {mesh.name!r} has no faces")
    return {"mesh": {"path": files.add(mesh, True), "fill": fill.lower()}}


def _group(files, g, i, timing):
    where = f"groups[{i}] {g.name!r}"
    out = {"name": g.name, "count": int(g.count)}
    if g.use_emission:
        out["emission"] = _emission(g, where, timing)
        if "rate" in out["emission"]:
            del out["count"]  # wisp makes round(rate * (end - start)); a count could disagree
    if "count" in out and g.count < 1:
        raise ExportError(f"{where}.count: must be at least 1")
    out.update(
        {
            "emit": _mesh_shape(files, g.emitter, g.fill, where + ".emitter"),
            "velocity": to_y_up(g.velocity),
            "velocity_jitter": float(g.velocity_jitter),
            "color": [float(c) for c in g.color],
            "radius": float(g.radius),
        }
    )
    if g.use_lifetime:
        out["lifetime"] = _lifetime(g, where, timing)
    return out


def _emission(g, where, timing):
    """Births over [emission_frame_start, emission_frame_end), as wisp times."""
    start, end = g.emission_frame_start, g.emission_frame_end
    if start < timing.frame_start:
        raise ExportError(
            f"{where}.emission_frame_start: {start:g} is before the scene's start frame {timing.frame_start}"
        )
    out = {"start": timing.time(start), "end": timing.time(end)}
    if g.emission_rate < 0:
        raise ExportError(f"{where}.emission_rate: {g.emission_rate:g} must not be negative")
    if g.emission_rate == 0:
        if end < start:
            raise ExportError(
                f"{where}.emission_frame_end: {end:g} is before emission_frame_start {start:g}"
            )
        return out
    if end <= start:
        raise ExportError(
            f"{where}.emission_frame_end: {end:g} must be after emission_frame_start {start:g}"
        )
    if _rate_count(g.emission_rate, out["start"], out["end"]) < 1:
        raise ExportError(
            f"{where}.emission_rate: {g.emission_rate:g} per second over frames {start:g}-{end:g} gives no particle"
        )
    return {"rate": float(g.emission_rate), **out}


def _lifetime(g, where, timing):
    """Seconds, or mean and jitter (uniform in mean +- jitter per particle)."""
    if g.lifetime_frames <= 0:
        raise ExportError(f"{where}.lifetime_frames: {g.lifetime_frames:g} must be above 0")
    if g.lifetime_jitter_frames < 0:
        raise ExportError(
            f"{where}.lifetime_jitter_frames: {g.lifetime_jitter_frames:g} must not be negative"
        )
    if g.lifetime_jitter_frames == 0:
        return g.lifetime_frames / timing.fps
    if g.lifetime_jitter_frames >= g.lifetime_frames:
        raise ExportError(
            f"{where}.lifetime_jitter_frames: {g.lifetime_jitter_frames:g} must be below "
            f"lifetime_frames {g.lifetime_frames:g} (lifetimes would reach 0)"
        )
    return {"mean": g.lifetime_frames / timing.fps, "jitter": g.lifetime_jitter_frames / timing.fps}


def _rate_count(rate, start, end):
    """wisp's count of an emission rate, round(rate * (end - start)) on the f32 values it reads."""
    f32 = np.float32
    return int(np.floor(float(f32(rate)) * (float(f32(end)) - float(f32(start))) + 0.5))


def _window(k, timing):
    """The fields every keyframe kind has: group, times, select, scaling, randomness."""
    out = {
        "group": k.group,
        "start": timing.time(k.frame_start),
        "end": timing.time(k.frame_end),
        "scaling": k.scaling.lower(),
        "randomness": float(k.randomness),
    }
    if k.select_fraction < 1.0:
        out["select"] = {"fraction": float(k.select_fraction)}
    return out


def _steering(k, timing):
    """Hold and plausibility: only position, boundary and density keyframes steer paths."""
    out = {}
    if k.hold_frames > 0:
        out["hold"] = k.hold_frames / timing.fps
    p = k.plausibility
    if p is not None:
        entry = {
            "attempts": int(p.attempts),
            "lookahead": int(p.lookahead),
            "accept": p.accept,
            "sigma_d": p.sigma_d,
            "k": p.k,
            "c": p.c,
        }
        if p.target > 0:
            entry["target"] = p.target
        out["plausibility"] = entry
    return out


def _group_count(g, timing):
    """The particles wisp makes for the group: `count`, or its emission rate's."""
    if g.use_emission and g.emission_rate > 0:
        start, end = timing.time(g.emission_frame_start), timing.time(g.emission_frame_end)
        return _rate_count(g.emission_rate, start, end)
    return int(g.count)


def _step(seconds, timing, substeps):
    """wisp's Timing::step_at: the step nearest a time (f32 seconds, f32 fps)."""
    per_second = float(np.float32(timing.fps)) * substeps
    return np.floor(np.asarray(seconds, np.float64) * per_second + 0.5)


def alive_at(g, frame, shot):
    """How many of the group's particles wisp has alive at Blender frame ``frame``, by its law
    (the k-th of n born at a + (b - a) k / n, living `lifetime`, both on the step grid), or None
    when only wisp knows: a jittered lifetime is drawn from wisp's own random streams."""
    timing, f32 = shot.timing, np.float32
    n = _group_count(g, timing)
    if not (g.use_emission or g.use_lifetime):
        return n
    if g.use_lifetime and g.lifetime_jitter_frames > 0:
        return None
    birth = np.zeros(n, np.float32)
    if g.use_emission:
        a = float(f32(timing.time(g.emission_frame_start)))
        b = float(f32(timing.time(g.emission_frame_end)))
        birth = (a + (b - a) * (np.arange(n, dtype=np.float64) / max(n, 1))).astype(np.float32)
    death = np.full(n, np.inf, np.float32)
    if g.use_lifetime:
        death = birth + f32(g.lifetime_frames / timing.fps)
    now = _step(f32(timing.time(frame)), timing, shot.substeps)
    alive = (_step(birth, timing, shot.substeps) <= now) & (now < _step(death, timing, shot.substeps))
    return int(np.count_nonzero(alive))


def _density_count(k, where, shot):
    """What a density keyframe selects and asks for: round(f x the group's particles alive at its
    start), wisp's own rounding of a fraction."""
    g = next((g for g in shot.groups if g.name == k.group), None)
    if g is None:
        return 1  # wisp names the unknown group
    alive = alive_at(g, k.frame_start, shot)
    if alive is None:
        raise ExportError(
            f"{where}.group: {k.group!r} has a Lifetime Jitter, so how many of its particles are "
            "alive at Start is drawn by wisp; a density keyframe needs that count (set the jitter "
            "to 0, or use a boundary keyframe)"
        )
    if alive == 0:
        raise ExportError(
            f"{where}.frame_start: no particle of {k.group!r} is alive at frame {k.frame_start}"
        )
    return max(1, int(np.floor(alive * k.select_fraction + 0.5)))


def _keyframe(files, k, i, shot):
    where = f"keyframes[{i}] ({k.kind.lower()} on {k.group!r})"
    if k.kind not in KINDS:
        raise ExportError(f"{where}.kind: {k.kind!r} is not one of {', '.join(KINDS)}")
    if k.frame_end <= k.frame_start:
        raise ExportError(f"{where}.frame_end: {k.frame_end} must be after frame_start {k.frame_start}")
    body = _window(k, shot.timing)
    if k.kind == "COLOR":
        body["to"] = [float(c) for c in k.color_to]
    elif k.kind == "ALPHA":
        body["to"] = float(k.alpha_to)
    elif k.kind == "RADIUS":
        body["to"] = float(k.radius_to)
    else:
        body.update(_steering(k, shot.timing))
        if k.kind == "POSITION":
            body["assignment"] = k.assignment.lower()
            body["target"] = "initial" if k.target is None else {"points": files.add(k.target, False)}
        elif k.kind == "BOUNDARY":
            body["shape"] = _mesh_shape(files, k.target, k.fill, where + ".target")
            body["sampling"] = k.sampling.lower()
            body["assignment"] = k.assignment.lower()
        else:
            _density(files, k, where, body, shot)
    return {k.kind.lower(): body}


def _density(files, k, where, body, shot):
    # Every selected particle moves into the target; the count is fixed here, so the keyframe
    # selects exactly that many (a fraction would be rounded by wisp, perhaps differently).
    count = _density_count(k, where, shot)
    body.pop("select", None)
    if k.select_fraction < 1.0:
        body["select"] = {"count": count}
    if k.source is None:
        big = DENSITY_EVERYWHERE
        body["source"] = {"box": {"min": [-big] * 3, "max": [big] * 3}}
    else:
        body["source"] = _mesh_shape(files, k.source, "VOLUME", where + ".source")
    body["targets"] = [
        {"region": _mesh_shape(files, k.target, k.fill, where + ".target"), "count": count}
    ]


def _collider(files, c):
    return {
        "mesh": {"path": files.add(c.mesh, True)},
        "bounce": float(c.bounce),
        "friction": float(c.friction),
    }


def _tidy(value):
    """Numbers as wisp will read them (f32), written shortest: 0.45, not 0.44999998807907104
    (Blender's float properties are f32); -0.0 as 0.0. The values wisp reads do not change."""
    if isinstance(value, dict):
        return {k: _tidy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_tidy(v) for v in value]
    if isinstance(value, float):
        return float(str(np.float32(value))) + 0.0
    return value


def build_scene(shot):
    """The scene dict and the files it needs: (scene, {relative path: (MeshData, with_faces)})."""
    if not shot.groups:
        raise ExportError("groups: add at least one group")
    if shot.timing.frames < 1:
        raise ExportError(
            f"frame_end: {shot.timing.frame_end} is before frame_start {shot.timing.frame_start}"
        )
    files = _Files()
    scene = {
        "wisp": 1,
        "seed": int(shot.seed),
        "fps": float(shot.timing.fps),
        "substeps": int(shot.substeps),
        "frames": int(shot.timing.frames),
        "groups": [_group(files, g, i, shot.timing) for i, g in enumerate(shot.groups)],
        "forces": list(shot.forces),
        "colliders": [_collider(files, c) for c in shot.colliders],
        "keyframes": [_keyframe(files, k, i, shot) for i, k in enumerate(shot.keyframes)],
    }
    return _tidy(scene), files.files


def ply_bytes(mesh, with_faces):
    """A binary little-endian PLY of the mesh in wisp axes (vertices only for point targets)."""
    verts = points_to_y_up(mesh.vertices)
    tris = np.asarray(mesh.triangles, dtype=np.int32).reshape(-1, 3)
    header = [
        "ply",
        "format binary_little_endian 1.0",
        "comment wisp_blender export, +Y up, metres",
        f"element vertex {len(verts)}",
        "property float x",
        "property float y",
        "property float z",
    ]
    if with_faces:
        header += [f"element face {len(tris)}", "property list uchar int vertex_indices"]
    out = ("\n".join(header + ["end_header"]) + "\n").encode("ascii") + verts.astype("<f4").tobytes()
    if with_faces and len(tris):
        rows = np.zeros(len(tris), dtype=[("n", "u1"), ("v", "<i4", 3)])
        rows["n"], rows["v"] = 3, tris
        out += rows.tobytes()
    return out


def write_atomic(path, data):
    """Write-then-rename, so a reader never sees half a file."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def write_shot(shot, scene_path):
    """Write the scene JSON and its meshes (beside it, in ``meshes/``); returns the scene dict.

    Everything is built before the first byte is written, so a bad shot writes nothing."""
    scene, files = build_scene(shot)
    blobs = {rel: ply_bytes(mesh, faces) for rel, (mesh, faces) in files.items()}
    folder = os.path.dirname(os.path.abspath(scene_path))
    for rel, data in sorted(blobs.items()):
        write_atomic(os.path.join(folder, rel), data)
    text = json.dumps(scene, indent=2) + "\n"
    write_atomic(scene_path, text.encode("utf-8"))
    return scene
