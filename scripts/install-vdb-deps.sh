#!/usr/bin/env bash
# Installs the Debian packages that wisp-vdb-sys and the VDB / POV-Ray tests
# need, skipping those already present. Safe to run repeatedly; needs root
# (or sudo) only when something is missing.
#
#   libopenvdb-dev libboost-dev libtbb-dev  build the OpenVDB shim
#   libclang-dev                            bindgen
#   povray                                  POV-Ray end-to-end renders
#   python3-openvdb                         independent reader of density grids
set -euo pipefail

packages=(libopenvdb-dev libboost-dev libtbb-dev libclang-dev povray python3-openvdb)

missing=()
for p in "${packages[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$p")
    fi
done

if [ ${#missing[@]} -eq 0 ]; then
    echo "install-vdb-deps: all present (${packages[*]})"
    exit 0
fi

if ! command -v apt-get >/dev/null 2>&1; then
    echo "install-vdb-deps: apt-get not found; install these packages by hand: ${missing[*]}" >&2
    exit 1
fi

sudo=()
if [ "$(id -u)" -ne 0 ]; then
    sudo=(sudo)
fi

echo "install-vdb-deps: installing ${missing[*]}"
"${sudo[@]}" apt-get update -qq
DEBIAN_FRONTEND=noninteractive "${sudo[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
