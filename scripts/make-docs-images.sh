#!/usr/bin/env bash
# Regenerates the pictures in docs/images from the samples:
#   - a `wisp preview` contact sheet of every sample (no Blender needed);
#   - docs/blender.md's first shot (scripts/blender/first_shot.py): a Cycles frame and the
#     wisp Shot panel (under xvfb-run);
#   - "Howdy" rendered as smoke with Cycles through the Blender addon (needs Blender:
#     scripts/blender/install.sh; skipped with a note when none is found), and the confetti
#     sample's instanced cards, forming and landed;
#   - the letter S as sand with POV-Ray, and the formed S in each --look
#     (docs/render.md), POV-Ray;
#   - `wisp view` and `wisp watch` (with an invalid edit's error) in headless chromium.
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
if "$wisp" render "$work/howdy" --engine blender --look smoke --frames 61 --size 640x320 --samples 64 \
  --out "$work/render"; then
  cp "$work/render/frame_0061.png" "$out/howdy_blender.png"
  echo "docs/images/howdy_blender.png"
else
  echo "no Blender render (install one with scripts/blender/install.sh)" >&2
fi

# Confetti: instanced quads tumbling (frame 56, landing left to right) and landed flat (80).
"$wisp" run samples/confetti.json --out "$work/confetti" -q
if "$wisp" render "$work/confetti" --engine blender --frames 56..80 --size 640x360 --samples 32 \
  --out "$work/confetti_render"; then
  cp "$work/confetti_render/frame_0056.png" "$out/confetti_forming.png"
  cp "$work/confetti_render/frame_0080.png" "$out/confetti_landed.png"
  echo "docs/images/confetti_forming.png docs/images/confetti_landed.png"
fi

# docs/blender.md's first shot: simulated and rendered headless, and the panel under a virtual
# display (xvfb-run, from scripts/blender/install.sh).
if command -v blender >/dev/null 2>&1; then
  blender -b --factory-startup --python-exit-code 1 -P scripts/blender/first_shot.py -- \
    --out "$work/first_shot" --wisp "$wisp" >/dev/null
  cp "$work/first_shot/blender_shot_frame.png" "$out/blender_shot_frame.png"
  echo "docs/images/blender_shot_frame.png"
  if command -v xvfb-run >/dev/null 2>&1; then
    xvfb-run -a -s "-screen 0 1000x1640x24" blender "$work/first_shot/first_shot.blend" --python-exit-code 1 \
      -P scripts/blender/first_shot.py -- --panel "$out/blender_shot_panel.png" >/dev/null
    echo "docs/images/blender_shot_panel.png"
  else
    echo "no xvfb-run: the panel screenshot is not remade (scripts/blender/install.sh installs it)" >&2
  fi
fi

# The S is held from 2.5 s to 3.5 s: frame 73 is t = 3 s.
"$wisp" run samples/letter_s.json --out "$work/letter_s" -q
"$wisp" render "$work/letter_s" --engine povray --look sand --frames 73 --size 640x360 --out "$work/sand"
cp "$work/sand/frame_0073.png" "$out/letter_s_povray.png"
echo "docs/images/letter_s_povray.png"
for look in points sand smoke glow; do
  "$wisp" render "$work/letter_s" --engine povray --look "$look" --frames 73 --size 320x180 \
    --out "$work/look_$look"
  cp "$work/look_$look/frame_0073.png" "$out/look_$look.png"
  echo "docs/images/look_$look.png"
done

# `wisp view` in headless chromium (docs/watch.md), through the end-to-end test's own harness
# (tools/view-check.js; needs scripts/install-test-tools.sh). The cache is written beside its
# scene, so the page marks the scene's keyframe windows on the timeline; frame 73 is the S held.
"$wisp" run samples/letter_s.json -q
"$wisp" view samples/letter_s --port 0 > "$work/view.out" &
view_pid=$!
for _ in $(seq 50); do [ -s "$work/view.out" ] && break; sleep 0.1; done
url="$(sed -n 's/^serving //p' "$work/view.out")"
node tools/view-check.js "$url" "$work/view_" 73 > /dev/null
kill -INT "$view_pid"
wait "$view_pid"
cp "$work/view_73.png" "$out/view.png"
echo "docs/images/view.png"

# `wisp watch` in headless chromium (docs/watch.md): the letter S held at frame 73, then an
# invalid edit (the keyframe's end before its start) shown in the banner over that picture.
# Run from the scene's folder so that the banner names the file as a user would see it.
mkdir -p "$work/watch"
cp samples/letter_s.json "$work/watch/"
(cd "$work/watch" && exec "$(realpath "$wisp")" watch letter_s.json --port 0) > "$work/watch.out" &
watch_pid=$!
for _ in $(seq 50); do [ -s "$work/watch.out" ] && break; sleep 0.1; done
url="$(sed -n 's/^serving //p' "$work/watch.out")"
until curl -s "${url}api/status" | grep -q '"simulated":97'; do sleep 0.1; done
node tools/view-check.js "$url" "$work/watch_" 73 error > /dev/null &
check_pid=$!
until [ -s "$work/watch_73.png" ]; do sleep 0.1; done
sed 's/"end": 2.5/"end": 0.4/' samples/letter_s.json > "$work/watch/letter_s.json.new"
mv "$work/watch/letter_s.json.new" "$work/watch/letter_s.json"
wait "$check_pid"
kill -INT "$watch_pid"
wait "$watch_pid"
cp "$work/watch_error.png" "$out/watch.png"
echo "docs/images/watch.png"
