"""The manifest's JSON Schema (docs/manifest.schema.json, generated from wisp-export's Rust types)
held against the addon's bpy-free reader and the independent fixture writer.

The Rust side keeps the committed schema equal to its types and validates every manifest its
writer produces; here the same file checks that what the addon reads is what the writer defines:
real manifests from ``wisp run`` and the fixture writer's validate against it, every field the
reader looks at is a property of the schema, and a manifest the schema refuses for a missing or
mistyped field the reader needs is refused by the reader too.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys

import jsonschema
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(ROOT, "blender_addon"))

import wisp_fixture as fx  # noqa: E402
from wisp_blender import manifest as wm  # noqa: E402
from wisp_blender.cache import CacheError  # noqa: E402

with open(os.path.join(ROOT, "docs", "manifest.schema.json"), encoding="utf-8") as _fh:
    SCHEMA = json.load(_fh)
VALIDATOR = jsonschema.validators.validator_for(SCHEMA)(SCHEMA)

# Top-level fields parse_manifest reads, and those it refuses a manifest without.
READER_FIELDS = {
    "format", "format_version", "wisp_version", "up_axis", "units", "fps", "frame_start",
    "frame_end", "particle_count", "fixed_count", "attributes", "formats", "frames", "bounds",
    "target_bounds", "floor",
}
READER_REQUIRED = {"format", "format_version", "fps", "frame_start", "frame_end",
                   "particle_count", "formats", "frames"}


def wisp_binary() -> str:
    return os.environ.get("WISP_BIN") or os.path.join(ROOT, "target", "release", "wisp")


@pytest.fixture(scope="module")
def real_manifest(tmp_path_factory) -> dict:
    """The manifest of a real cache: tests/blender/scenes/blender_small.json run by wisp."""
    wisp = wisp_binary()
    if not os.access(wisp, os.X_OK):
        pytest.skip(f"no wisp binary at {wisp} (set WISP_BIN)")
    out = tmp_path_factory.mktemp("real") / "cache"
    scene = os.path.join(HERE, "scenes", "blender_small.json")
    subprocess.run([wisp, "run", scene, "--out", str(out), "--format", "glb,ply,pc2", "--quiet"],
                   check=True)
    with open(out / "manifest.json", encoding="utf-8") as fh:
        return json.load(fh)


def fixture_manifests() -> list:
    frames = fx.anim_frames(empty_last=True)  # the count changes: not fixed_count
    return [
        fx.manifest_dict(frames, fixed_count=False),
        fx.manifest_dict(frames, id_encoding="u16x2", fixed_count=False),
        fx.manifest_dict(fx.shape_frames()),
    ]


def test_the_schema_is_a_valid_json_schema():
    type(VALIDATOR).check_schema(SCHEMA)
    assert SCHEMA["type"] == "object"


def test_a_real_manifest_validates_and_reads(real_manifest):
    VALIDATOR.validate(real_manifest)
    m = wm.parse_manifest(real_manifest)
    assert m.particle_count == real_manifest["particle_count"]
    assert real_manifest["format_version"] == wm.SUPPORTED_FORMAT_VERSION
    assert real_manifest["format"] == wm.FORMAT


@pytest.mark.parametrize("index", range(3))
def test_the_fixture_writer_writes_schema_valid_manifests(index):
    manifest = fixture_manifests()[index]
    VALIDATOR.validate(manifest)
    wm.parse_manifest(manifest)


def test_every_field_the_reader_reads_is_in_the_schema():
    assert READER_FIELDS <= set(SCHEMA["properties"]), READER_FIELDS - set(SCHEMA["properties"])
    assert READER_REQUIRED <= set(SCHEMA["required"]), READER_REQUIRED - set(SCHEMA["required"])


@pytest.mark.parametrize("field", sorted(READER_REQUIRED))
def test_a_missing_field_is_refused_by_both(field):
    manifest = copy.deepcopy(fixture_manifests()[0])
    del manifest[field]
    assert not VALIDATOR.is_valid(manifest)
    with pytest.raises(CacheError, match=field if field != "format" else "not a wisp cache"):
        wm.parse_manifest(manifest)


@pytest.mark.parametrize(
    "field, value",
    [("fps", "24"), ("frame_start", 1.5), ("particle_count", -1), ("fixed_count", "yes"),
     ("frames", {}), ("formats", []), ("attributes", {})],
)
def test_a_mistyped_field_is_refused_by_both(field, value):
    manifest = copy.deepcopy(fixture_manifests()[0])
    manifest[field] = value
    assert not VALIDATOR.is_valid(manifest)
    with pytest.raises(CacheError):
        wm.parse_manifest(manifest)


def test_frame_entries_agree(real_manifest):
    entry_schema = SCHEMA["$defs"]["FrameEntry"]
    assert {"frame", "time", "count"} <= set(entry_schema["required"])
    broken = copy.deepcopy(real_manifest)
    broken["frames"][0]["count"] = "many"
    assert not VALIDATOR.is_valid(broken)
    with pytest.raises(CacheError, match=r"frames\[0\]\.count"):
        wm.parse_manifest(broken)
