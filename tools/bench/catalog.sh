#!/bin/bash
# Catalog benchmark (issue 13): N copies of the ../shared glTF shoe (five 2048² JPEG textures)
# named by one glob, against the same workload with one mesh, 48 frames of 1–3 shoes, the two
# alternated (A B A B: the machine's speed drifts). Not a test: prints frames/s, wall time and
# peak RSS of each run.
#   tools/bench/catalog.sh [N=200] [FRAMES_PER_SEQUENCE=24 (the default config's)]
set -euo pipefail
N=${1:-200}
FRAMES=${2:-24}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
SHOE=$ROOT/../shared/assets/meshes/materials-variants-shoe
BIN=$ROOT/target/release/arsynth
[ -x "$BIN" ] || (cd "$ROOT" && cargo build --release)
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
for i in $(seq -w 1 "$N"); do mkdir -p "$WORK/meshes/s$i" && cp "$SHOE"/* "$WORK/meshes/s$i/"; done
SEQUENCES=$((48 / FRAMES))
for mesh in "$SHOE/MaterialsVariantsShoe.gltf" "$WORK/meshes/*/MaterialsVariantsShoe.gltf" \
  "$SHOE/MaterialsVariantsShoe.gltf" "$WORK/meshes/*/MaterialsVariantsShoe.gltf"; do
  cat > "$WORK/c.toml" <<EOT
out = "$WORK/out"
[sequences]
per_scene = $SEQUENCES
frames = $FRAMES
objects = [1, 3]
[[scenes]]
path = "$ROOT/scenes/procedural-floor"
[[meshes]]
path = "$mesh"
EOT
  rm -rf "$WORK/out"
  echo "== $mesh"
  /usr/bin/time -f "%e s wall, peak RSS %M KB" "$BIN" generate --config "$WORK/c.toml" 2>&1 | grep -E "^wrote| wall"
done
