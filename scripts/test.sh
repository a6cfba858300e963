#!/usr/bin/env bash
# The project's test command: installs what the tests need, then runs every
# test (Rust unit, property and end-to-end tests against real consumers).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"

bash scripts/install-test-tools.sh

echo "== cargo test (workspace)"
cargo test --workspace --release
