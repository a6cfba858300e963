"""Reader for wisp caches (docs/cache-format.md, format v1). Plain Python + numpy, no bpy.

A cache is a directory holding ``manifest.json`` and one file per frame and format. This
module reads the manifest and the glb frames, checks them against each other and raises
:class:`CacheError` with a message naming the file and what is wrong for anything that does
not match the format. Nothing read from a file is ever evaluated: JSON goes through
``json.loads`` and binary data through ``struct`` and ``numpy.frombuffer``.

Public API::

    manifest = load_manifest(path)          # a cache directory or its manifest.json
    frame = read_frame(manifest, 12)        # FrameData, +Y up as stored
    frame = read_glb(path)                  # one glb, unchecked against a manifest
    blender = frame.to_z_up()               # (x, y, z) -> (x, -z, y)
"""

from __future__ import annotations

import json
import math
import os
import re
import struct
from dataclasses import dataclass, field, replace
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

FORMAT = "wisp-cache"
"""Value of the manifest's ``format`` field."""

SUPPORTED_FORMAT_VERSION = 1
"""The only ``format_version`` this reader understands."""

MAX_ID_F32 = 1 << 24
"""Ids stored as float are exact below 2**24 (docs/cache-format.md)."""

_GLB_MAGIC = 0x46546C67  # b"glTF"
_CHUNK_JSON = 0x4E4F534A  # b"JSON"
_CHUNK_BIN = 0x004E4942  # b"BIN\0"

# glTF componentType -> numpy little-endian dtype.
_COMPONENT_DTYPES = {
    5120: np.dtype("<i1"),
    5121: np.dtype("<u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
_TYPE_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}

# A manifest pattern holds one integer conversion such as %04d; anything else is refused
# before it is ever used with the % operator.
_PATTERN_RE = re.compile(r"^(?:[^%]|%%)*%0?\d*d(?:[^%]|%%)*$")


class CacheError(Exception):
    """A cache, manifest or frame file that cannot be read; the message says why."""


@dataclass(frozen=True)
class Bounds:
    """Axis-aligned box, metres, in the cache's +Y-up axes."""

    min: Tuple[float, float, float]
    max: Tuple[float, float, float]

    def to_z_up(self) -> "Bounds":
        """The same box in Blender's +Z-up axes."""
        lo = y_up_to_z_up(np.array([self.min], dtype=np.float64))[0]
        hi = y_up_to_z_up(np.array([self.max], dtype=np.float64))[0]
        # -z swaps which corner is the minimum on that axis.
        return Bounds(
            tuple(float(v) for v in np.minimum(lo, hi)),
            tuple(float(v) for v in np.maximum(lo, hi)),
        )

    @property
    def center(self) -> Tuple[float, float, float]:
        """Centre of the box."""
        return tuple((a + b) * 0.5 for a, b in zip(self.min, self.max))

    @property
    def size(self) -> Tuple[float, float, float]:
        """Edge lengths of the box."""
        return tuple(b - a for a, b in zip(self.min, self.max))


@dataclass(frozen=True)
class FrameInfo:
    """One entry of the manifest's ``frames`` list."""

    frame: int
    time: float
    count: int
    bounds: Optional[Bounds]


@dataclass
class Manifest:
    """A validated ``manifest.json``. Unknown fields are kept in ``raw`` and otherwise ignored."""

    path: str
    """Absolute path of manifest.json."""
    directory: str
    """Absolute path of the cache directory."""
    name: str
    """Name of the cache: the directory's base name."""
    fps: float
    frame_start: int
    frame_end: int
    particle_count: int
    fixed_count: bool
    frames: List[FrameInfo]
    attributes: Dict[str, Dict[str, Any]]
    """Attribute name -> its manifest entry (``name``, ``type``, optional ``encoding``)."""
    formats: Dict[str, Dict[str, Any]]
    bounds: Optional[Bounds]
    raw: Dict[str, Any] = field(repr=False)

    @property
    def id_encoding(self) -> Optional[str]:
        """``"f32"`` or ``"u16x2"`` when the manifest says, else None."""
        entry = self.attributes.get("id")
        if entry is None:
            return None
        return entry.get("encoding")

    def has_format(self, fmt: str) -> bool:
        """True when the cache holds files of format ``fmt`` (``"glb"``, ``"vdb"``, ...)."""
        return fmt in self.formats

    def frame_info(self, frame: int) -> FrameInfo:
        """The manifest entry of ``frame``; CacheError when the cache has no such frame."""
        index = frame - self.frame_start
        if 0 <= index < len(self.frames):
            return self.frames[index]
        raise CacheError(
            f"{self.path}: no frame {frame} (the cache holds frames "
            f"{self.frame_start}..{self.frame_end})"
        )

    def frame_path(self, frame: int, fmt: str = "glb") -> str:
        """Absolute path of ``frame`` in format ``fmt``."""
        spec = self.formats.get(fmt)
        if spec is None or "pattern" not in spec:
            raise CacheError(f"{self.path}: the cache has no {fmt!r} files")
        return os.path.join(self.directory, _expand_pattern(self.path, spec["pattern"], frame))

    def density_path(self, frame: int) -> Optional[str]:
        """Path of the VDB density grid file of ``frame``, or None when the cache has none."""
        pattern = vdb_density_pattern(self)
        if pattern is None:
            return None
        return os.path.join(self.directory, _expand_pattern(self.path, pattern, frame))


@dataclass
class FrameData:
    """The particles of one frame, as numpy arrays with one row per particle."""

    positions: np.ndarray
    """(N, 3) float32, metres."""
    colors: np.ndarray
    """(N, 4) float32, linear RGBA."""
    velocities: Optional[np.ndarray] = None
    """(N, 3) float32, m/s, or None when the frame has no ``_VELOCITY``."""
    ids: Optional[np.ndarray] = None
    """(N,) int64, or None when the frame has no ``_ID``."""
    radius: Optional[np.ndarray] = None
    """(N,) float32, metres, or None when the frame has no ``_RADIUS``."""
    age: Optional[np.ndarray] = None
    """(N,) float32, seconds, or None when the frame has no ``_AGE``."""
    up: str = "+Y"
    """Up axis of ``positions`` and ``velocities``: ``"+Y"`` as stored, ``"+Z"`` after to_z_up."""

    @property
    def count(self) -> int:
        """Number of particles."""
        return int(self.positions.shape[0])

    def to_z_up(self) -> "FrameData":
        """A copy in Blender's +Z-up axes: (x, y, z) -> (x, -z, y). Idempotent."""
        if self.up == "+Z":
            return self
        return replace(
            self,
            positions=y_up_to_z_up(self.positions),
            velocities=None if self.velocities is None else y_up_to_z_up(self.velocities),
            up="+Z",
        )

    @staticmethod
    def empty() -> "FrameData":
        """A frame with no particles."""
        return FrameData(
            positions=np.zeros((0, 3), np.float32), colors=np.zeros((0, 4), np.float32)
        )


def y_up_to_z_up(vectors: np.ndarray) -> np.ndarray:
    """Convert (N, 3) vectors from +Y up (glTF, wisp) to +Z up (Blender): (x, y, z) -> (x, -z, y)."""
    vectors = np.asarray(vectors)
    out = np.empty_like(vectors)
    out[:, 0] = vectors[:, 0]
    out[:, 1] = -vectors[:, 2]
    out[:, 2] = vectors[:, 1]
    return out


# ---------------------------------------------------------------------------------------
# manifest


def load_manifest(path: str) -> Manifest:
    """Read and validate a manifest. ``path`` is a cache directory or its manifest.json."""
    path = os.path.abspath(os.fspath(path))
    if os.path.isdir(path):
        path = os.path.join(path, "manifest.json")
    directory = os.path.dirname(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except FileNotFoundError:
        raise CacheError(
            f"{path}: not found (a directory without manifest.json is not a complete wisp cache)"
        ) from None
    except OSError as err:
        raise CacheError(f"{path}: cannot read: {err.strerror or err}") from None
    try:
        raw = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise CacheError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    except json.JSONDecodeError as err:
        raise CacheError(f"{path}: invalid JSON: {err.msg} (line {err.lineno}, col {err.colno})") from None
    return parse_manifest(raw, path)


def parse_manifest(raw: Any, path: str = "manifest.json") -> Manifest:
    """Validate an already decoded manifest; ``path`` names it in error messages."""
    path = os.path.abspath(path)
    ctx = _Ctx(path)
    if not isinstance(raw, dict):
        raise CacheError(f"{path}: expected a JSON object at the top level")
    fmt = raw.get("format")
    if fmt != FORMAT:
        raise CacheError(f"{path}: not a wisp cache (format is {fmt!r}, expected {FORMAT!r})")
    version = raw.get("format_version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise CacheError(f"{path}: format_version: expected an integer, got {version!r}")
    if version != SUPPORTED_FORMAT_VERSION:
        newer = "newer than" if version > SUPPORTED_FORMAT_VERSION else "not"
        raise CacheError(
            f"{path}: cache format_version {version} is {newer} what this wisp addon reads "
            f"(version {SUPPORTED_FORMAT_VERSION}); install the wisp addon matching the wisp that "
            f"wrote it (wisp_version {raw.get('wisp_version', '?')})"
        )

    up = raw.get("up_axis", "+Y")
    if up != "+Y":
        raise CacheError(f"{path}: up_axis: {up!r} is not supported (format 1 is '+Y' up)")
    units = raw.get("units", "m")
    if units != "m":
        raise CacheError(f"{path}: units: {units!r} is not supported (format 1 is metres, 'm')")

    fps = ctx.number(raw, "fps")
    if not fps > 0:
        raise CacheError(f"{path}: fps: must be positive, got {fps}")
    frame_start = ctx.integer(raw, "frame_start")
    frame_end = ctx.integer(raw, "frame_end")
    if frame_end < frame_start:
        raise CacheError(f"{path}: frame_end ({frame_end}) is before frame_start ({frame_start})")
    particle_count = ctx.integer(raw, "particle_count", minimum=0)
    fixed_count = raw.get("fixed_count", False)
    if not isinstance(fixed_count, bool):
        raise CacheError(f"{path}: fixed_count: expected true or false, got {fixed_count!r}")

    attributes = _parse_attributes(ctx, raw.get("attributes", []))
    formats = _parse_formats(ctx, raw.get("formats"))
    frames = _parse_frames(ctx, raw.get("frames"), frame_start, frame_end, particle_count, fixed_count)
    bounds = None
    if raw.get("bounds") is not None:
        bounds = ctx.bounds(raw["bounds"], "bounds")

    return Manifest(
        path=path,
        directory=os.path.dirname(path),
        name=os.path.basename(os.path.dirname(path)) or "wisp",
        fps=fps,
        frame_start=frame_start,
        frame_end=frame_end,
        particle_count=particle_count,
        fixed_count=fixed_count,
        frames=frames,
        attributes=attributes,
        formats=formats,
        bounds=bounds,
        raw=raw,
    )


def vdb_density_pattern(manifest: Manifest) -> Optional[str]:
    """The file pattern of the VDB density grids, when the manifest lists one.

    Accepted spellings: ``formats.vdb.density`` as a pattern string or as ``{"pattern": ...}``,
    or a separate format ``formats.vdb_density.pattern``. The pattern was checked by
    load_manifest.
    """
    vdb = manifest.formats.get("vdb")
    if vdb is not None:
        density = vdb.get("density")
        if isinstance(density, str):
            return density
        if isinstance(density, dict) and isinstance(density.get("pattern"), str):
            return density["pattern"]
    separate = manifest.formats.get("vdb_density")
    if separate is not None and isinstance(separate.get("pattern"), str):
        return separate["pattern"]
    return None


def vdb_density_grid(manifest: Manifest) -> str:
    """Name of the density grid in the VDB files: ``formats.vdb.density_grid``, else ``density``."""
    vdb = manifest.formats.get("vdb") or {}
    name = vdb.get("density_grid")
    return name if isinstance(name, str) and name else "density"


class _Ctx:
    """Field checks that name the manifest and the JSON path in their errors."""

    def __init__(self, path: str):
        self.path = path

    def fail(self, where: str, msg: str) -> CacheError:
        return CacheError(f"{self.path}: {where}: {msg}")

    def number(self, obj: Dict[str, Any], key: str, where: str = "") -> float:
        where = f"{where}.{key}" if where else key
        if key not in obj:
            raise self.fail(where, "missing")
        value = obj[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(where, f"expected a finite number, got {value!r}")
        return float(value)

    def integer(self, obj: Dict[str, Any], key: str, where: str = "", minimum: Optional[int] = None) -> int:
        where = f"{where}.{key}" if where else key
        if key not in obj:
            raise self.fail(where, "missing")
        value = obj[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where, f"expected an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.fail(where, f"must be at least {minimum}, got {value}")
        return value

    def vec3(self, value: Any, where: str) -> Tuple[float, float, float]:
        if (
            not isinstance(value, list)
            or len(value) != 3
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)
            or not all(math.isfinite(v) for v in value)
        ):
            raise self.fail(where, f"expected three finite numbers, got {value!r}")
        return (float(value[0]), float(value[1]), float(value[2]))

    def bounds(self, value: Any, where: str) -> Bounds:
        if not isinstance(value, dict):
            raise self.fail(where, f"expected an object with min and max, got {value!r}")
        lo = self.vec3(value.get("min"), where + ".min")
        hi = self.vec3(value.get("max"), where + ".max")
        if any(a > b for a, b in zip(lo, hi)):
            raise self.fail(where, f"min {list(lo)} is above max {list(hi)}")
        return Bounds(lo, hi)


def _parse_attributes(ctx: _Ctx, value: Any) -> Dict[str, Dict[str, Any]]:
    if not isinstance(value, list):
        raise ctx.fail("attributes", f"expected a list, got {value!r}")
    out: Dict[str, Dict[str, Any]] = {}
    for i, entry in enumerate(value):
        where = f"attributes[{i}]"
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise ctx.fail(where, f"expected an object with a name, got {entry!r}")
        if entry["name"] in out:
            raise ctx.fail(where, f"attribute {entry['name']!r} is listed twice")
        out[entry["name"]] = entry
    id_entry = out.get("id")
    if id_entry is not None and "encoding" in id_entry:
        if id_entry["encoding"] not in ("f32", "u16x2"):
            raise ctx.fail(
                "attributes[id].encoding",
                f"expected 'f32' or 'u16x2', got {id_entry['encoding']!r}",
            )
    return out


def _parse_formats(ctx: _Ctx, value: Any) -> Dict[str, Dict[str, Any]]:
    if not isinstance(value, dict):
        raise ctx.fail("formats", f"expected an object, got {value!r}")
    for name in sorted(value):
        spec = value[name]
        if not isinstance(spec, dict):
            raise ctx.fail(f"formats.{name}", f"expected an object, got {spec!r}")
        if "pattern" in spec:
            _check_pattern(ctx, spec["pattern"], f"formats.{name}.pattern")
        density = spec.get("density")
        if isinstance(density, dict):
            density = density.get("pattern")
        if density is not None:
            _check_pattern(ctx, density, f"formats.{name}.density")
    glb = value.get("glb")
    if glb is None or "pattern" not in glb:
        raise ctx.fail("formats.glb", "missing: the Blender addon reads the glb frames")
    return value


def _check_pattern(ctx: _Ctx, pattern: Any, where: str) -> None:
    if not isinstance(pattern, str) or not _PATTERN_RE.match(pattern):
        raise ctx.fail(where, f"expected a file name with one %d conversion, got {pattern!r}")
    # Frame files live in the cache directory: no separators, no parent references.
    if "/" in pattern or "\\" in pattern or pattern.startswith("."):
        raise ctx.fail(where, f"{pattern!r} must be a plain file name inside the cache directory")


def _expand_pattern(manifest_path: str, pattern: str, frame: int) -> str:
    try:
        return pattern % frame
    except (TypeError, ValueError) as err:  # only reachable if a caller skipped _check_pattern
        raise CacheError(f"{manifest_path}: bad file pattern {pattern!r}: {err}") from None


def _parse_frames(
    ctx: _Ctx, value: Any, frame_start: int, frame_end: int, particle_count: int, fixed_count: bool
) -> List[FrameInfo]:
    if not isinstance(value, list):
        raise ctx.fail("frames", f"expected a list, got {type(value).__name__}")
    expected = frame_end - frame_start + 1
    if len(value) != expected:
        raise ctx.fail(
            "frames",
            f"has {len(value)} entries, but frame_start..frame_end "
            f"({frame_start}..{frame_end}) is {expected} frames",
        )
    frames = []
    for i, entry in enumerate(value):
        where = f"frames[{i}]"
        if not isinstance(entry, dict):
            raise ctx.fail(where, f"expected an object, got {entry!r}")
        number = ctx.integer(entry, "frame", where)
        if number != frame_start + i:
            raise ctx.fail(where + ".frame", f"expected {frame_start + i} (frames in order), got {number}")
        time = ctx.number(entry, "time", where)
        count = ctx.integer(entry, "count", where, minimum=0)
        if count > particle_count:
            raise ctx.fail(where + ".count", f"{count} is above particle_count {particle_count}")
        if fixed_count and count != particle_count:
            raise ctx.fail(
                where + ".count",
                f"{count} differs from particle_count {particle_count} in a fixed_count cache",
            )
        bounds = None
        if entry.get("bounds") is not None:
            bounds = ctx.bounds(entry["bounds"], where + ".bounds")
        frames.append(FrameInfo(number, time, count, bounds))
    return frames


# ---------------------------------------------------------------------------------------
# glb frames


def read_frame(manifest: Manifest, frame: int) -> FrameData:
    """Read ``frame`` of the cache and check it against the manifest. +Y up, as stored."""
    info = manifest.frame_info(frame)
    path = manifest.frame_path(frame, "glb")
    required = [
        _GLB_NAMES[name] for name in ("velocity", "id", "radius", "age") if name in manifest.attributes
    ]
    data = read_glb(path, expected_count=info.count, required=required, id_encoding=manifest.id_encoding)
    _check_against_manifest(manifest, info, data, path)
    if manifest.fixed_count and data.ids is not None and data.count > 0:
        # Fixed-count caches store particles in id order (docs/cache-format.md).
        if np.any(np.diff(data.ids) <= 0):
            raise CacheError(f"{path}: _ID is not increasing although the cache is fixed_count")
    return data


def _check_against_manifest(manifest: Manifest, info: FrameInfo, data: FrameData, path: str) -> None:
    """A frame must carry exactly the manifest's attributes and lie in its recorded bounds:
    a frame file left over from another run (other attributes, other positions) is refused
    rather than shown."""
    carried = {
        "velocity": data.velocities is not None,
        "id": data.ids is not None,
        "radius": data.radius is not None,
        "age": data.age is not None,
    }
    extra = [name for name, present in carried.items() if present and name not in manifest.attributes]
    if extra:
        raise CacheError(
            f"{path}: carries {', '.join(_GLB_NAMES[n] for n in extra)}, which the manifest's "
            f"attributes do not list (a frame from another run?)"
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


# Manifest attribute name -> glb attribute name.
_GLB_NAMES = {"velocity": "_VELOCITY", "id": "_ID", "radius": "_RADIUS", "age": "_AGE"}


def read_glb(
    path: str,
    expected_count: Optional[int] = None,
    required: Tuple[str, ...] | List[str] = (),
    id_encoding: Optional[str] = None,
) -> FrameData:
    """Read one glb frame. +Y up, as stored.

    ``expected_count`` (from the manifest) must match the vertex count; every glb attribute
    named in ``required`` must be present; ``id_encoding`` (``"f32"``/``"u16x2"``), when
    given, must match the ``_ID`` accessor.
    """
    try:
        with open(path, "rb") as fh:
            blob = fh.read()
    except FileNotFoundError:
        raise CacheError(f"{path}: frame file missing") from None
    except OSError as err:
        raise CacheError(f"{path}: cannot read: {err.strerror or err}") from None
    return parse_glb(blob, path, expected_count, required, id_encoding)


def parse_glb(
    blob: bytes,
    path: str = "<glb>",
    expected_count: Optional[int] = None,
    required: Tuple[str, ...] | List[str] = (),
    id_encoding: Optional[str] = None,
) -> FrameData:
    """Like read_glb, from bytes already in memory; ``path`` names them in errors."""
    doc, bin_chunk = _split_glb(blob, path)
    reader = _Accessors(doc, bin_chunk, path)

    prim = _points_primitive(doc, path, expected_count)
    if prim is None:
        return FrameData.empty()
    attrs = prim.get("attributes")
    if not isinstance(attrs, dict) or "POSITION" not in attrs:
        raise CacheError(f"{path}: the primitive has no POSITION attribute")
    for name in required:
        if name not in attrs:
            raise CacheError(f"{path}: attribute {name} is missing though the manifest lists it")

    positions = reader.read(attrs["POSITION"], "POSITION", ("VEC3",), (5126,))
    count = positions.shape[0]
    if expected_count is not None and count != expected_count:
        raise CacheError(f"{path}: holds {count} particles, the manifest says {expected_count}")
    if not np.isfinite(positions).all():
        raise CacheError(f"{path}: POSITION holds non-finite values")

    def same_count(arr: np.ndarray, name: str) -> np.ndarray:
        if arr.shape[0] != count:
            raise CacheError(f"{path}: {name} has {arr.shape[0]} elements, POSITION has {count}")
        return arr

    if "COLOR_0" in attrs:
        colors = same_count(_read_color(reader, attrs["COLOR_0"]), "COLOR_0")
    else:
        raise CacheError(f"{path}: the primitive has no COLOR_0 attribute")

    velocities = None
    if "_VELOCITY" in attrs:
        velocities = same_count(reader.read(attrs["_VELOCITY"], "_VELOCITY", ("VEC3",), (5126,)), "_VELOCITY")
    ids = None
    if "_ID" in attrs:
        ids = same_count(_read_ids(reader, attrs["_ID"], path, id_encoding), "_ID")
    radius = None
    if "_RADIUS" in attrs:
        radius = same_count(reader.read(attrs["_RADIUS"], "_RADIUS", ("SCALAR",), (5126,)), "_RADIUS")
    age = None
    if "_AGE" in attrs:
        age = same_count(reader.read(attrs["_AGE"], "_AGE", ("SCALAR",), (5126,)), "_AGE")

    return FrameData(
        positions=positions.astype(np.float32, copy=False),
        colors=colors,
        velocities=velocities,
        ids=ids,
        radius=radius,
        age=age,
    )


def _split_glb(blob: bytes, path: str) -> Tuple[Dict[str, Any], bytes]:
    """Check the 12-byte header and the chunks; return the JSON document and the BIN chunk."""
    size = len(blob)
    if size < 12:
        raise CacheError(f"{path}: truncated: {size} bytes, shorter than the 12-byte glb header")
    magic, version, length = struct.unpack_from("<III", blob, 0)
    if magic != _GLB_MAGIC:
        raise CacheError(f"{path}: not a glb file (bad magic {blob[:4]!r})")
    if version != 2:
        raise CacheError(f"{path}: glb container version {version}, expected 2")
    if length != size:
        what = "truncated" if size < length else "corrupt"
        raise CacheError(f"{path}: {what}: the header says {length} bytes, the file has {size}")
    offset = 12
    chunks: List[Tuple[int, bytes]] = []
    while offset < size:
        if size - offset < 8:
            raise CacheError(f"{path}: corrupt: {size - offset} stray bytes after the last chunk")
        chunk_len, chunk_type = struct.unpack_from("<II", blob, offset)
        offset += 8
        if chunk_len > size - offset:
            raise CacheError(
                f"{path}: corrupt: chunk {len(chunks)} claims {chunk_len} bytes, "
                f"only {size - offset} remain"
            )
        chunks.append((chunk_type, blob[offset : offset + chunk_len]))
        offset += chunk_len
    if not chunks or chunks[0][0] != _CHUNK_JSON:
        raise CacheError(f"{path}: corrupt: the first chunk is not JSON")
    try:
        doc = json.loads(chunks[0][1].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CacheError(f"{path}: corrupt JSON chunk: {err}") from None
    if not isinstance(doc, dict):
        raise CacheError(f"{path}: corrupt JSON chunk: expected an object")
    bin_chunk = b""
    if len(chunks) > 1:
        if chunks[1][0] != _CHUNK_BIN:
            raise CacheError(f"{path}: corrupt: the second chunk is not BIN")
        bin_chunk = chunks[1][1]
    return doc, bin_chunk


def _points_primitive(doc: Dict[str, Any], path: str, expected_count: Optional[int]) -> Optional[Dict[str, Any]]:
    """The frame's single POINTS primitive; None for an empty frame with no mesh at all."""
    meshes = doc.get("meshes")
    if not meshes:
        # glTF accessors cannot have count 0, so an empty frame may carry no mesh.
        if expected_count in (None, 0):
            return None
        raise CacheError(f"{path}: holds no mesh, the manifest says {expected_count} particles")
    if not isinstance(meshes, list) or not isinstance(meshes[0], dict):
        raise CacheError(f"{path}: meshes: expected a list of objects")
    prims = meshes[0].get("primitives")
    if not isinstance(prims, list) or not prims or not isinstance(prims[0], dict):
        raise CacheError(f"{path}: meshes[0] has no primitive")
    prim = prims[0]
    mode = prim.get("mode", 4)  # glTF's default mode is TRIANGLES
    if mode != 0:
        raise CacheError(f"{path}: the primitive has mode {mode!r}, expected 0 (POINTS)")
    if "indices" in prim:
        raise CacheError(f"{path}: the POINTS primitive has indices; wisp frames have none")
    return prim


class _Accessors:
    """Reads glTF accessors out of the BIN chunk with every offset and size checked."""

    def __init__(self, doc: Dict[str, Any], bin_chunk: bytes, path: str):
        self.doc = doc
        self.bin = bin_chunk
        self.path = path
        buffers = doc.get("buffers") or []
        if not isinstance(buffers, list):
            raise CacheError(f"{path}: buffers: expected a list")
        if buffers:
            buf0 = buffers[0]
            if not isinstance(buf0, dict) or "uri" in buf0:
                raise CacheError(f"{path}: buffer 0 must be the glb's BIN chunk (no uri)")
            blen = buf0.get("byteLength")
            if isinstance(blen, bool) or not isinstance(blen, int) or blen < 0:
                raise CacheError(f"{path}: buffers[0].byteLength: expected an integer, got {blen!r}")
            if blen > len(bin_chunk):
                raise CacheError(
                    f"{path}: corrupt: buffer 0 claims {blen} bytes, the BIN chunk has {len(bin_chunk)}"
                )
            if len(bin_chunk) - blen > 3:  # the chunk may only pad the buffer to 4 bytes
                raise CacheError(
                    f"{path}: corrupt: BIN chunk is {len(bin_chunk)} bytes for a {blen}-byte buffer"
                )
        self.buffer_len = buffers[0]["byteLength"] if buffers else 0

    def _item(self, key: str, index: Any, what: str) -> Dict[str, Any]:
        items = self.doc.get(key)
        if isinstance(index, bool) or not isinstance(index, int) or not isinstance(items, list):
            raise CacheError(f"{self.path}: {what}: bad {key} index {index!r}")
        if not 0 <= index < len(items) or not isinstance(items[index], dict):
            raise CacheError(f"{self.path}: {what}: {key}[{index}] does not exist")
        return items[index]

    def _int(self, obj: Dict[str, Any], key: str, default: Optional[int], what: str) -> int:
        value = obj.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise CacheError(f"{self.path}: {what}.{key}: expected a non-negative integer, got {value!r}")
        return value

    def read(self, index: Any, name: str, types: Tuple[str, ...], components: Tuple[int, ...]) -> np.ndarray:
        """Accessor ``index`` as an (N,) or (N, k) array of its component dtype (a copy)."""
        acc = self._item("accessors", index, name)
        what = f"{name} (accessor {index})"
        if "sparse" in acc:
            raise CacheError(f"{self.path}: {what}: sparse accessors are not used by wisp")
        acc_type = acc.get("type")
        comp = acc.get("componentType")
        if acc_type not in types or comp not in components:
            raise CacheError(
                f"{self.path}: {what}: type {acc_type} / componentType {comp}, expected "
                f"{' or '.join(types)} of {' or '.join(str(c) for c in components)}"
            )
        count = self._int(acc, "count", None, what)
        width = _TYPE_WIDTHS[acc_type]
        dtype = _COMPONENT_DTYPES[comp]
        elem = width * dtype.itemsize
        if "bufferView" not in acc:
            raise CacheError(f"{self.path}: {what}: has no bufferView")
        view = self._item("bufferViews", acc["bufferView"], what)
        if view.get("buffer", 0) != 0:
            raise CacheError(f"{self.path}: {what}: bufferView refers to buffer {view.get('buffer')!r}")
        v_off = self._int(view, "byteOffset", 0, what + " bufferView")
        v_len = self._int(view, "byteLength", None, what + " bufferView")
        if v_off + v_len > self.buffer_len:
            raise CacheError(
                f"{self.path}: corrupt: {what}: bufferView bytes {v_off}..{v_off + v_len} "
                f"exceed the {self.buffer_len}-byte buffer"
            )
        stride = view.get("byteStride", elem)
        if isinstance(stride, bool) or not isinstance(stride, int) or stride < elem:
            raise CacheError(f"{self.path}: {what}: byteStride {stride!r} is smaller than an element")
        a_off = self._int(acc, "byteOffset", 0, what)
        needed = 0 if count == 0 else a_off + stride * (count - 1) + elem
        if needed > v_len:
            raise CacheError(
                f"{self.path}: corrupt: {what}: {count} elements need {needed} bytes, "
                f"the bufferView has {v_len}"
            )
        if count == 0:
            shape = (0,) if width == 1 else (0, width)
            return np.zeros(shape, dtype)
        start = v_off + a_off
        raw = np.frombuffer(self.bin, dtype=np.uint8, count=stride * (count - 1) + elem, offset=start)
        if stride == elem:
            arr = raw.view(dtype)
        else:
            rows = np.lib.stride_tricks.as_strided(raw, shape=(count, elem), strides=(stride, 1))
            arr = np.ascontiguousarray(rows).view(dtype)
        arr = arr.reshape((count,) if width == 1 else (count, width))
        return arr.copy()


def _read_color(reader: _Accessors, index: Any) -> np.ndarray:
    """COLOR_0 as (N, 4) float32: VEC3/VEC4 float, or normalised u8/u16 (glTF allows all)."""
    acc = reader._item("accessors", index, "COLOR_0")
    arr = reader.read(index, "COLOR_0", ("VEC3", "VEC4"), (5126, 5121, 5123))
    if arr.dtype != np.float32:
        if not acc.get("normalized", False):
            raise CacheError(f"{reader.path}: COLOR_0: integer colours must be normalized")
        arr = arr.astype(np.float32) / float(np.iinfo(arr.dtype).max)
    if arr.shape[1] == 3:
        arr = np.concatenate([arr, np.ones((arr.shape[0], 1), np.float32)], axis=1)
    if not np.isfinite(arr).all():
        raise CacheError(f"{reader.path}: COLOR_0 holds non-finite values")
    return arr.astype(np.float32, copy=False)


def _read_ids(reader: _Accessors, index: Any, path: str, encoding: Optional[str]) -> np.ndarray:
    """_ID in either encoding of the doc, as int64."""
    acc = reader._item("accessors", index, "_ID")
    found = "u16x2" if acc.get("type") == "VEC2" else "f32"
    if encoding is not None and encoding != found:
        raise CacheError(f"{path}: _ID is stored as {found}, the manifest says {encoding}")
    if found == "u16x2":
        if acc.get("normalized", False):
            raise CacheError(f"{path}: _ID: u16x2 ids must not be normalized")
        pairs = reader.read(index, "_ID", ("VEC2",), (5123,)).astype(np.int64)
        return pairs[:, 0] + (pairs[:, 1] << 16)
    values = reader.read(index, "_ID", ("SCALAR",), (5126,))
    if not np.isfinite(values).all() or np.any(values < 0) or np.any(values >= MAX_ID_F32):
        raise CacheError(f"{path}: _ID holds values outside 0..2^24 (f32 ids must be exact)")
    ids = values.astype(np.int64)
    if np.any(ids != values):
        raise CacheError(f"{path}: _ID holds non-integer values")
    return ids
