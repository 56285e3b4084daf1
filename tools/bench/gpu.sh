#!/bin/bash
# The speed tables on a machine with a real GPU (issue 28, not a test; CI has no GPU): the
# adapter, then `bench` against object count (1, 3, 8, 16 shoes at 640×480) and resolution
# (640×480, 1280×960, 1920×1440 with 3 shoes), then `generate` end to end on the bundled
# defaults (frames/s, and the process's CPU per frame from bash's `time`), each `bench` with
# its CPU side (thread CPU per stage, process CPU per frame). About 3–5 minutes on a GPU.
# Prints the tables and keeps everything in OUT (default: a new folder under /tmp).
#   tools/bench/gpu.sh [BIN=target/release/arsynth] [FRAMES=240]
# With the device tool: build here, carry the binary (`carry: ["target/release/arsynth"]`),
# run `OUT=$OUT tools/bench/gpu.sh`.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
BIN=${1:-$ROOT/target/release/arsynth}
FRAMES=${2:-240}
[ -x "$BIN" ] || (cd "$ROOT" && cargo build --release)
OUT=${OUT:-$(mktemp -d /tmp/arsynth-gpu-XXXX)}
mkdir -p "$OUT"
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
cd "$ROOT"
log() { echo "$@" | tee -a "$OUT/tables.txt"; }
summary() { grep -E "adapter:|end to end|per frame \(ms\)|thread CPU|process CPU|GPU ms per pass" "$1" | sed 's/^/    /' | tee -a "$OUT/tables.txt"; }

log "== machine"
(nvidia-smi -L 2>/dev/null || echo "no nvidia-smi") | tee -a "$OUT/tables.txt"
log "cores: $(nproc)"

log "== objects (640×480, $FRAMES frames each)"
for shoes in 1 3 8 16; do
  "$BIN" bench --frames "$FRAMES" --objects "$shoes" > "$OUT/objects-$shoes.txt" 2>&1
  log "-- $shoes shoes"; summary "$OUT/objects-$shoes.txt"
done

log "== resolution (3 shoes, $FRAMES frames each)"
for size in 640x480 1280x960 1920x1440; do
  "$BIN" make-assets --scene-only --size "$size" --frames 30 --scene-dir "$WORK/floor-$size" --name "floor-$size" >/dev/null 2>&1
  printf '[[scenes]]\npath = "%s"\n[[meshes]]\npath = "%s"\n' "$WORK/floor-$size" "$ROOT/meshes/procedural-shoe/shoe.obj" > "$WORK/$size.toml"
  "$BIN" bench --frames "$FRAMES" --objects 3 --config "$WORK/$size.toml" > "$OUT/resolution-$size.txt" 2>&1
  log "-- $size"; summary "$OUT/resolution-$size.txt"
done

log "== end to end: generate, bundled defaults, 20 sequences × 24 frames (JPEG, labels, mask, NOCS, depth)"
TIMEFORMAT="%R %U %S"
{ time "$BIN" generate --quiet --sequences 20 --out "$WORK/e2e" > "$OUT/generate.txt" 2>&1; } 2> "$OUT/generate-time.txt"
read -r real user sys < "$OUT/generate-time.txt"
log "    $(head -1 "$OUT/generate.txt")"
log "    $(awk -v r="$real" -v u="$user" -v s="$sys" 'BEGIN { printf "480 frames in %.1f s: %.1f frames/s; process CPU %.1f ms-core a frame (user %.1f s, sys %.1f s)", r, 480 / r, (u + s) * 1000 / 480, u, s }')"
log "(all of it in $OUT)"
