#!/usr/bin/env bash
# Run every fuzz target of fuzz/ for a bounded time (default 600 s each).
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]
#
# Not part of CI. Needs the nightly toolchain; installs cargo-fuzz if missing.
# Corpora grow in fuzz/corpus/<target>/ (seeded from the repository's own
# samples and test files), crashes land in fuzz/artifacts/<target>/; each
# crash becomes a named regression test in the crate where the bug lived.
# Ends with a summary: executions, corpus size and crashes per target.
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-600}"
shift || true
jobs="${FUZZ_JOBS:-1}"
rss="${FUZZ_RSS_MB:-2048}"

if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    cargo install cargo-fuzz --locked
fi
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    mapfile -t targets < <(cd fuzz && cargo +nightly fuzz list)
fi

seed() { # seed <target> <files...>: copy existing files into the corpus once
    local dir="fuzz/corpus/$1"
    shift
    mkdir -p "$dir"
    for f in "$@"; do
        [ -f "$f" ] && cp -n "$f" "$dir/seed-$(basename "$f")" 2>/dev/null || true
    done
}
seed scene samples/*.json tests/bad_scenes/*.json
seed obj tests/bad_scenes/*.obj crates/*/tests/data/*.obj samples/*.obj  samples/assets/*.obj
seed gltf_mesh tests/bad_scenes/*.glb samples/*.glb  crates/*/tests/data/*.glb samples/assets/*.glb samples/assets/*.gltf
seed target_glb samples/*.glb  samples/assets/*.glb
seed image tests/bad_scenes/*.png samples/*.png  crates/*/tests/data/*.png samples/assets/*.png
seed font crates/wisp-shapes/assets/*.ttf tests/bad_scenes/*.ttf
seed stl crates/*/tests/data/*.stl samples/*.stl samples/assets/*.stl
seed ply_mesh crates/*/tests/data/*.ply samples/*.ply samples/assets/*.ply
seed points crates/*/tests/data/*.ply samples/*.ply  samples/assets/*.ply samples/assets/*.glb

summary=()
for t in "${targets[@]}"; do
    mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t"
    log="fuzz/artifacts/$t/last-run.log"
    echo "== $t: ${secs}s"
    status=0
    (cd fuzz && cargo +nightly fuzz run "$t" "corpus/$t" -- \
        -max_total_time="$secs" -rss_limit_mb="$rss" -timeout=30 -jobs="$jobs" -workers="$jobs" \
        -print_final_stats=1) >"$log" 2>&1 || status=$?
    execs=$(grep -h 'stat::number_of_executed_units' "$log" fuzz/fuzz-*.log 2>/dev/null | awk '{s+=$2} END {print s+0}')
    crashes=$(find "fuzz/artifacts/$t" -type f ! -name '*.log' | wc -l)
    corpus=$(find "fuzz/corpus/$t" -type f | wc -l)
    summary+=("$t: ${secs}s, $execs executions, corpus $corpus, crash files $crashes, exit $status")
    rm -f fuzz/fuzz-*.log
done
printf '%s\n' "${summary[@]}"
