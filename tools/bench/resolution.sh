#!/bin/bash
# Speed against resolution (issue 14): the procedural floor rendered by make-assets at each size
# with the same field of view, then `bench` on it with SHOES bundled shoes (everything on). Not
# a test: prints bench's frames/s, per-stage and per-pass milliseconds for each size.
#   tools/bench/resolution.sh [SHOES=3] [FRAMES=24]
set -euo pipefail
SHOES=${1:-3}
FRAMES=${2:-24}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
BIN=$ROOT/target/release/arsynth
[ -x "$BIN" ] || (cd "$ROOT" && cargo build --release)
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
for size in 640x480 1280x960 1920x1440 1440x1920; do
  "$BIN" make-assets --scene-only --size "$size" --frames 30 --scene-dir "$WORK/floor-$size" --name "floor-$size" >/dev/null 2>&1
  cat > "$WORK/$size.toml" <<EOT
[[scenes]]
path = "$WORK/floor-$size"
[[meshes]]
path = "$ROOT/meshes/procedural-shoe/shoe.obj"
EOT
  echo "== $size"
  "$BIN" bench --frames "$FRAMES" --objects "$SHOES" --config "$WORK/$size.toml" 2>&1 | grep -E "end to end|per frame|GPU ms"
done
