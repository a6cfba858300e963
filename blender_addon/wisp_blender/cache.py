"""Reader for wisp caches (docs/cache-format.md, format v1). Plain Python + numpy, no bpy.

A cache is a directory holding ``manifest.json`` and one file per frame and format. The manifest
is read by :mod:`.manifest`, glb frames by :mod:`.glb`; this module checks a frame against its
manifest entry and raises :class:`CacheError` with a message naming the file and what is wrong for
anything that does not match the format.

Public API::

    manifest = load_manifest(path)          # a cache directory or its manifest.json
    frame = read_frame(manifest, 12)        # FrameData, +Y up as stored
    frame = read_glb(path)                  # one glb, unchecked against a manifest
    blender = frame.to_z_up()               # (x, y, z) -> (x, -z, y)

Both glb layouts (points, and instances over ``output.instance``) read into the same FrameData.
"""

from __future__ import annotations

import os
import zlib

import numpy as np

from .glb import (
    GLB_NAMES,
    MAX_ID_F32,
    FrameData,
    parse_glb,
    quat_to_euler_xyz,
    quat_y_up_to_z_up,
    read_glb,
)
from .manifest import (
    FORMAT,
    SUPPORTED_FORMAT_VERSION,
    Bounds,
    CacheError,
    FrameInfo,
    Manifest,
    load_manifest,
    parse_manifest,
    vdb_density_grid,
    vdb_density_pattern,
    y_up_to_z_up,
)

__all__ = [
    "FORMAT",
    "GLB_NAMES",
    "MAX_ID_F32",
    "SUPPORTED_FORMAT_VERSION",
    "Bounds",
    "CacheError",
    "FrameData",
    "FrameInfo",
    "Manifest",
    "load_manifest",
    "parse_glb",
    "parse_manifest",
    "quat_to_euler_xyz",
    "quat_y_up_to_z_up",
    "read_frame",
    "read_glb",
    "vdb_density_grid",
    "vdb_density_pattern",
    "y_up_to_z_up",
]


def read_frame(manifest: Manifest, frame: int) -> FrameData:
    """Read ``frame`` of the cache and check it against the manifest. +Y up, as stored."""
    info = manifest.frame_info(frame)
    path = manifest.frame_path(frame, "glb")
    required = [GLB_NAMES[name] for name in GLB_NAMES if name in manifest.attributes]
    try:
        with open(path, "rb") as fh:
            blob = fh.read()
    except FileNotFoundError:
        raise CacheError(f"{path}: frame file missing") from None
    except OSError as err:
        raise CacheError(f"{path}: cannot read: {err.strerror or err}") from None
    # Parsed first: a cut file is named as truncated; the CRC then catches what still parses.
    data = parse_glb(blob, path, info.count, required, manifest.id_encoding)
    _check_crc(manifest, path, blob)
    _check_against_manifest(manifest, info, data, path)
    if data.radius is None and data.scale is not None:
        # An instanced frame's SCALE is radius x instance_scale on every axis.
        data.radius = (data.scale[:, 0] / manifest.instance_scale).astype(np.float32)
    if manifest.fixed_count and data.ids is not None and data.count > 0:
        # Fixed-count caches store particles in id order (docs/cache-format.md).
        if np.any(np.diff(data.ids) <= 0):
            raise CacheError(f"{path}: _ID is not increasing although the cache is fixed_count")
    return data


def _check_crc(manifest: Manifest, path: str, blob: bytes) -> None:
    """A frame the manifest gives a CRC-32 for (``crc32``, wisp 0.2 on) must still have it: a
    cut or flipped file is refused, naming it, rather than shown wrong."""
    table = manifest.raw.get("crc32")
    if table is None:
        return
    name = os.path.basename(path)
    want = table.get(name) if isinstance(table, dict) else None
    if want is None:
        return
    if isinstance(want, bool) or not isinstance(want, int):
        raise CacheError(f"{manifest.path}: crc32.{name}: expected an integer, got {want!r}")
    got = zlib.crc32(blob)
    if got != want:
        raise CacheError(
            f"{path}: damaged: its CRC-32 is {got}, the manifest records {want} "
            f"(the file changed after wisp wrote it)"
        )


def _check_against_manifest(manifest: Manifest, info: FrameInfo, data: FrameData, path: str) -> None:
    """A frame must carry exactly the manifest's attributes and lie in its recorded bounds:
    a frame file left over from another run (other attributes, other positions) is refused
    rather than shown."""
    carried = {
        "velocity": data.velocities is not None,
        "id": data.ids is not None,
        "radius": data.radius is not None,
        "age": data.age is not None,
        "orientation": data.orientations is not None,
    }
    extra = [name for name, present in carried.items() if present and name not in manifest.attributes]
    if extra:
        raise CacheError(
            f"{path}: carries {', '.join(GLB_NAMES[n] for n in extra)}, which the manifest's "
            f"attributes do not list (a frame from another run?)"
        )
    instanced = manifest.instance is not None
    if data.count > 0 and (data.scale is not None) != instanced:
        found, said = ("instances", "points") if data.scale is not None else ("points", "instances")
        raise CacheError(
            f"{path}: holds {found}, the manifest's formats.glb says {said} (a frame from another run?)"
        )
    if info.bounds is not None and data.count > 0:
        lo = data.positions.min(axis=0).astype(np.float64)
        hi = data.positions.max(axis=0).astype(np.float64)
        want_lo = np.array(info.bounds.min, dtype=np.float64)
        want_hi = np.array(info.bounds.max, dtype=np.float64)
        # The writer records the exact f32 min/max; allow float32 rounding of the JSON numbers.
        tol = 1e-5 * (1.0 + np.abs(np.concatenate([want_lo, want_hi])).max())
        if np.any(np.abs(lo - want_lo) > tol) or np.any(np.abs(hi - want_hi) > tol):
            raise CacheError(
                f"{path}: positions span {lo.tolist()}..{hi.tolist()}, the manifest records "
                f"{want_lo.tolist()}..{want_hi.tolist()} for frame {info.frame} (a frame from another run?)"
            )
