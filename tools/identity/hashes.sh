#!/bin/bash
# Byte-identity of a build's outputs (not a test): runs BIN on the fixed inputs the refactoring
# issues compare (the bundled defaults; the ../shared glTF shoe with realism on; a crowded
# dataset with the BOP, WebDataset and Objectron exports; composite; preview) and prints, per
# run, the file count and the SHA-256 of the sorted per-file hashes. `.arsynth/` (journals,
# caches) is left out, and so is `manifest.json`'s `format_version` and `tool_version`
# (a format change is announced there, never silently).
#   tools/identity/hashes.sh BIN [WORK]      (WORK is kept when given)
set -euo pipefail
BIN=$(realpath "$1"); ROOT=$(cd "$(dirname "$0")/../.." && pwd)
WORK=${2:-$(mktemp -d)}; mkdir -p "$WORK"
[ -n "${2:-}" ] || trap 'rm -rf "$WORK"' EXIT
SHARED=$ROOT/../shared
cd "$WORK"
cat > gltf.toml <<TOML
seed = 7
out = "gltf"
[sequences]
per_scene = 2
frames = 12
objects = [1, 2]
[[scenes]]
path = "$ROOT/scenes/procedural-floor"
[[meshes]]
path = "$SHARED/assets/meshes/materials-variants-shoe/MaterialsVariantsShoe.gltf"
TOML
cat > crowded.toml <<TOML
seed = 5
out = "crowded"
[sequences]
per_scene = 3
frames = 3
stride = 4
objects = [8, 10]
[placement]
margin_m = 0
target_region = 0.6
[output]
bop = true
webdataset = { shard_frames = 4 }
[output.objectron]
export = true
shard_frames = 4
[[scenes]]
path = "$ROOT/scenes/procedural-floor"
[[meshes]]
path = "$ROOT/meshes/procedural-shoe/shoe.obj"
[[meshes]]
path = "$SHARED/assets/meshes/materials-variants-shoe/MaterialsVariantsShoe.gltf"
TOML
digest() { # folder -> "files sha256"
  ( cd "$1" && find . -path ./.arsynth -prune -o -type f -print | LC_ALL=C sort | while read -r f; do
      if [ "${f##*/}" = manifest.json ]; then
        python3 -c 'import json,sys; m=json.load(open(sys.argv[1])); [m.pop(k,None) for k in ("format_version","tool_version")]; print(json.dumps(m,sort_keys=True))' "$f" | sha256sum | sed "s|-|$f|"
      else sha256sum "$f"; fi
    done ) > "$1.sums"
  echo "$(wc -l < "$1.sums") files $(sha256sum < "$1.sums" | cut -c1-16)"
}
rm -rf default gltf crowded comp prev
"$BIN" generate --out default --quiet >/dev/null 2>&1 || "$BIN" generate --out default --quiet
echo "default   $(digest default)"
"$BIN" generate --config gltf.toml --quiet >/dev/null
echo "gltf      $(digest gltf)"
"$BIN" generate --config crowded.toml --quiet >/dev/null
echo "crowded   $(digest crowded)"
"$BIN" composite --cutouts "$SHARED/assets/cutouts" --backgrounds "$SHARED/assets/backgrounds" --count 12 --out comp --seed 3 --quiet >/dev/null
echo "composite $(digest comp)"
"$BIN" preview --scene "$ROOT/scenes/procedural-floor" --out prev --frames 3 --seed 2 >/dev/null
"$BIN" preview --scene "$ROOT/scenes/procedural-floor" --out prev --frames 2 --seed 2 --compare-realism >/dev/null
echo "preview   $(digest prev)"
