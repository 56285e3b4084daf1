#!/bin/bash
# Side by side with pyrender (issue 14's peer workload, not a test): ../shared/peers/pyrender/run.py
# --frames 60 and `arsynth generate` of 60 frames of the same glTF shoe (one per frame) on the
# bundled floor, every output, alternated ROUNDS times in one sitting. Prints each process's wall
# and CPU seconds and peak RSS, then the medians and the median of the rounds' ratios.
#   tools/bench/pyrender.sh [ROUNDS=5] [BIN=target/release/arsynth] [PYTHON=python3]
# PYTHON must have ../shared/peers/requirements.txt installed (e.g. a venv's python).
set -euo pipefail
ROUNDS=${1:-5}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
BIN=${2:-$ROOT/target/release/arsynth}
PYTHON=${3:-python3}
SHARED=$ROOT/../shared
[ -x "$BIN" ] || (cd "$ROOT" && cargo build --release)
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
cat > "$WORK/arsynth.toml" <<EOT
seed = 1
[sequences]
per_scene = 1
frames = 60
objects = [1, 1]
[[scenes]]
path = "$ROOT/scenes/procedural-floor"
[[meshes]]
path = "$SHARED/assets/meshes/materials-variants-shoe/MaterialsVariantsShoe.gltf"
EOT
for i in $(seq 1 "$ROUNDS"); do
  rm -rf "$WORK/py" "$WORK/ar"
  /usr/bin/time -f "pyrender %e %U %S %M" -o "$WORK/t" "$PYTHON" "$SHARED/peers/pyrender/run.py" --frames 60 --out "$WORK/py" >/dev/null 2>&1
  cat "$WORK/t" | tee -a "$WORK/all"
  /usr/bin/time -f "arsynth %e %U %S %M" -o "$WORK/t" "$BIN" generate --config "$WORK/arsynth.toml" --out "$WORK/ar" --quiet >/dev/null 2>&1
  cat "$WORK/t" | tee -a "$WORK/all"
done
python3 - "$WORK/all" <<'PY'
import sys, statistics as st
rows = [l.split() for l in open(sys.argv[1])]
py = [r for r in rows if r[0] == "pyrender"]; ar = [r for r in rows if r[0] == "arsynth"]
for name, rs in (("pyrender", py), ("arsynth", ar)):
    wall = [float(r[1]) for r in rs]
    print(f"{name}: wall median {st.median(wall):.2f} s ({min(wall):.2f}-{max(wall):.2f}), {60 / st.median(wall):.1f} frames/s,"
          f" CPU {st.median(float(r[2]) + float(r[3]) for r in rs):.1f} s, peak RSS {st.median(int(r[4]) for r in rs) / 1024:.0f} MiB")
print(f"ratio (median of the rounds'): {st.median(float(p[1]) / float(a[1]) for p, a in zip(py, ar)):.2f}x")
PY
