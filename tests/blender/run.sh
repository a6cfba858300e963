#!/usr/bin/env bash
# The Blender test suite: installs the three Blenders (scripts/blender/install.sh), then runs
#   1. the bpy-free unit tests of the cache reader, and the reader held against the
#      manifest's JSON Schema (docs/manifest.schema.json) (pytest);
#   1b. the bpy-free shot setup (scene building, emission and lifetime, force mapping, runner) against the real
#       wisp binary (pytest, tests/blender/test_setup.py);
#   2. the in-Blender tests on Debian's Blender 3.4, bpy 4.5 and bpy 5.0, on
#      - a real cache made by `wisp run` from tests/blender/scenes/blender_small.json,
#      - fixture caches (count changing halfway; both _ID encodings),
#      - with VDB density grids when the system Python has pyopenvdb;
#   2a. the Instance Object option (tests/blender/test_instances.py) on 3.4, 4.5 and 5.0, on a
#       real `wisp run` of tests/blender/scenes/blender_spin.json (spin, an orientation
#       keyframe; point frames and the instanced glb layout) and fixture spin caches (both layouts);
#   2b. Blender's own USD importer (bpy 4.5 and 5.0) on wisp's usd format;
#   2c. Blender's own glTF importer (bpy 4.5 and 5.0) on the instanced glb frames of
#       samples/confetti.json (one object per particle, placed, turned and scaled);
#   2d. the shot setup (tests/blender/test_shot.py) on 3.4, 4.5 and 5.0: Scene.wisp_setup,
#       export_scene -> wisp run (every particle inside the torus), simulate(), a group with
#       emission and lifetime (frames that grow), cancel; and
#       the modal Simulate with Esc in 3.4's window under xvfb-run (tests/blender/test_modal.py);
#   3. installing the built zip (extension on 4.2+, legacy add-on on 3.4).
# Fails if any of them fails.
#
# Environment:
#   WISP_TOOLS                where install.sh keeps the venvs (default ~/.cache/wisp-tools)
#   WISP_BIN                  the wisp binary (default: target/release/wisp, built if missing)
#   WISP_BLENDER_NO_REAL=1    skip the real cache (fixtures only)
#   WISP_BLENDER_TIMEOUT      seconds per Blender run (default 900)
set -uo pipefail

root="$(cd "$(dirname "$0")/../.." && pwd)"
here="$root/tests/blender"
tools="${WISP_TOOLS:-$HOME/.cache/wisp-tools}"
limit="${WISP_BLENDER_TIMEOUT:-900}"
cd "$root"

bash "$root/scripts/blender/install.sh" || { echo "tests/blender/run.sh: install failed" >&2; exit 1; }

work="$(mktemp -d "${TMPDIR:-/tmp}/wisp-blender-run.XXXXXX")"
trap 'rm -rf "$work"' EXIT
passed=0
failed=0
failures=()

# step NAME CMD... : run one suite, count it.
step() {
    local name="$1"
    shift
    echo "== $name"
    if "$@"; then
        passed=$((passed + 1))
    else
        failed=$((failed + 1))
        failures+=("$name")
        echo "!! $name failed" >&2
    fi
}

# --- 1. unit tests -------------------------------------------------------------------
step "cache reader unit tests and the manifest schema (pytest)" \
    "$tools/py-tests/bin/python" -m pytest -q -p no:cacheprovider "$here/test_cache.py" \
    "$here/test_manifest_schema.py"

# --- caches ---------------------------------------------------------------------------
fixture_py="$tools/py-tests/bin/python"
"$fixture_py" "$here/wisp_fixture.py" "$work/anim_f32" --kind anim >/dev/null
"$fixture_py" "$here/wisp_fixture.py" "$work/anim_u16x2" --kind anim --id-encoding u16x2 >/dev/null
caches=("$work/anim_f32" "$work/anim_u16x2")
"$fixture_py" "$here/wisp_fixture.py" "$work/spin_points" --kind spin >/dev/null
"$fixture_py" "$here/wisp_fixture.py" "$work/spin_instanced" --kind spin --instanced 1.5 >/dev/null
spin_caches=("$work/spin_points" "$work/spin_instanced")

vdb_args=()
if /usr/bin/python3 -c "import pyopenvdb, numpy" >/dev/null 2>&1; then
    /usr/bin/python3 "$here/wisp_fixture.py" "$work/shape_vdb" --kind shape --vdb >/dev/null \
        && vdb_args=(--vdb "$work/shape_vdb")
else
    echo "note: the system python3 has no pyopenvdb (Debian python3-openvdb): VDB smoke tests skip"
fi

if [ "${WISP_BLENDER_NO_REAL:-0}" != 1 ]; then
    wisp="${WISP_BIN:-$root/target/release/wisp}"
    if [ -z "${WISP_BIN:-}" ] && [ ! -x "$wisp" ]; then
        echo "== building wisp (cargo build --release -p wisp-cli)"
        cargo build --release -q -p wisp-cli || { failed=$((failed + 1)); failures+=("build wisp"); }
    fi
    if [ -x "$wisp" ]; then
        if "$wisp" run "$here/scenes/blender_small.json" --out "$work/real" >"$work/wisp-run.log" 2>&1; then
            caches=("$work/real" "${caches[@]}")
        else
            cat "$work/wisp-run.log" >&2
            failed=$((failed + 1))
            failures+=("wisp run tests/blender/scenes/blender_small.json")
        fi
        # The same scene with "output.instance": "quad": the instanced glb layout.
        "$fixture_py" -c 'import json, sys; s = json.load(open(sys.argv[1])); s["output"]["instance"] = "quad"; json.dump(s, open(sys.argv[2], "w"))' \
            "$here/scenes/blender_spin.json" "$work/blender_spin_quads.json"
        if "$wisp" run "$here/scenes/blender_spin.json" --out "$work/real_spin" >"$work/wisp-run.log" 2>&1 \
            && "$wisp" run "$work/blender_spin_quads.json" --out "$work/real_spin_quads" >>"$work/wisp-run.log" 2>&1; then
            spin_caches=("$work/real_spin" "$work/real_spin_quads" "${spin_caches[@]}")
        else
            cat "$work/wisp-run.log" >&2
            failed=$((failed + 1))
            failures+=("wisp run tests/blender/scenes/blender_spin.json (points and quads)")
        fi
    fi
fi

# --- 1b. the bpy-free shot setup, with the wisp binary ---------------------------------------
if [ -x "${wisp:-}" ]; then
    step "shot setup: scene building, force mapping, runner (pytest)" \
        env WISP_BIN="$wisp" "$tools/py-tests/bin/python" -m pytest -q -p no:cacheprovider "$here/test_setup.py"
fi

# --- 2. in-Blender tests ----------------------------------------------------------------
blender_cmd() { # blender_cmd VERSION SCRIPT ARGS... : the script under that Blender
    local version="$1" script="$2"
    shift 2
    if [ "$version" = 3.4 ]; then
        timeout "$limit" blender -b --factory-startup --python-exit-code 1 -P "$script" -- "$@"
    else
        timeout "$limit" "$tools/bpy-$version/bin/python" "$script" "$@"
    fi
}

for version in 3.4 4.5 5.0; do
    for c in "${caches[@]}"; do
        step "Blender $version: $(basename "$c")" \
            blender_cmd "$version" "$here/test_in_blender.py" "$c" "${vdb_args[@]}"
    done
done

# --- 2a. the Instance Object option --------------------------------------------------------
for version in 3.4 4.5 5.0; do
    step "Blender $version: Instance Object on $(for c in "${spin_caches[@]}"; do basename "$c"; done | paste -sd,)" \
        blender_cmd "$version" "$here/test_instances.py" "${spin_caches[@]}"
done

# --- 2b. Blender's own USD importer on wisp's usd format (bpy 4.5 and 5.0) -----------------
# A real two-group run written as glb and usd, and the fixture whose count changes (down to an
# empty frame) converted to usd: each imported stage must hold the glb frames' points.
if [ -x "${wisp:-}" ]; then
    usd_ok=1
    "$wisp" run "$root/tests/usd/two_groups.json" --out "$work/usd_two_groups" -q || usd_ok=0
    "$wisp" convert "$work/anim_f32" --format usd --out "$work/usd_anim" -q || usd_ok=0
    if [ "$usd_ok" = 1 ]; then
        for version in 4.5 5.0; do
            step "Blender $version: USD import of a two-group run" \
                blender_cmd "$version" "$here/test_usd_import.py" "$work/usd_two_groups"
            step "Blender $version: USD import of a changing count (wisp convert)" \
                blender_cmd "$version" "$here/test_usd_import.py" "$work/usd_anim" "$work/anim_f32"
        done
    else
        failed=$((failed + 1))
        failures+=("wisp run/convert of the USD caches")
    fi
fi

# --- 2c. Blender's own glTF importer on instanced glb frames (bpy 4.5 and 5.0) ------------
# samples/confetti.json writes EXT_mesh_gpu_instancing frames over a quad: the importer must
# place, turn and scale one object per particle as the frames say (tumbling, then landed flat).
if [ -x "${wisp:-}" ]; then
    if "$wisp" run "$root/samples/confetti.json" --out "$work/confetti" -q; then
        for version in 4.5 5.0; do
            step "Blender $version: glTF import of instanced frames (samples/confetti.json)" \
                blender_cmd "$version" "$here/test_gltf_instancing.py" "$work/confetti" 1 20 80
        done
    else
        failed=$((failed + 1))
        failures+=("wisp run samples/confetti.json")
    fi
fi

# --- 2d. the shot setup in Blender: wisp_setup, export_scene, simulate, cancel ----------------
if [ -x "${wisp:-}" ]; then
    for version in 3.4 4.5 5.0; do
        step "Blender $version: shot setup, export_scene, simulate, cancel" \
            blender_cmd "$version" "$here/test_shot.py" "$wisp"
    done
    # The modal Simulate needs Blender's window: Debian's 3.4 under a virtual display, Esc sent
    # by Window.event_simulate (the bpy modules have no window).
    step "Blender 3.4 (window, xvfb-run): modal Simulate, progress, Esc" \
        timeout "$limit" xvfb-run -a -s "-screen 0 1280x800x24" blender --factory-startup --python-exit-code 1 \
        --enable-event-simulate -P "$here/test_modal.py" -- "$wisp"
fi

# --- 3. the installable zip ---------------------------------------------------------------
# install_check VERSION ZIP : install the zip into a scratch user folder, never the user's own.
install_check() (
    user="$work/user-$1"
    mkdir -p "$user"
    export BLENDER_USER_CONFIG="$user/config" BLENDER_USER_SCRIPTS="$user/scripts" \
        BLENDER_USER_EXTENSIONS="$user/extensions" BLENDER_USER_DATAFILES="$user/datafiles" \
        BLENDER_USER_RESOURCES="$user/resources"
    blender_cmd "$1" "$here/test_install_zip.py" "$2"
)

zip="$(python3 "$root/scripts/blender/build_zip.py" --out "$work/dist")"
for version in 3.4 4.5 5.0; do
    step "Blender $version: install $(basename "$zip")" install_check "$version" "$zip"
done

echo "== Blender suites: $passed passed, $failed failed"
for f in "${failures[@]}"; do
    echo "   failed: $f"
done
[ "$failed" -eq 0 ]
