"""The manifest of a wisp cache (docs/cache-format.md, format v1). Plain Python + numpy, no bpy.

``load_manifest`` reads a cache directory's ``manifest.json`` and checks every field the addon
uses, raising :class:`CacheError` with a message that names the file and the JSON path. The
manifest's JSON Schema (``docs/manifest.schema.json``) is generated from the writer's Rust types;
the tests hold this reader to it.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

FORMAT = "wisp-cache"
"""Value of the manifest's ``format`` field."""

SUPPORTED_FORMAT_VERSION = 1
"""The only ``format_version`` this reader understands."""

# A manifest pattern holds one integer conversion such as %04d; anything else is refused
# before it is ever used with the % operator.
_PATTERN_RE = re.compile(r"^(?:[^%]|%%)*%0?\d*d(?:[^%]|%%)*$")


class CacheError(Exception):
    """A cache, manifest or frame file that cannot be read; the message says why."""


def y_up_to_z_up(vectors: np.ndarray) -> np.ndarray:
    """Convert (N, 3) vectors from +Y up (glTF, wisp) to +Z up (Blender): (x, y, z) -> (x, -z, y)."""
    vectors = np.asarray(vectors)
    out = np.empty_like(vectors)
    out[:, 0] = vectors[:, 0]
    out[:, 1] = -vectors[:, 2]
    out[:, 2] = vectors[:, 1]
    return out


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
    target_bounds: Optional[Bounds] = None
    """Box around the keyframes' destinations (what renders frame); None without keyframes."""
    floor: Optional[float] = None
    """Height (+Y up) of the scene's floor collider, when it has one."""
    instance: Optional[str] = None
    """``formats.glb.instance`` of an instanced cache (``"quad"`` or a mesh file's name): its
    glb frames are EXT_mesh_gpu_instancing nodes. None for point frames."""
    instance_scale: float = 1.0
    """``formats.glb.instance_scale``: an instanced frame's SCALE is radius x this."""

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


def load_manifest(path: str) -> Manifest:
    """Read and validate a manifest. ``path`` is a cache directory or its manifest.json."""
    path = os.path.abspath(os.fspath(path))
    if os.path.isdir(path):
        path = os.path.join(path, "manifest.json")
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
    instance, instance_scale = _parse_instance(ctx, formats["glb"], attributes)
    frames = _parse_frames(ctx, raw.get("frames"), frame_start, frame_end, particle_count, fixed_count)
    bounds = None
    if raw.get("bounds") is not None:
        bounds = ctx.bounds(raw["bounds"], "bounds")
    target_bounds = None
    if raw.get("target_bounds") is not None:
        target_bounds = ctx.bounds(raw["target_bounds"], "target_bounds")
    floor = None
    if raw.get("floor") is not None:
        floor = ctx.number(raw, "floor")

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
        target_bounds=target_bounds,
        floor=floor,
        instance=instance,
        instance_scale=instance_scale,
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


def _parse_instance(
    ctx: _Ctx, glb: Dict[str, Any], attributes: Dict[str, Dict[str, Any]]
) -> Tuple[Optional[str], float]:
    """formats.glb.instance and instance_scale (both or neither); instanced caches always
    carry orientation (docs/cache-format.md, *Instanced glb frames*)."""
    if "instance" not in glb:
        return None, 1.0
    instance = glb["instance"]
    if not isinstance(instance, str) or not instance:
        raise ctx.fail("formats.glb.instance", f"expected a mesh name, got {instance!r}")
    scale = ctx.number(glb, "instance_scale", "formats.glb")
    if not scale > 0:
        raise ctx.fail("formats.glb.instance_scale", f"must be positive, got {scale}")
    if "orientation" not in attributes:
        raise ctx.fail("attributes", "an instanced cache (formats.glb.instance) must list orientation")
    return instance, scale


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
