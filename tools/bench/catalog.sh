#!/bin/bash
# Catalog benchmark (issues 13 and 27): catalogs of 1 and N meshes (N: the arguments, default
# 200 2000), each a copy of the ../shared glTF shoe whose vertices are scaled by its own tiny
# factor (so a content-addressed cache derives every copy; the textures are symlinks), named
# by one glob; 48 frames of 1–3 shoes in sequences of FRAMES (default 24, the default
# config's). Each catalog runs with a cold cache (an empty folder), then warm (the same again).
# Not a test: prints, per run, the time to the first frame, frames/s, wall time, peak RSS, and
# the dry run's wall time.
#   FRAMES=24 tools/bench/catalog.sh [N...]
set -euo pipefail
SIZES=("${@:-200 2000}"); SIZES=(${SIZES[@]})
FRAMES=${FRAMES:-24}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
SHOE=$ROOT/../shared/assets/meshes/materials-variants-shoe
BIN=${BIN:-$ROOT/target/release/arsynth}   # BIN=another/build/arsynth to compare (the cache through ARSYNTH_CACHE_DIR)
[ -x "$BIN" ] || (cd "$ROOT" && cargo build --release)
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
MAX=$(printf '%s\n' "${SIZES[@]}" | sort -n | tail -1)
python3 - "$SHOE" "$WORK/meshes" "$MAX" <<'PY'
import json, os, sys
import numpy as np
shoe, out, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
doc = json.load(open(os.path.join(shoe, "MaterialsVariantsShoe.gltf")))
data = bytearray(open(os.path.join(shoe, doc["buffers"][0]["uri"]), "rb").read())
views = set()
for mesh in doc["meshes"]:
    for prim in mesh["primitives"]:
        views.add(prim["attributes"]["POSITION"])
spans = []
for a in views:
    acc = doc["accessors"][a]; view = doc["bufferViews"][acc["bufferView"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    stride = view.get("byteStride", 12)
    spans.append((start, stride, acc["count"], a))
for i in range(1, n + 1):
    d = os.path.join(out, f"s{i:05d}"); os.makedirs(d)
    k = 1.0 + i * 1e-5
    copy = bytearray(data)
    for start, stride, count, a in spans:
        assert stride % 4 == 0
        words = np.frombuffer(copy, dtype="<f4", count=(count - 1) * stride // 4 + 3, offset=start).copy()
        rows = np.arange(count) * (stride // 4)
        for c in range(3):
            words[rows + c] *= np.float32(k)
        copy[start:start + words.nbytes] = words.tobytes()
    open(os.path.join(d, doc["buffers"][0]["uri"]), "wb").write(copy)
    scaled = json.loads(json.dumps(doc))
    for _, _, _, a in spans:
        acc = scaled["accessors"][a]
        for key in ("min", "max"):
            if key in acc: acc[key] = [c * k for c in acc[key]]
    json.dump(scaled, open(os.path.join(d, "MaterialsVariantsShoe.gltf"), "w"))
    for f in os.listdir(shoe):
        if f.endswith(".jpg") or f == "SOURCE.txt":
            os.symlink(os.path.join(shoe, f), os.path.join(d, f))
PY
run() { # name, glob, cache
  cat > "$WORK/c.toml" <<EOT
out = "$WORK/out"
[sequences]
per_scene = $((48 / FRAMES))
frames = $FRAMES
objects = [1, 3]
[[scenes]]
path = "$ROOT/scenes/procedural-floor"
[[meshes]]
path = "$2"
EOT
  rm -rf "$WORK/out"
  local line
  line=$(ARSYNTH_CACHE_DIR="$3" /usr/bin/time -f "TIME %e s wall, peak RSS %M KB" "$BIN" generate --quiet --config "$WORK/c.toml" 2>&1 | grep -E "^wrote|^TIME" | tr '\n' ' ')
  echo "$1: $(sed -E 's/.*\(([0-9.]+ frames\/s)\)(.*first frame ([0-9.]+ s) after start)?.*TIME (.*)/first frame \3, \1, \4/' <<<"$line")"
}
dry() { # glob, cache
  local t0 t1; t0=$(date +%s.%N)
  ARSYNTH_CACHE_DIR="$2" "$BIN" generate --dry-run --config "$WORK/c.toml" >/dev/null
  t1=$(date +%s.%N); echo "  dry run $(echo "$t1 - $t0" | bc | sed 's/^\./0./') s"
}
for n in 1 "${SIZES[@]}"; do
  if [ "$n" = 1 ]; then glob="$WORK/meshes/s00001/MaterialsVariantsShoe.gltf"; else
    mkdir -p "$WORK/cat$n"; for i in $(seq -f "%05g" 1 "$n"); do ln -s "$WORK/meshes/s$i" "$WORK/cat$n/s$i"; done
    glob="$WORK/cat$n/*/MaterialsVariantsShoe.gltf"; fi
  cache="$WORK/cache$n"
  run "$n meshes, cold" "$glob" "$cache"
  run "$n meshes, warm" "$glob" "$cache"
  dry "$glob" "$cache"
done
