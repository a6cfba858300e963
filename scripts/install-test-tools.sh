#!/usr/bin/env bash
# Installs the real consumers the tests run wisp's outputs through, skipping
# what is already present so reruns are quick:
#   - the Khronos glTF-Validator (npm, pinned in tools/package.json)
#   - three.js (npm, pinned there too): a test holds the copy `wisp view`
#     embeds (crates/wisp-cli/vendor/three/) equal to the package's files
#   - Debian's chromium, the real browser of `wisp view`'s end-to-end test
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"

if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  echo "installing nodejs and npm (Debian)"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nodejs npm >/dev/null
fi
if [ ! -f "$root/tools/node_modules/gltf-validator/package.json" ] \
  || [ ! -f "$root/tools/node_modules/three/package.json" ]; then
  echo "installing gltf-validator and three (npm)"
  (cd "$root/tools" && npm install --no-audit --no-fund --no-package-lock --silent)
fi
if ! command -v chromium >/dev/null; then
  echo "installing chromium (Debian)"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi
