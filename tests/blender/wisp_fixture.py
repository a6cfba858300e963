"""A small, independent writer of wisp caches (docs/cache-format.md, format v1), for tests.

It follows the doc to the letter and shares no code with the addon's reader, so the reader's
tests check the reader against the format and not against itself. numpy only: it runs in a
plain Python, in Blender's Python and in a bpy venv.

Command line (makes the caches the in-Blender tests use):

    python wisp_fixture.py OUT_DIR --kind anim|shape|spin [--id-encoding f32|u16x2] [--vdb]
        [--instanced SCALE]
"""

from __future__ import annotations

import argparse
import json
import os
import struct
from typing import Dict, List, Optional, Sequence

import numpy as np

FLOAT = 5126
USHORT = 5123
UINT = 5125


def glb_bytes(
    positions: np.ndarray,
    colors: np.ndarray,
    velocities: Optional[np.ndarray] = None,
    ids: Optional[np.ndarray] = None,
    radius: Optional[np.ndarray] = None,
    age: Optional[np.ndarray] = None,
    id_encoding: str = "f32",
    frame: int = 1,
    time: float = 0.0,
    orientations: Optional[np.ndarray] = None,
    instance_scale: Optional[float] = None,
) -> bytes:
    """One glb frame: one scene, node, mesh and POINTS primitive; one bufferView per attribute.

    With ``instance_scale`` the instanced layout instead: the quad as meshes[0] and the
    particles as the node's EXT_mesh_gpu_instancing attributes (TRANSLATION, ROTATION, SCALE =
    radius x instance_scale, _COLOR_0, then the optional ones)."""
    bin_parts: List[bytes] = []
    views: List[dict] = []
    accessors: List[dict] = []
    offset = 0

    def add(arr: np.ndarray, acc_type: str, comp: int, minmax: bool = False) -> int:
        nonlocal offset
        data = np.ascontiguousarray(arr).tobytes()
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(data)})
        acc = {"bufferView": len(views) - 1, "componentType": comp, "count": int(arr.shape[0]),
               "type": acc_type}
        if minmax:
            acc["min"] = [float(v) for v in arr.min(axis=0)]
            acc["max"] = [float(v) for v in arr.max(axis=0)]
        accessors.append(acc)
        pad = (-len(data)) % 4  # keep every view 4-byte aligned
        bin_parts.append(data + b"\0" * pad)
        offset += len(data) + pad
        return len(accessors) - 1

    instanced = instance_scale is not None
    node: dict = {"mesh": 0, "extras": {"wisp_frame": frame, "time": time}}
    extra: dict = {}
    if instanced:
        quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], "<f4")
        normals = np.tile(np.array([0, 0, 1], "<f4"), (4, 1))
        prim = {"attributes": {"POSITION": add(quad, "VEC3", FLOAT, minmax=True),
                               "NORMAL": add(normals, "VEC3", FLOAT)},
                "indices": add(np.array([0, 1, 2, 0, 2, 3], "<u4"), "SCALAR", UINT), "mode": 4}
        attributes: Dict[str, int] = {
            "TRANSLATION": add(positions.astype("<f4"), "VEC3", FLOAT),
            "ROTATION": add(np.asarray(orientations).astype("<f4"), "VEC4", FLOAT),
            "SCALE": add(np.repeat(radius[:, None] * instance_scale, 3, axis=1).astype("<f4"),
                         "VEC3", FLOAT),
            "_COLOR_0": add(colors.astype("<f4"), "VEC4", FLOAT),
        }
        node["extensions"] = {"EXT_mesh_gpu_instancing": {"attributes": attributes}}
        extra["extensionsUsed"] = ["EXT_mesh_gpu_instancing"]
    else:
        attributes = {
            "POSITION": add(positions.astype("<f4"), "VEC3", FLOAT, minmax=True),
            "COLOR_0": add(colors.astype("<f4"), "VEC4", FLOAT),
        }
        prim = {"attributes": attributes, "mode": 0}
    if velocities is not None:
        attributes["_VELOCITY"] = add(velocities.astype("<f4"), "VEC3", FLOAT)
    if ids is not None:
        ids = np.asarray(ids, dtype=np.int64)
        if id_encoding == "f32":
            attributes["_ID"] = add(ids.astype("<f4"), "SCALAR", FLOAT)
        else:
            pairs = np.stack([ids & 0xFFFF, ids >> 16], axis=1).astype("<u2")
            attributes["_ID"] = add(pairs, "VEC2", USHORT)
    if radius is not None:
        attributes["_RADIUS"] = add(radius.astype("<f4"), "SCALAR", FLOAT)
    if age is not None:
        attributes["_AGE"] = add(age.astype("<f4"), "SCALAR", FLOAT)
    if orientations is not None and not instanced:
        attributes["_ORIENTATION"] = add(np.asarray(orientations).astype("<f4"), "VEC4", FLOAT)

    binary = b"".join(bin_parts)
    doc = {
        "asset": {"version": "2.0", "generator": "wisp test fixture"},
        **extra,
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [node],
        "meshes": [{"primitives": [prim]}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(binary)}],
    }
    return assemble_glb(json.dumps(doc).encode("utf-8"), binary)


def assemble_glb(json_chunk: bytes, bin_chunk: Optional[bytes]) -> bytes:
    """Header + JSON chunk (space padded) + BIN chunk (zero padded), lengths filled in."""
    json_chunk = json_chunk + b" " * ((-len(json_chunk)) % 4)
    out = struct.pack("<II", len(json_chunk), 0x4E4F534A) + json_chunk
    if bin_chunk is not None:
        bin_chunk = bin_chunk + b"\0" * ((-len(bin_chunk)) % 4)
        out += struct.pack("<II", len(bin_chunk), 0x004E4942) + bin_chunk
    return struct.pack("<III", 0x46546C67, 2, 12 + len(out)) + out


def manifest_dict(
    frames: Sequence[dict],
    fps: float = 24.0,
    frame_start: int = 1,
    id_encoding: str = "f32",
    fixed_count: bool = True,
    extra_formats: Optional[dict] = None,
    instance_scale: Optional[float] = None,
) -> dict:
    """A manifest for ``frames`` (each a dict with positions/colors/... arrays); it lists
    orientation when the first frame has orientations, and ``instance_scale`` makes it an
    instanced cache of the quad."""
    counts = [int(f["positions"].shape[0]) for f in frames]
    entries = []
    all_lo, all_hi = [], []
    previous = set()
    for i, f in enumerate(frames):
        p = f["positions"]
        # births and deaths as wisp counts them: ids new in this frame, ids gone since the last.
        ids = set(np.asarray(f["ids"]).tolist()) if f.get("ids") is not None else set(range(counts[i]))
        entry = {"frame": frame_start + i, "time": i / fps, "count": counts[i],
                 "births": len(ids - previous), "deaths": len(previous - ids)}
        previous = ids
        if counts[i]:
            lo, hi = p.min(axis=0).tolist(), p.max(axis=0).tolist()
            entry["bounds"] = {"min": lo, "max": hi}
            all_lo.append(lo)
            all_hi.append(hi)
        entries.append(entry)
    formats: dict = {"glb": {"pattern": "frame_%04d.glb"}}
    if instance_scale is not None:
        formats["glb"].update(instance="quad", instance_scale=instance_scale)
    formats.update(extra_formats or {})
    manifest = {
        "format": "wisp-cache",
        "format_version": 1,
        "wisp_version": "0.1.0",
        "scene": "fixture.json",
        "scene_hash": "sha256:" + "0" * 64,
        "seed": 42,
        "fps": fps,
        "substeps": 4,
        "frame_start": frame_start,
        "frame_end": frame_start + len(frames) - 1,
        "particle_count": max(counts),
        "fixed_count": fixed_count,
        "up_axis": "+Y",
        "units": "m",
        "groups": [{"name": "smoke", "first": 0, "count": max(counts)}],
        "attributes": [
            {"name": "position", "type": "f32x3"},
            {"name": "color", "type": "f32x4"},
            {"name": "velocity", "type": "f32x3"},
            {"name": "id", "type": "u32", "encoding": id_encoding},
            {"name": "radius", "type": "f32"},
            {"name": "age", "type": "f32"},
        ] + ([{"name": "orientation", "type": "f32x4"}] if frames[0].get("orientations") is not None else []),
        "formats": formats,
        "frames": entries,
    }
    if all_lo:  # left out when every frame is empty
        manifest["bounds"] = {
            "min": np.min(all_lo, axis=0).tolist(),
            "max": np.max(all_hi, axis=0).tolist(),
        }
    return manifest


def write_cache(
    out_dir: str,
    frames: Sequence[dict],
    fps: float = 24.0,
    frame_start: int = 1,
    id_encoding: str = "f32",
    fixed_count: Optional[bool] = None,
    instance_scale: Optional[float] = None,
) -> dict:
    """Write a complete cache directory; returns the manifest written. ``instance_scale``
    writes the instanced glb layout (frames need orientations and radius)."""
    os.makedirs(out_dir, exist_ok=True)
    counts = {int(f["positions"].shape[0]) for f in frames}
    if fixed_count is None:
        fixed_count = len(counts) == 1
    manifest = manifest_dict(frames, fps, frame_start, id_encoding, fixed_count,
                             instance_scale=instance_scale)
    for i, f in enumerate(frames):
        number = frame_start + i
        if f["positions"].shape[0] == 0:
            blob = empty_glb_bytes(number, i / fps)
        else:
            blob = glb_bytes(
                f["positions"], f["colors"], f.get("velocities"), f.get("ids"), f.get("radius"),
                f.get("age"), id_encoding=id_encoding, frame=number, time=i / fps,
                orientations=f.get("orientations"), instance_scale=instance_scale,
            )
        with open(os.path.join(out_dir, "frame_%04d.glb" % number), "wb") as fh:
            fh.write(blob)
    # Written last, as the doc requires.
    with open(os.path.join(out_dir, "manifest.json"), "w", encoding="utf-8") as fh:
        json.dump(manifest, fh, indent=2)
    return manifest


def anim_frames(
    n_frames: int = 6, first_count: int = 40, later_count: int = 64, id_offset: int = 0,
    empty_last: bool = False,
) -> List[dict]:
    """Frames whose count changes halfway (first_count, then later_count particles), and
    with ``empty_last`` one more frame holding no particles.

    Position of particle id i at frame k is a known function so tests can recompute it:
    x = 0.01 i, y = 0.5 + 0.1 k, z = -0.02 i (distinct x, y and z, so a wrong axis shows).
    """
    frames = []
    for k in range(n_frames):
        n = first_count if k < n_frames // 2 else later_count
        ids = np.arange(n, dtype=np.int64) + id_offset
        local = np.arange(n, dtype=np.float64)
        pos = np.stack([0.01 * local, 0.5 + 0.1 * k + 0 * local, -0.02 * local], axis=1)
        col = np.stack([local / max(n - 1, 1), 1.0 - local / max(n - 1, 1), 0.25 + 0 * local, 1.0 + 0 * local], axis=1)
        vel = np.stack([0 * local + 0.1, 2.4 + 0 * local, 0.3 + 0.01 * local], axis=1)
        frames.append({
            "positions": pos.astype(np.float32),
            "colors": col.astype(np.float32),
            "velocities": vel.astype(np.float32),
            "ids": ids,
            "radius": np.full(n, 0.02, np.float32),
            "age": np.full(n, k / 24.0, np.float32),
        })
    if empty_last:
        frames.append({"positions": np.zeros((0, 3), np.float32), "colors": np.zeros((0, 4), np.float32)})
    return frames


def spin_frames(n_frames: int = 5, count: int = 30, seed: int = 3) -> List[dict]:
    """anim_frames of a fixed count whose particles also turn: particle i at frame k has the
    orientation of angle 0.4 k + 0.3 i about its own random axis (x, y, z, w), and radius
    0.01 + 0.001 i, so a wrong rotation or scale shows."""
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(count, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    frames = anim_frames(n_frames=n_frames, first_count=count, later_count=count)
    for k, f in enumerate(frames):
        half = 0.5 * (0.4 * k + 0.3 * np.arange(count))
        quats = np.concatenate([axes * np.sin(half)[:, None], np.cos(half)[:, None]], axis=1)
        f["orientations"] = quats.astype(np.float32)
        f["radius"] = (0.01 + 0.001 * np.arange(count)).astype(np.float32)
    return frames


def empty_glb_bytes(frame: int, time: float) -> bytes:
    """A frame with no particles: the scene and the node with its extras, no mesh and no
    buffer (glTF accessors may not have count 0)."""
    doc = {
        "asset": {"version": "2.0", "generator": "wisp test fixture"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "wisp_frame_%04d" % frame, "extras": {"wisp_frame": frame, "time": time}}],
    }
    return assemble_glb(json.dumps(doc).encode("utf-8"), None)


def shape_frames(n_frames: int = 2) -> List[dict]:
    """A red disc left of the origin and a blue disc right of it, in the plane z = 0 (+Y up).

    Seen from the front (Blender's -Y looking +Y), red is on the left half of the picture and
    blue on the right. Particles sit on a jittered grid so the discs render solid.
    """
    rng = np.random.default_rng(7)
    pts, cols = [], []
    for cx, colour in ((-0.5, (0.9, 0.05, 0.05, 1.0)), (0.5, (0.05, 0.1, 0.9, 1.0))):
        g = np.linspace(-0.3, 0.3, 13)
        xx, yy = np.meshgrid(g, g)
        keep = xx ** 2 + yy ** 2 <= 0.3 ** 2
        p = np.stack([xx[keep] + cx, yy[keep] + 1.0, np.zeros(keep.sum())], axis=1)
        p += rng.normal(0.0, 0.003, p.shape)
        pts.append(p)
        cols.append(np.tile(colour, (p.shape[0], 1)))
    pos = np.concatenate(pts).astype(np.float32)
    col = np.concatenate(cols).astype(np.float32)
    n = pos.shape[0]
    frames = []
    for k in range(n_frames):
        frames.append({
            "positions": pos + np.array([0.0, 0.01 * k, 0.0], np.float32),
            "colors": col,
            "velocities": np.tile(np.array([0.0, 0.24, 0.0], np.float32), (n, 1)),
            "ids": np.arange(n, dtype=np.int64),
            "radius": np.full(n, 0.035, np.float32),
            "age": np.full(n, k / 24.0, np.float32),
        })
    return frames


def add_density_vdbs(cache_dir: str, voxel: float = 0.05) -> None:
    """Give a cache VDB density grids (``density_%04d.vdb``, a float grid named ``density``)
    and list them in its manifest as ``formats.vdb.density``. Needs pyopenvdb.

    Each frame's grid is a small block of voxels whose z index is the frame number, so a
    test can tell which file a frame shows.
    """
    import pyopenvdb as vdb  # Debian's python3-openvdb; only the system Python has it

    path = os.path.join(cache_dir, "manifest.json")
    with open(path, encoding="utf-8") as fh:
        manifest = json.load(fh)
    for entry in manifest["frames"]:
        grid = vdb.FloatGrid()
        grid.name = "density"
        grid.gridClass = vdb.GridClass.FOG_VOLUME
        grid.transform = vdb.createLinearTransform(voxelSize=voxel)
        acc = grid.getAccessor()
        for i in range(-3, 4):
            for j in range(17, 23):
                acc.setValueOn((i, j, entry["frame"]), 1.0)
        vdb.write(os.path.join(cache_dir, "density_%04d.vdb" % entry["frame"]), grids=[grid])
    # As wisp-export's vdb encoder lists it (points files are not written here).
    manifest["formats"]["vdb"] = {
        "pattern": "points_%04d.vdb",
        "points_grid": "points",
        "points_written": False,
        "density": "density_%04d.vdb",
        "density_grid": "density",
    }
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(manifest, fh, indent=2)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out")
    parser.add_argument("--kind", choices=("anim", "shape", "spin"), default="anim")
    parser.add_argument("--instanced", type=float, metavar="SCALE",
                        help="write the instanced glb layout (EXT_mesh_gpu_instancing), this instance_scale")
    parser.add_argument("--id-encoding", choices=("f32", "u16x2"), default="f32")
    parser.add_argument("--vdb", action="store_true", help="add VDB density grids (needs pyopenvdb)")
    args = parser.parse_args(argv)
    if args.kind == "anim":
        # u16x2 caches are the > 2^24 particle case: offset the ids so both halves are used.
        offset = (1 << 24) + 5 if args.id_encoding == "u16x2" else 0
        frames = anim_frames(id_offset=offset, empty_last=True)
    elif args.kind == "spin":
        frames = spin_frames()
    else:
        frames = shape_frames()
    write_cache(args.out, frames, id_encoding=args.id_encoding, instance_scale=args.instanced)
    if args.vdb:
        add_density_vdbs(args.out)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
