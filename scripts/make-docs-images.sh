#!/usr/bin/env bash
# Regenerates the pictures in docs/images from the samples:
#   - a `wisp preview` contact sheet of every sample (no Blender needed);
#   - a Cycles render of "Howdy" through the Blender addon (needs Blender:
#     scripts/blender/install.sh), skipped with a note when none is found.
# Usage: bash scripts/make-docs-images.sh [path/to/wisp]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
wisp="${1:-}"
if [ -z "$wisp" ]; then
  cargo build --release -q -p wisp-cli
  wisp="$root/target/release/wisp"
fi
out="$root/docs/images"
mkdir -p "$out"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

for scene in samples/*.json; do
  name="$(basename "$scene" .json)"
  view=front
  case "$name" in
    ball_to_torus) view=top ;;  # the torus's hole opens toward the sky
  esac
  "$wisp" preview "$scene" --out "$out/$name.png" --sheet 4x2 --size 240x180 --view "$view" -q
  echo "docs/images/$name.png"
done

"$wisp" run samples/howdy.json --out "$work/howdy" -q
if "$wisp" render "$work/howdy" --engine blender --frames 61 --size 640x320 --samples 32 --out "$work/render"; then
  cp "$work/render/frame_0061.png" "$out/howdy_blender.png"
  echo "docs/images/howdy_blender.png"
else
  echo "no Blender render (install one with scripts/blender/install.sh)" >&2
fi
