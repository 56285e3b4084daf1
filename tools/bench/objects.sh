#!/bin/bash
# Speed against object count (issue 14, not a test): `bench` with 1, 3, 8 and 16 bundled shoes
# per frame, everything on; prints frames/s, per-stage and per-pass milliseconds for each.
#   tools/bench/objects.sh [FRAMES=24] [BIN=target/release/arsynth]
set -euo pipefail
FRAMES=${1:-24}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
BIN=${2:-$ROOT/target/release/arsynth}
[ -x "$BIN" ] || (cd "$ROOT" && cargo build --release)
cd "$ROOT"
for shoes in 1 3 8 16; do
  echo "== $shoes shoes"
  "$BIN" bench --frames "$FRAMES" --objects "$shoes" 2>&1 | grep -E "end to end|per frame|GPU ms"
done
