"""Unit tests of wisp_blender.cache, the bpy-free reader, against the independent fixture writer."""

from __future__ import annotations

import json
import os
import struct
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "..", "blender_addon"))

import wisp_fixture as fx  # noqa: E402
from wisp_blender import cache  # noqa: E402
from wisp_blender.cache import CacheError  # noqa: E402


@pytest.fixture
def anim_cache(tmp_path):
    frames = fx.anim_frames(empty_last=True)
    fx.write_cache(str(tmp_path / "anim"), frames)
    return tmp_path / "anim", frames


def one_frame(n=5, **kw):
    frames = fx.anim_frames(n_frames=1, first_count=n, later_count=n)
    f = frames[0]
    f.update(kw)
    return f


def glb_of(f, **kw):
    return fx.glb_bytes(f["positions"], f["colors"], f.get("velocities"), f.get("ids"),
                        f.get("radius"), f.get("age"), **kw)


def rewrite_json(blob, edit):
    """Decode a glb, let ``edit`` change its JSON document, and reassemble it with right lengths."""
    json_len = struct.unpack_from("<I", blob, 12)[0]
    doc = json.loads(blob[20:20 + json_len])
    bin_len = struct.unpack_from("<I", blob, 20 + json_len)[0]
    binary = blob[28 + json_len:28 + json_len + bin_len]
    edit(doc)
    return fx.assemble_glb(json.dumps(doc).encode(), binary)


# --- manifest ----------------------------------------------------------------------------

def test_manifest_fields_read(anim_cache):
    path, frames = anim_cache
    m = cache.load_manifest(str(path))
    assert m.name == "anim"
    assert (m.frame_start, m.frame_end, m.fps) == (1, 7, 24.0)
    assert m.particle_count == 64 and m.fixed_count is False
    assert [f.count for f in m.frames] == [40, 40, 40, 64, 64, 64, 0]
    assert m.frames[6].bounds is None and m.frames[5].bounds is not None
    assert m.id_encoding == "f32"
    assert m.frame_path(3) == os.path.join(str(path), "frame_0003.glb")
    assert m.bounds.max[1] == pytest.approx(0.5 + 0.1 * 5)
    # manifest.json itself is also accepted as the path.
    assert cache.load_manifest(str(path / "manifest.json")).frames == m.frames


def write_manifest(tmp_path, edit):
    frames = fx.anim_frames(n_frames=2, first_count=3, later_count=3)
    d = tmp_path / "c"
    raw = fx.write_cache(str(d), frames)
    edit(raw)
    (d / "manifest.json").write_text(json.dumps(raw))
    return d


def test_newer_format_version_refused(tmp_path):
    d = write_manifest(tmp_path, lambda m: m.update(format_version=2))
    with pytest.raises(CacheError, match=r"format_version 2 is newer than .* \(version 1\)"):
        cache.load_manifest(str(d))


def test_unknown_format_refused(tmp_path):
    d = write_manifest(tmp_path, lambda m: m.update(format="other-cache"))
    with pytest.raises(CacheError, match="not a wisp cache"):
        cache.load_manifest(str(d))


def test_unknown_fields_ignored(tmp_path):
    d = write_manifest(tmp_path, lambda m: m.update(future_field={"x": 1}))
    assert cache.load_manifest(str(d)).raw["future_field"] == {"x": 1}


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda m: m.pop("fps"), r"fps: missing"),
        (lambda m: m.update(fps=0), r"fps: must be positive"),
        (lambda m: m.update(frame_end="2"), r"frame_end: expected an integer"),
        (lambda m: m.update(frame_end=0), r"frame_end \(0\) is before frame_start"),
        (lambda m: m["frames"].pop(), r"frames: has 1 entries"),
        (lambda m: m["frames"][1].update(frame=7), r"frames\[1\]\.frame: expected 2"),
        (lambda m: m["frames"][0].update(count=9), r"frames\[0\]\.count: 9 is above particle_count"),
        (lambda m: m["frames"][0].update(count=2), r"differs from particle_count 3 in a fixed_count"),
        (lambda m: m.update(up_axis="+Z"), r"up_axis"),
        (lambda m: m["formats"].pop("glb"), r"formats\.glb: missing"),
        (lambda m: m["formats"]["glb"].update(pattern="../x_%04d.glb"), r"plain file name"),
        (lambda m: m["formats"]["glb"].update(pattern="frame_%s.glb"), r"one %d conversion"),
        (lambda m: m["formats"]["glb"].update(pattern="f_%04d_%d.glb"), r"one %d conversion"),
        (lambda m: m["bounds"].update(min=[0, "a", 0]), r"bounds\.min: expected three finite numbers"),
        (lambda m: m["attributes"][3].update(encoding="u8"), r"encoding: expected 'f32' or 'u16x2'"),
    ],
)
def test_bad_manifest_fields(tmp_path, edit, message):
    d = write_manifest(tmp_path, edit)
    with pytest.raises(CacheError, match=message):
        cache.load_manifest(str(d))


def test_percent_escape_in_pattern(tmp_path):
    d = write_manifest(tmp_path, lambda m: m["formats"]["glb"].update(pattern="f_100%%_%04d.glb"))
    assert cache.load_manifest(str(d)).frame_path(2).endswith("f_100%_0002.glb")


def test_missing_and_invalid_manifest(tmp_path):
    with pytest.raises(CacheError, match="not a complete wisp cache"):
        cache.load_manifest(str(tmp_path))
    (tmp_path / "manifest.json").write_text('{"format": "wisp-cache",')
    with pytest.raises(CacheError, match=r"invalid JSON: .*line 1"):
        cache.load_manifest(str(tmp_path))


def test_vdb_density_pattern(tmp_path):
    d = write_manifest(tmp_path, lambda m: m["formats"].update(
        vdb={"pattern": "frame_%04d.vdb", "density": "density_%04d.vdb"}))
    m = cache.load_manifest(str(d))
    assert m.density_path(2) == os.path.join(str(d), "density_0002.vdb")
    assert cache.vdb_density_grid(m) == "density"
    d2 = write_manifest(tmp_path / "b", lambda m: m["formats"].update(vdb={"pattern": "frame_%04d.vdb"}))
    assert cache.load_manifest(str(d2)).density_path(2) is None
    # As wisp-export writes it: points pattern, density pattern and grid name side by side.
    d3 = write_manifest(tmp_path / "c", lambda m: m["formats"].update(vdb={
        "pattern": "points_%04d.vdb", "density": "density_%04d.vdb", "density_grid": "smoke"}))
    m3 = cache.load_manifest(str(d3))
    assert m3.density_path(3).endswith("density_0003.vdb") and cache.vdb_density_grid(m3) == "smoke"
    assert m3.frame_path(3, "vdb").endswith("points_0003.vdb")


# --- glb frames --------------------------------------------------------------------------

def test_frames_read_exactly(anim_cache):
    path, frames = anim_cache
    m = cache.load_manifest(str(path))
    empty = cache.read_frame(m, 7)  # no mesh, no buffer
    assert empty.count == 0 and empty.positions.shape == (0, 3) and empty.colors.shape == (0, 4)
    for k in (1, 3, 4, 6):  # 3 -> 4 is where the count changes
        data = cache.read_frame(m, k)
        src = frames[k - 1]
        assert data.count == src["positions"].shape[0]
        np.testing.assert_array_equal(data.positions, src["positions"])
        np.testing.assert_array_equal(data.colors, src["colors"])
        np.testing.assert_array_equal(data.velocities, src["velocities"])
        np.testing.assert_array_equal(data.ids, src["ids"])
        np.testing.assert_array_equal(data.radius, src["radius"])
        np.testing.assert_array_equal(data.age, src["age"])
        assert data.up == "+Y"


def test_axis_conversion():
    f = one_frame(n=2)
    f["positions"] = np.array([[1.0, 2.0, 3.0], [-4.0, 5.0, -6.0]], np.float32)
    f["velocities"] = np.array([[0.1, 0.2, 0.3], [0.0, -1.0, 2.0]], np.float32)
    data = cache.parse_glb(glb_of(f)).to_z_up()
    np.testing.assert_array_equal(data.positions, [[1.0, -3.0, 2.0], [-4.0, 6.0, 5.0]])
    np.testing.assert_allclose(data.velocities, [[0.1, -0.3, 0.2], [0.0, -2.0, -1.0]])
    assert data.up == "+Z" and data.to_z_up() is data
    b = cache.Bounds((-1.0, 0.0, -2.0), (1.0, 3.0, 5.0)).to_z_up()
    assert b.min == (-1.0, -5.0, 0.0) and b.max == (1.0, 2.0, 3.0)


def test_both_id_encodings():
    ids = np.array([0, 1, 65535, 65536, (1 << 24) + 7, (1 << 32) - 1], np.int64)
    f = one_frame(n=ids.size, ids=ids)
    data = cache.parse_glb(glb_of(f, id_encoding="u16x2"), id_encoding="u16x2")
    np.testing.assert_array_equal(data.ids, ids)
    small = ids[:5].copy()
    small[4] = (1 << 24) - 1
    f = one_frame(n=small.size, ids=small)
    np.testing.assert_array_equal(cache.parse_glb(glb_of(f), id_encoding="f32").ids, small)


def test_id_encoding_must_match_manifest():
    f = one_frame(n=3)
    with pytest.raises(CacheError, match="stored as u16x2, the manifest says f32"):
        cache.parse_glb(glb_of(f, id_encoding="u16x2"), "x.glb", id_encoding="f32")


def test_f32_ids_must_be_exact_integers():
    data = bytearray(glb_of(one_frame(n=3)))
    json_len = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(bytes(data[20:20 + json_len]))
    id_acc = doc["meshes"][0]["primitives"][0]["attributes"]["_ID"]
    view = doc["bufferViews"][doc["accessors"][id_acc]["bufferView"]]
    struct.pack_into("<f", data, 28 + json_len + view["byteOffset"], 1.5)
    with pytest.raises(CacheError, match="non-integer"):
        cache.parse_glb(bytes(data))


@pytest.mark.parametrize("cut", [0, 5, 11, 12, 19, 40, -1, -17])
def test_truncated_glb(cut):
    blob = glb_of(one_frame())
    with pytest.raises(CacheError, match="truncated|corrupt"):
        cache.parse_glb(blob[:cut] if cut >= 0 else blob[:len(blob) + cut], "f.glb")


def test_truncated_file_on_disk_names_it(anim_cache):
    path, _ = anim_cache
    target = path / "frame_0002.glb"
    target.write_bytes(target.read_bytes()[:100])
    m = cache.load_manifest(str(path))
    with pytest.raises(CacheError, match=r"frame_0002\.glb: truncated"):
        cache.read_frame(m, 2)


def test_frames_are_checked_against_the_manifest_crc32(anim_cache):
    """wisp records each frame's CRC-32 (``crc32``): a frame that still parses but whose bytes
    changed (a flipped bit in a position) is refused, naming it; an intact one reads."""
    import zlib

    path, _ = anim_cache
    target = path / "frame_0002.glb"
    blob = bytearray(target.read_bytes())
    manifest = json.loads((path / "manifest.json").read_text())
    manifest["crc32"] = {"frame_0002.glb": zlib.crc32(bytes(blob))}
    (path / "manifest.json").write_text(json.dumps(manifest))
    m = cache.load_manifest(str(path))
    assert cache.read_frame(m, 2).count > 0
    blob[-5] ^= 0x01  # the BIN chunk's last float: still a valid glb
    target.write_bytes(bytes(blob))
    with pytest.raises(CacheError, match=r"frame_0002\.glb: damaged: its CRC-32 is \d+, the manifest records"):
        cache.read_frame(m, 2)
    manifest["crc32"] = {"frame_0002.glb": "abc"}
    (path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(CacheError, match=r"crc32\.frame_0002\.glb: expected an integer"):
        cache.read_frame(cache.load_manifest(str(path)), 2)


def test_missing_frame_file(anim_cache):
    path, _ = anim_cache
    os.remove(path / "frame_0005.glb")
    m = cache.load_manifest(str(path))
    with pytest.raises(CacheError, match=r"frame_0005\.glb: frame file missing"):
        cache.read_frame(m, 5)
    with pytest.raises(CacheError, match=r"no frame 9 \(the cache holds frames 1\.\.7\)"):
        cache.read_frame(m, 9)


def test_bad_magic_and_version():
    blob = bytearray(glb_of(one_frame()))
    blob[0:4] = b"GLTF"
    with pytest.raises(CacheError, match="not a glb file"):
        cache.parse_glb(bytes(blob))
    blob = bytearray(glb_of(one_frame()))
    struct.pack_into("<I", blob, 4, 1)
    with pytest.raises(CacheError, match="container version 1"):
        cache.parse_glb(bytes(blob))


def test_chunk_length_past_end():
    blob = bytearray(glb_of(one_frame()))
    json_len = struct.unpack_from("<I", blob, 12)[0]
    struct.pack_into("<I", blob, 20 + json_len, 10 ** 6)  # BIN chunk claims a megabyte
    with pytest.raises(CacheError, match=r"chunk 1 claims 1000000 bytes"):
        cache.parse_glb(bytes(blob))


def test_count_must_match_manifest():
    with pytest.raises(CacheError, match="holds 5 particles, the manifest says 6"):
        cache.parse_glb(glb_of(one_frame(n=5)), "f.glb", expected_count=6)


def test_required_attribute_missing():
    f = one_frame()
    f["velocities"] = None
    with pytest.raises(CacheError, match="_VELOCITY is missing"):
        cache.parse_glb(glb_of(f), required=["_VELOCITY"])


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d["accessors"][0].update(count=500), r"POSITION \(accessor 0\): 500 elements need"),
        (lambda d: d["accessors"][1].update(count=4), r"COLOR_0 has 4 elements, POSITION has 5"),
        (lambda d: d["bufferViews"][0].update(byteLength=10 ** 5), r"exceed the \d+-byte buffer"),
        (lambda d: d["buffers"][0].update(byteLength=10 ** 5), r"buffer 0 claims 100000 bytes"),
        (lambda d: d["accessors"][0].update(componentType=5123), r"componentType 5123, expected VEC3"),
        (lambda d: d["accessors"][0].update(bufferView=99), r"bufferViews\[99\] does not exist"),
        (lambda d: d["meshes"][0]["primitives"][0].pop("mode"), r"mode 4, expected 0 \(POINTS\)"),
        (lambda d: d["meshes"][0]["primitives"][0]["attributes"].pop("COLOR_0"), r"no COLOR_0"),
        (lambda d: d["accessors"][0].update(sparse={}), r"sparse"),
        (lambda d: d["buffers"][0].update(uri="x.bin"), r"no uri"),
        (lambda d: d["bufferViews"][0].update(byteStride=4), r"byteStride 4 is smaller"),
    ],
)
def test_corrupt_json(edit, message):
    blob = rewrite_json(glb_of(one_frame(n=5)), edit)
    with pytest.raises(CacheError, match=message):
        cache.parse_glb(blob, "f.glb")


def test_garbage_json_chunk():
    blob = fx.assemble_glb(b"{not json", b"\0" * 8)
    with pytest.raises(CacheError, match="corrupt JSON chunk"):
        cache.parse_glb(blob)


def test_non_finite_position():
    f = one_frame(n=3)
    f["positions"][1, 2] = np.nan
    with pytest.raises(CacheError, match="non-finite"):
        cache.parse_glb(glb_of(f))


def test_interleaved_stride_and_u8_colour():
    """A valid glTF layout wisp does not write (stride, normalised u8 COLOR_0 VEC3) still reads."""
    pos = np.array([[0, 1, 2], [3, 4, 5]], "<f4")
    col = np.array([[255, 0, 51], [0, 255, 255]], "<u1")
    # Interleave position with 4 bytes of padding: stride 16.
    rows = b"".join(p.tobytes() + b"\xaa" * 4 for p in pos)
    binary = rows + col.tobytes() + b"\0\0"
    doc = {
        "asset": {"version": "2.0"},
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "COLOR_0": 1}, "mode": 0}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5121, "normalized": True, "count": 2, "type": "VEC3"},
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 32, "byteStride": 16},
            {"buffer": 0, "byteOffset": 32, "byteLength": 6},
        ],
        "buffers": [{"byteLength": 38}],
    }
    data = cache.parse_glb(fx.assemble_glb(json.dumps(doc).encode(), binary))
    np.testing.assert_array_equal(data.positions, pos)
    np.testing.assert_allclose(data.colors, [[1, 0, 0.2, 1], [0, 1, 1, 1]], atol=1e-6)


def test_empty_frame_without_mesh():
    doc = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{}]}
    blob = fx.assemble_glb(json.dumps(doc).encode(), None)
    assert cache.parse_glb(blob, expected_count=0).count == 0
    with pytest.raises(CacheError, match="holds no mesh"):
        cache.parse_glb(blob, expected_count=3)


def test_fixed_count_requires_id_order(tmp_path):
    f = one_frame(n=4)
    f["ids"] = np.array([0, 2, 1, 3])
    d = tmp_path / "c"
    fx.write_cache(str(d), [f])
    with pytest.raises(CacheError, match="not increasing"):
        cache.read_frame(cache.load_manifest(str(d)), 1)


def test_reader_never_evaluates(tmp_path):
    """Strings that would run code under eval/pickle are just data (or errors)."""
    d = write_manifest(tmp_path, lambda m: m.update(scene="__import__('os').system('false')"))
    assert cache.load_manifest(str(d)).raw["scene"].startswith("__import__")


def test_frame_with_attributes_the_manifest_does_not_list(tmp_path):
    """A frame carrying _AGE in a cache whose manifest lists no age is not trusted."""
    d = tmp_path / "c"
    fx.write_cache(str(d), [one_frame(n=4)])
    manifest_path = d / "manifest.json"
    m = json.loads(manifest_path.read_text())
    m["attributes"] = [a for a in m["attributes"] if a["name"] != "age"]
    manifest_path.write_text(json.dumps(m))
    with pytest.raises(CacheError, match="carries _AGE, which the manifest's attributes do not list"):
        cache.read_frame(cache.load_manifest(str(d)), 1)


def test_frame_outside_the_recorded_bounds(tmp_path):
    """A frame file swapped in from another run (same count, other positions) is refused."""
    d = tmp_path / "c"
    frames = fx.anim_frames(n_frames=2, first_count=4, later_count=4)
    frames[1]["positions"] = frames[1]["positions"] + 5.0
    fx.write_cache(str(d), frames)
    # Frame 2's file replaced by frame 1's: the count agrees, the bounds do not.
    (d / "frame_0002.glb").write_bytes((d / "frame_0001.glb").read_bytes())
    manifest = cache.load_manifest(str(d))
    assert cache.read_frame(manifest, 1).count == 4
    with pytest.raises(CacheError, match="the manifest records .* for frame 2"):
        cache.read_frame(manifest, 2)


def test_frames_within_bounds_read(anim_cache):
    """The bounds check accepts every frame the writer made (exact f32 min/max)."""
    d, frames = anim_cache
    manifest = cache.load_manifest(str(d))
    for i in range(len(frames)):
        assert cache.read_frame(manifest, manifest.frame_start + i).count == frames[i]["positions"].shape[0]


# --- orientation and the instanced layout ------------------------------------------------

AXES = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # +Y up -> +Z up


def quat_matrices(q):
    """(N, 4) x, y, z, w -> (N, 3, 3), written out independently of the addon."""
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1),
    ], axis=1)


@pytest.fixture
def spin_caches(tmp_path):
    """The same spinning frames as a points cache and as an instanced one (instance_scale 1.5)."""
    frames = fx.spin_frames()
    fx.write_cache(str(tmp_path / "points"), frames)
    fx.write_cache(str(tmp_path / "inst"), frames, instance_scale=1.5)
    return tmp_path / "points", tmp_path / "inst", frames


def test_orientation_read_and_turned_to_z_up(spin_caches):
    points, _, frames = spin_caches
    m = cache.load_manifest(str(points))
    assert m.instance is None and "orientation" in m.attributes
    for k, want in enumerate(frames):
        data = cache.read_frame(m, k + 1)
        np.testing.assert_array_equal(data.orientations, want["orientations"])
        z = data.to_z_up()
        # The Z-up quaternion is the same rotation seen in Blender's axes: C R C^T.
        np.testing.assert_allclose(quat_matrices(z.orientations),
                                   AXES @ quat_matrices(data.orientations) @ AXES.T, atol=1e-6)
        assert z.to_z_up() is z


def test_instanced_layout_reads_as_the_points(spin_caches):
    points, inst, _ = spin_caches
    mp, mi = cache.load_manifest(str(points)), cache.load_manifest(str(inst))
    assert (mi.instance, mi.instance_scale) == ("quad", 1.5)
    for frame in range(mp.frame_start, mp.frame_end + 1):
        a, b = cache.read_frame(mp, frame), cache.read_frame(mi, frame)
        for name in ("positions", "colors", "velocities", "ids", "radius", "age", "orientations"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert a.scale is None
        np.testing.assert_allclose(b.scale, np.repeat(a.radius[:, None] * 1.5, 3, axis=1), rtol=1e-6)


def test_instanced_radius_comes_from_scale(spin_caches, tmp_path):
    _, inst, frames = spin_caches
    raw = json.loads((inst / "manifest.json").read_text())
    raw["attributes"] = [a for a in raw["attributes"] if a["name"] != "radius"]
    for k, f in enumerate(frames):  # frames whose only size is SCALE
        blob = rewrite_json(fx.glb_bytes(f["positions"], f["colors"], f["velocities"], f["ids"],
                                         f["radius"], f["age"], orientations=f["orientations"],
                                         instance_scale=1.5),
                            lambda d: d["nodes"][0]["extensions"]["EXT_mesh_gpu_instancing"]
                            ["attributes"].pop("_RADIUS"))
        (inst / ("frame_%04d.glb" % (k + 1))).write_bytes(blob)
    (inst / "manifest.json").write_text(json.dumps(raw))
    data = cache.read_frame(cache.load_manifest(str(inst)), 2)
    np.testing.assert_allclose(data.radius, frames[1]["radius"], rtol=1e-6)


def test_frame_of_the_other_layout_refused(spin_caches):
    points, inst, _ = spin_caches
    (points / "frame_0002.glb").write_bytes((inst / "frame_0002.glb").read_bytes())
    with pytest.raises(CacheError, match=r"holds instances, the manifest's formats.glb says points"):
        cache.read_frame(cache.load_manifest(str(points)), 2)


def test_missing_rotation_is_named():
    f = fx.spin_frames(n_frames=1, count=4)[0]
    blob = rewrite_json(
        fx.glb_bytes(f["positions"], f["colors"], radius=f["radius"], orientations=f["orientations"],
                     instance_scale=1.0),
        lambda d: d["nodes"][0]["extensions"]["EXT_mesh_gpu_instancing"]["attributes"].pop("ROTATION"))
    with pytest.raises(CacheError, match="ROTATION is missing"):
        cache.parse_glb(blob, "f.glb", required=["_ORIENTATION"])


def test_non_unit_orientation_refused():
    f = fx.spin_frames(n_frames=1, count=4)[0]
    f["orientations"][2] *= 1.01
    with pytest.raises(CacheError, match=r"_ORIENTATION\[2\] has length 1.01, not a unit quaternion"):
        cache.parse_glb(fx.glb_bytes(f["positions"], f["colors"], orientations=f["orientations"]), "f.glb")


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda m: m["formats"]["glb"].update(instance=3), r"formats.glb.instance: expected a mesh name"),
        (lambda m: m["formats"]["glb"].update(instance_scale=0), r"instance_scale: must be positive"),
        (lambda m: m["formats"]["glb"].pop("instance_scale"), r"formats.glb.instance_scale: missing"),
        (lambda m: m["attributes"].pop(), r"must list orientation"),
    ],
)
def test_bad_instanced_manifest(spin_caches, edit, message):
    _, inst, _ = spin_caches
    raw = json.loads((inst / "manifest.json").read_text())
    edit(raw)
    (inst / "manifest.json").write_text(json.dumps(raw))
    with pytest.raises(CacheError, match=message):
        cache.load_manifest(str(inst))


def test_euler_xyz_is_the_same_rotation():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(500, 4))
    half = np.sqrt(0.5)
    # Gimbal lock (b = +-90 degrees) and the identity, where atan2 takes edge branches.
    # and just off it, where a and c come from tiny matrix entries.
    q = np.concatenate([q, [[0, half, 0, half], [0, -half, 0, half], [0.5, 0.5, 0.5, 0.5],
                            [0, 0, 0, 1], [1, 0, 0, 0], [1e-6, half, 0, half],
                            [3e-7, half, -2e-7, half], [0.5, 0.5 + 1e-6, 0.5, 0.5]]])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    a, b, c = cache.quat_to_euler_xyz(q).astype(np.float64).T
    one, zero = np.ones_like(a), np.zeros_like(a)
    rx = np.stack([np.stack([one, zero, zero], 1), np.stack([zero, np.cos(a), -np.sin(a)], 1),
                   np.stack([zero, np.sin(a), np.cos(a)], 1)], 1)
    ry = np.stack([np.stack([np.cos(b), zero, np.sin(b)], 1), np.stack([zero, one, zero], 1),
                   np.stack([-np.sin(b), zero, np.cos(b)], 1)], 1)
    rz = np.stack([np.stack([np.cos(c), -np.sin(c), zero], 1), np.stack([np.sin(c), np.cos(c), zero], 1),
                   np.stack([zero, zero, one], 1)], 1)
    np.testing.assert_allclose(rz @ ry @ rx, quat_matrices(q), atol=2e-6)


def test_real_instanced_run_reads_as_its_points_run(tmp_path):
    """wisp's own encoder: tests/blender/scenes/blender_spin.json written as points and, with
    "output.instance": "quad", as instances reads into the same frames."""
    wisp = os.environ.get("WISP_BIN") or os.path.join(HERE, "..", "..", "target", "release", "wisp")
    if not os.access(wisp, os.X_OK):
        pytest.skip(f"no wisp binary at {wisp} (set WISP_BIN)")
    import subprocess

    scene = json.loads(open(os.path.join(HERE, "scenes", "blender_spin.json"), encoding="utf-8").read())
    (tmp_path / "points.json").write_text(json.dumps(scene))
    scene["output"]["instance"] = {"mesh": "quad", "scale": 1.25}
    (tmp_path / "quads.json").write_text(json.dumps(scene))
    for name in ("points", "quads"):
        subprocess.run([wisp, "run", str(tmp_path / (name + ".json")), "--out", str(tmp_path / name),
                        "--quiet"], check=True)
    mp, mq = cache.load_manifest(str(tmp_path / "points")), cache.load_manifest(str(tmp_path / "quads"))
    assert (mp.instance, mq.instance, mq.instance_scale) == (None, "quad", 1.25)
    for frame in range(mp.frame_start, mp.frame_end + 1):
        a, b = cache.read_frame(mp, frame), cache.read_frame(mq, frame)
        for name in ("positions", "colors", "ids", "radius", "orientations"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"{name} {frame}")
        np.testing.assert_allclose(b.scale, np.repeat(a.radius[:, None] * 1.25, 3, axis=1), rtol=1e-6)
