#!/bin/bash
# Two builds against each other (not a test): `bench` alternated ROUNDS times, on the bundled
# scene with 3 shoes and with the ../shared glTF shoe alone, through Vulkan and GL; prints the
# medians of frames/s and of the render stage's ms a frame. Compare builds only within a sitting:
# this machine's speed drifts by up to 2x over minutes.
#   tools/bench/ab.sh BIN_A BIN_B [ROUNDS=3] [FRAMES=48]
set -euo pipefail
A=$1; B=$2; ROUNDS=${3:-3}; FRAMES=${4:-48}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
SHOE=$ROOT/../shared/assets/meshes/materials-variants-shoe/MaterialsVariantsShoe.gltf
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
printf '[render]\nbackend = "gl"\n' > "$WORK/gl.toml"
cd "$ROOT"
for i in $(seq 1 "$ROUNDS"); do
  for bin in "$A" "$B"; do
    for backend in vulkan gl; do
      config=(); [ $backend = gl ] && config=(--config "$WORK/gl.toml")
      echo "$bin $backend 3-shoes $("$bin" bench --frames "$FRAMES" --objects 3 "${config[@]}" 2>&1 | tr '\n' ' ')" >> "$WORK/all"
      echo "$bin $backend 1-gltf $("$bin" bench --frames "$FRAMES" --objects 1 --mesh "$SHOE" "${config[@]}" 2>&1 | tr '\n' ' ')" >> "$WORK/all"
    done
  done
done
python3 - "$WORK/all" <<'PY'
import sys, re, statistics as st
runs = {}
for line in open(sys.argv[1]):
    binary, backend, load, rest = line.split(" ", 3)
    fps = float(re.search(r"end to end: ([0-9.]+)", rest).group(1))
    render = float(re.search(r"render ([0-9.]+)", rest).group(1))
    runs.setdefault((binary, backend, load), []).append((fps, render))
for (binary, backend, load), v in sorted(runs.items(), key=lambda kv: (kv[0][2], kv[0][1], kv[0][0])):
    print(f"{load:8} {backend:6} {binary}: {st.median(f for f, _ in v):.2f} frames/s, render {st.median(r for _, r in v):.1f} ms/frame")
PY
