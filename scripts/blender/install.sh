#!/usr/bin/env bash
# Installs the three Blenders the wisp addon is tested on, skipping what is present:
#   - Debian's `blender` package (3.4.1), via apt-get;
#   - Debian's `xvfb` and `xauth` (xvfb-run): a virtual display for the tests and pictures
#     that need Blender's window (the modal Simulate operator, the panel screenshot);
#   - bpy 4.5.4 and bpy 5.0.1 (Blender as a Python module) in venvs under $WISP_TOOLS;
#   - a small venv with numpy + pytest for the bpy-free unit tests;
#   - a venv with Pixar's USD (usd-core, `pxr`) for the usd format's end-to-end tests.
# The bpy wheels are ~370 MB each: they are installed once and reused.
#
# Usage: scripts/blender/install.sh [--no-apt]
# Prints nothing on success beyond progress lines; exits non-zero on failure.
set -euo pipefail

TOOLS="${WISP_TOOLS:-$HOME/.cache/wisp-tools}"
PYTHON="${WISP_PYTHON:-python3}"
NO_APT=0
for arg in "$@"; do
    case "$arg" in
        --no-apt) NO_APT=1 ;;
        *) echo "install.sh: unknown argument: $arg" >&2; exit 2 ;;
    esac
done

log() { echo "[wisp-blender install] $*"; }

# --- Debian Blender 3.4 -------------------------------------------------------
if command -v blender >/dev/null 2>&1; then
    log "blender present: $(command -v blender)"
elif [ "$NO_APT" = 1 ]; then
    log "blender missing and --no-apt given: skipping"
else
    if ! command -v apt-get >/dev/null 2>&1; then
        echo "install.sh: blender is missing and apt-get is not available" >&2
        exit 1
    fi
    SUDO=""
    if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi
    log "installing Debian blender (apt-get)"
    $SUDO apt-get -o DPkg::Lock::Timeout=900 update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get -o DPkg::Lock::Timeout=900 install -y -qq --no-install-recommends \
        blender python3-numpy >/dev/null
    log "blender installed: $(command -v blender)"
fi

# --- a virtual display (xvfb-run) --------------------------------------------
if command -v xvfb-run >/dev/null 2>&1 && command -v xauth >/dev/null 2>&1; then
    log "xvfb-run present: $(command -v xvfb-run)"
elif [ "$NO_APT" = 1 ]; then
    log "xvfb-run missing and --no-apt given: skipping"
else
    SUDO=""
    if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi
    log "installing Debian xvfb and xauth (apt-get)"
    $SUDO apt-get -o DPkg::Lock::Timeout=900 update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get -o DPkg::Lock::Timeout=900 install -y -qq --no-install-recommends \
        xvfb xauth >/dev/null
    log "xvfb-run installed: $(command -v xvfb-run)"
fi

# --- venvs --------------------------------------------------------------------
mkdir -p "$TOOLS"

# make_venv DIR CHECK_MODULE PIP_ARGS...
make_venv() {
    local dir="$1" check="$2"
    shift 2
    if [ -x "$dir/bin/python" ] && "$dir/bin/python" -c "import $check" >/dev/null 2>&1; then
        log "venv present: $dir"
        return 0
    fi
    log "creating venv $dir ($*)"
    # A half-made venv from an interrupted run is rebuilt from scratch.
    rm -rf "$dir"
    "$PYTHON" -m venv "$dir"
    "$dir/bin/python" -m pip install -q --disable-pip-version-check "$@"
    "$dir/bin/python" -c "import $check"
    log "venv ready: $dir"
}

make_venv "$TOOLS/py-tests" "numpy, pytest, jsonschema" numpy pytest jsonschema
make_venv "$TOOLS/py-usd" "pxr, numpy, pytest" "usd-core==26.11" numpy pytest
make_venv "$TOOLS/bpy-4.5" "bpy, numpy" "bpy==4.5.4" numpy
make_venv "$TOOLS/bpy-5.0" "bpy, numpy" "bpy==5.0.1" numpy
log "done (tools in $TOOLS)"
