"""One glb frame of a wisp cache (docs/cache-format.md): a single POINTS primitive, or the
instanced layout (one node whose EXT_mesh_gpu_instancing attributes hold one element per
particle), whose accessors are read with numpy, every offset and size checked. Plain Python +
numpy, no bpy.

Nothing read from a file is ever evaluated: JSON goes through ``json.loads`` and binary data
through ``struct`` and ``numpy.frombuffer``.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, replace
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from .manifest import CacheError, y_up_to_z_up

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

# Manifest attribute name -> glb attribute name (of a points primitive).
GLB_NAMES = {
    "velocity": "_VELOCITY",
    "id": "_ID",
    "radius": "_RADIUS",
    "age": "_AGE",
    "orientation": "_ORIENTATION",
}

INSTANCING = "EXT_mesh_gpu_instancing"
# A points primitive's attribute name -> the instanced layout's name for the same data.
INSTANCED_NAMES = {"POSITION": "TRANSLATION", "COLOR_0": "_COLOR_0", "_ORIENTATION": "ROTATION"}

UNIT_TOLERANCE = 1e-3
"""How far from 1 a stored quaternion's length may be (the solver keeps it to 1e-6)."""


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
    orientations: Optional[np.ndarray] = None
    """(N, 4) float32 unit quaternions x, y, z, w (rest frame -> world), or None when the
    frame has no ``_ORIENTATION`` (``ROTATION`` in the instanced layout)."""
    scale: Optional[np.ndarray] = None
    """(N, 3) float32 instance scale (radius x instance_scale) of an instanced frame, else None."""
    up: str = "+Y"
    """Up axis of positions, velocities and orientations: ``"+Y"`` as stored, ``"+Z"`` after
    to_z_up."""

    @property
    def count(self) -> int:
        """Number of particles."""
        return int(self.positions.shape[0])

    def to_z_up(self) -> "FrameData":
        """A copy in Blender's +Z-up axes: (x, y, z) -> (x, -z, y) for points and vectors, the
        same for a quaternion's vector part (w kept), and scale's y and z swapped. Idempotent."""
        if self.up == "+Z":
            return self
        return replace(
            self,
            positions=y_up_to_z_up(self.positions),
            velocities=None if self.velocities is None else y_up_to_z_up(self.velocities),
            orientations=None if self.orientations is None else quat_y_up_to_z_up(self.orientations),
            scale=None if self.scale is None else self.scale[:, [0, 2, 1]],
            up="+Z",
        )

    @staticmethod
    def empty() -> "FrameData":
        """A frame with no particles."""
        return FrameData(
            positions=np.zeros((0, 3), np.float32), colors=np.zeros((0, 4), np.float32)
        )


def quat_y_up_to_z_up(quats: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions x, y, z, w of rotations in +Y-up axes -> the same rotations in
    Blender's +Z-up axes. The axis change is the rotation r of +90 degrees about X, so a
    rotation q becomes r q r^-1: its vector part turns like a point, (x, y, z) -> (x, -z, y),
    and w stays."""
    q = np.asarray(quats)
    out = np.empty_like(q)
    out[:, 0] = q[:, 0]
    out[:, 1] = -q[:, 2]
    out[:, 2] = q[:, 1]
    out[:, 3] = q[:, 3]
    return out


def quat_to_euler_xyz(quats: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions x, y, z, w -> (N, 3) float32 Euler angles in radians, Blender's
    XYZ order (R = Rz(c) Ry(b) Rx(a)): the Rotation Blender 3.x's Instance on Points takes."""
    # float64: near b = +-90 degrees a and c come from entries of size cos(b), which float32
    # would leave too coarse. Contiguous columns: strided ones took about 3x the time here.
    q = np.asarray(quats, np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True) if q.shape[0] else q
    x, y, z, w = (np.ascontiguousarray(c) for c in q.T)
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r10 = 2.0 * (x * y + w * z)
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    cos_b = np.hypot(r00, r10)
    a = np.arctan2(r21, r22)
    b = np.arctan2(-r20, cos_b)
    c = np.arctan2(r10, r00)
    # At b = +-90 degrees only a - c (or a + c) is defined: put it all in a.
    lock = cos_b < 1e-9
    if np.any(lock):
        r11 = 1.0 - 2.0 * (x * x + z * z)
        r12 = 2.0 * (y * z - w * x)
        a = np.where(lock, np.arctan2(-r12, r11), a)
        c = np.where(lock, 0.0, c)
    return np.stack([a, b, c], axis=1).astype(np.float32)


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
    """Like read_glb, from bytes already in memory; ``path`` names them in errors.

    Reads both layouts; ``required`` names a points primitive's attributes (``_ORIENTATION``
    is ``ROTATION`` in an instanced frame)."""
    doc, bin_chunk = _split_glb(blob, path)
    reader = _Accessors(doc, bin_chunk, path)

    layout = _frame_layout(doc, path, expected_count)
    if layout is None:
        return FrameData.empty()
    attrs = layout.attributes
    if "POSITION" not in attrs:
        raise CacheError(f"{path}: the {layout.what} has no {layout.stored('POSITION')} attribute")
    for name in required:
        if name not in attrs:
            raise CacheError(
                f"{path}: attribute {layout.stored(name)} is missing though the manifest lists it"
            )

    positions = reader.read(attrs["POSITION"], layout.stored("POSITION"), ("VEC3",), (5126,))
    count = positions.shape[0]
    if expected_count is not None and count != expected_count:
        raise CacheError(f"{path}: holds {count} particles, the manifest says {expected_count}")
    if not np.isfinite(positions).all():
        raise CacheError(f"{path}: {layout.stored('POSITION')} holds non-finite values")

    def same_count(arr: np.ndarray, name: str) -> np.ndarray:
        if arr.shape[0] != count:
            raise CacheError(
                f"{path}: {layout.stored(name)} has {arr.shape[0]} elements, "
                f"{layout.stored('POSITION')} has {count}"
            )
        return arr

    def floats(name: str, acc_type: str) -> Optional[np.ndarray]:
        if name not in attrs:
            return None
        return same_count(reader.read(attrs[name], layout.stored(name), (acc_type,), (5126,)), name)

    if "COLOR_0" not in attrs:
        raise CacheError(f"{path}: the {layout.what} has no {layout.stored('COLOR_0')} attribute")
    colors = same_count(_read_color(reader, attrs["COLOR_0"], layout.stored("COLOR_0")), "COLOR_0")
    ids = None
    if "_ID" in attrs:
        ids = same_count(_read_ids(reader, attrs["_ID"], path, id_encoding), "_ID")
    orientations = floats("_ORIENTATION", "VEC4")
    if orientations is not None:
        _check_unit(orientations, path, layout.stored("_ORIENTATION"))
    scale = None
    if layout.instanced:
        scale = floats("SCALE", "VEC3")
        if scale is None or not np.isfinite(scale).all():
            raise CacheError(f"{path}: the instanced node's SCALE is missing or non-finite")

    return FrameData(
        positions=positions.astype(np.float32, copy=False),
        colors=colors,
        velocities=floats("_VELOCITY", "VEC3"),
        ids=ids,
        radius=floats("_RADIUS", "SCALAR"),
        age=floats("_AGE", "SCALAR"),
        orientations=orientations,
        scale=scale,
    )


def read_instance_mesh(path: str) -> Tuple[np.ndarray, np.ndarray]:
    """The instance mesh of an instanced glb frame: (positions (N, 3) float32, triangles
    (M, 3) uint32), +Y up as stored. A frame without a mesh (no particles) is an error."""
    try:
        with open(path, "rb") as fh:
            blob = fh.read()
    except OSError as err:
        raise CacheError(f"{path}: cannot read: {err.strerror or err}") from None
    doc, bin_chunk = _split_glb(blob, path)
    if _instancing(doc, path) is None:
        raise CacheError(f"{path}: not an instanced frame (no EXT_mesh_gpu_instancing)")
    meshes = doc.get("meshes")
    prims = meshes[0].get("primitives") if isinstance(meshes, list) and meshes else None
    if not isinstance(prims, list) or not prims or not isinstance(prims[0], dict):
        raise CacheError(f"{path}: the instanced node has no mesh primitive")
    prim = prims[0]
    attrs = prim.get("attributes") if isinstance(prim.get("attributes"), dict) else {}
    if "POSITION" not in attrs or "indices" not in prim:
        raise CacheError(f"{path}: the instance mesh needs POSITION and indices")
    reader = _Accessors(doc, bin_chunk, path)
    positions = reader.read(attrs["POSITION"], "POSITION", ("VEC3",), (5126,))
    indices = reader.read(prim["indices"], "indices", ("SCALAR",), (5121, 5123, 5125))
    if len(indices) % 3 or (len(indices) and int(indices.max()) >= len(positions)):
        raise CacheError(f"{path}: the instance mesh's indices are not triangles of its vertices")
    return positions.astype(np.float32), indices.astype(np.uint32).reshape(-1, 3)


def _check_unit(quats: np.ndarray, path: str, name: str) -> None:
    """Orientations must be finite unit quaternions: anything else would shear the instances."""
    if not np.isfinite(quats).all():
        raise CacheError(f"{path}: {name} holds non-finite values")
    norms = np.linalg.norm(quats.astype(np.float64), axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > UNIT_TOLERANCE)
    if bad.size:
        raise CacheError(
            f"{path}: {name}[{bad[0]}] has length {norms[bad[0]]:.6g}, not a unit quaternion"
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


@dataclass
class _Layout:
    """Where a frame's per-particle attributes are, under a points primitive's names."""

    attributes: Dict[str, Any]
    """Points-primitive name (``POSITION``, ``_ORIENTATION``, ...; ``SCALE``) -> accessor index."""
    instanced: bool

    @property
    def what(self) -> str:
        return "instanced node" if self.instanced else "primitive"

    def stored(self, name: str) -> str:
        """The name the file uses for ``name``."""
        return INSTANCED_NAMES.get(name, name) if self.instanced else name


def _frame_layout(doc: Dict[str, Any], path: str, expected_count: Optional[int]) -> Optional[_Layout]:
    """The frame's attributes; None for an empty frame with no mesh at all."""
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
    instancing = _instancing(doc, path)
    if instancing is not None:
        renamed = {v: k for k, v in INSTANCED_NAMES.items()}
        return _Layout({renamed.get(k, k): v for k, v in instancing.items()}, instanced=True)
    prim = prims[0]
    mode = prim.get("mode", 4)  # glTF's default mode is TRIANGLES
    if mode != 0:
        raise CacheError(f"{path}: the primitive has mode {mode!r}, expected 0 (POINTS)")
    if "indices" in prim:
        raise CacheError(f"{path}: the POINTS primitive has indices; wisp frames have none")
    attrs = prim.get("attributes")
    if not isinstance(attrs, dict):
        raise CacheError(f"{path}: the primitive has no POSITION attribute")
    return _Layout(attrs, instanced=False)


def _instancing(doc: Dict[str, Any], path: str) -> Optional[Dict[str, Any]]:
    """The attributes of the frame node's EXT_mesh_gpu_instancing, or None for a points frame.
    The instance mesh itself (meshes[0]) is not read: Blender instances an object of its own."""
    nodes = doc.get("nodes")
    if not isinstance(nodes, list) or not nodes or not isinstance(nodes[0], dict):
        return None
    ext = nodes[0].get("extensions")
    if not isinstance(ext, dict) or INSTANCING not in ext:
        return None
    attrs = ext[INSTANCING].get("attributes") if isinstance(ext[INSTANCING], dict) else None
    if not isinstance(attrs, dict):
        raise CacheError(f"{path}: nodes[0].extensions.{INSTANCING}.attributes: expected an object")
    return attrs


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


def _read_color(reader: _Accessors, index: Any, name: str = "COLOR_0") -> np.ndarray:
    """COLOR_0 (``_COLOR_0`` of instances) as (N, 4) float32: VEC3/VEC4 float, or normalised
    u8/u16 (glTF allows all)."""
    acc = reader._item("accessors", index, name)
    arr = reader.read(index, name, ("VEC3", "VEC4"), (5126, 5121, 5123))
    if arr.dtype != np.float32:
        if not acc.get("normalized", False):
            raise CacheError(f"{reader.path}: {name}: integer colours must be normalized")
        arr = arr.astype(np.float32) / float(np.iinfo(arr.dtype).max)
    if arr.shape[1] == 3:
        arr = np.concatenate([arr, np.ones((arr.shape[0], 1), np.float32)], axis=1)
    if not np.isfinite(arr).all():
        raise CacheError(f"{reader.path}: {name} holds non-finite values")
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
