"""A wisp scene file from plain records of a Blender shot (no bpy: tested in any Python).

The bpy layer (``shot_ops``) reads the objects and ``Scene.wisp_setup`` into the records below;
this module turns them into the scene JSON and the mesh files it references, in wisp's axes
(+Y up, metres). Blender is +Z up: a point (x, y, z) of Blender is (x, z, -y) in wisp, the
inverse of the importer's (x, y, z) -> (x, -z, y).

Time: Blender frame F is wisp time (F - frame_start) / fps, so the cache's frame N (time
(N - 1) / fps) is Blender frame frame_start + N - 1, and the run writes
frame_end - frame_start + 1 frames.
"""

import json
import os
import re
import tempfile
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

MESH_DIR = "meshes"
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


def _group(files, g, i):
    where = f"groups[{i}] {g.name!r}"
    if g.count < 1:
        raise ExportError(f"{where}.count: must be at least 1")
    return {
        "name": g.name,
        "count": int(g.count),
        "emit": _mesh_shape(files, g.emitter, g.fill, where + ".emitter"),
        "velocity": to_y_up(g.velocity),
        "velocity_jitter": float(g.velocity_jitter),
        "color": [float(c) for c in g.color],
        "radius": float(g.radius),
    }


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


def _density_count(k, groups):
    count = next((g.count for g in groups if g.name == k.group), 0)
    return max(1, int(np.floor(count * k.select_fraction + 0.5)))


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
            _density(files, k, where, body, shot.groups)
    return {k.kind.lower(): body}


def _density(files, k, where, body, groups):
    # Every selected particle moves into the target; the count is fixed here, so the keyframe
    # selects exactly that many (a fraction would be rounded by wisp, perhaps differently).
    count = _density_count(k, groups)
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
        "groups": [_group(files, g, i) for i, g in enumerate(shot.groups)],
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
