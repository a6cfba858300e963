#!/usr/bin/env bash
# The project's test command: installs what the tests need (skipping what is
# present), checks formatting and lints (cargo fmt --check, clippy -D warnings),
# then runs every test: Rust unit, property and end-to-end tests
# against real consumers (glTF-Validator, OpenVDB, POV-Ray), and the Blender
# addon's tests on Debian's Blender 3.4 and bpy 4.5 and 5.0.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"

echo "== installing test tools"
bash scripts/install-test-tools.sh
bash scripts/install-vdb-deps.sh
bash scripts/blender/install.sh
bash scripts/slurm/install.sh

echo "== cargo fmt --check"
cargo fmt --all -- --check

echo "== cargo clippy (workspace, all targets and features; warnings are errors)"
cargo clippy --workspace --all-targets --all-features --release -- -D warnings

echo "== cargo test (workspace, all features)"
cargo test --workspace --all-features --release

echo "== Blender addon (Blender 3.4, bpy 4.5, bpy 5.0)"
WISP_BIN="$root/target/release/wisp" bash tests/blender/run.sh
