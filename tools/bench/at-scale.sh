#!/usr/bin/env bash
# Dataset-scale benchmarks (issue 12): figures, not pass/fail. Build first
# (cargo build --release); every run writes under ${WORK:-/tmp/arsynth-at-scale}.
#
#   tools/bench/at-scale.sh rss FRAMES        # one run of FRAMES frames: resident memory as it goes, peak
#   tools/bench/at-scale.sh resume FRAMES     # the same command again on that finished run: seconds to check and skip
#   tools/bench/at-scale.sh shards FRAMES     # 1 process vs 2 shards side by side (then merge) on this machine
#   tools/bench/at-scale.sh composite COUNT   # composite start-up with COUNT cut-outs (hard links of ../shared's): first, cached
#
# The generate workload is the bundled scene and shoe, sequences of 40 frames, one shoe a
# frame, shadows, contact shadows, camera effects and MSAA off: the cheapest frame, so that
# the bookkeeping (journal, manifest, scheduler) is what the figures show.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
bin="${ARSYNTH:-$root/target/release/arsynth}"
work="${WORK:-/tmp/arsynth-at-scale}"
mkdir -p "$work"

config() { # FRAMES → path of a config with FRAMES/40 sequences of 40 frames
  local frames=$1 cfg="$work/scale-$1.toml"
  cat > "$cfg" <<TOML
seed = 7
[[scenes]]
path = "$root/scenes/procedural-floor"
[[meshes]]
path = "$root/meshes/procedural-shoe/shoe.obj"
[sequences]
per_scene = $((frames / 40))
frames = 40
objects = [1, 1]
[lighting.shadows]
enabled = false
[lighting.contact_shadow]
enabled = false
[camera]
enabled = false
[render]
msaa = 1
TOML
  echo "$cfg"
}

# Runs a command under /usr/bin/time, sampling the resident memory of its process every 5 s
# (now and peak so far, with the frames journaled so far in OUT); prints the samples, then
# time's summary.
sampled() { # OUT CMD...
  local out=$1; shift
  local t0 pid child rss hwm lines
  t0=$(date +%s)
  /usr/bin/time -f 'peak RSS %M KiB, %e s wall, %U s user, %S s system' "$@" & pid=$!
  while kill -0 "$pid" 2>/dev/null; do
    sleep 5
    child=$(pgrep -P "$pid" | head -n1 || true)
    [[ -n "$child" ]] || continue
    rss=$(awk '/VmRSS/ {print int($2/1024)}' "/proc/$child/status" 2>/dev/null || echo 0)
    hwm=$(awk '/VmHWM/ {print int($2/1024)}' "/proc/$child/status" 2>/dev/null || echo 0)
    lines=$( (cat "$out"/.arsynth/journal/*.jsonl 2>/dev/null || true) | wc -l)
    printf '  t=%5d s  frames journaled %6d  RSS %4s MiB (peak so far %4s MiB)\n' $(( $(date +%s) - t0 )) $(( lines > 0 ? (lines - 1) * 40 : 0 )) "$rss" "$hwm"
  done
  wait "$pid"
}

case "${1:-}" in
rss)
  frames=${2:?frames}; cfg=$(config "$frames"); out="$work/rss-$frames"
  rm -rf "$out"
  echo "generate $frames frames into $out"
  sampled "$out" "$bin" generate --quiet --config "$cfg" --out "$out"
  ;;
resume)
  frames=${2:?frames}; cfg=$(config "$frames"); out="$work/rss-$frames"
  [[ -f "$out/manifest.json" ]] || { echo "run '$0 rss $frames' first" >&2; exit 2; }
  echo "resume of a finished $frames-frame run (every sequence checked against its journal and skipped, then the merge)"
  /usr/bin/time -f 'peak RSS %M KiB, %e s wall' "$bin" generate --quiet --config "$cfg" --out "$out"
  echo "merge --verify-hashes (every file re-hashed)"
  /usr/bin/time -f 'peak RSS %M KiB, %e s wall' "$bin" merge "$out" --verify-hashes
  ;;
shards)
  frames=${2:?frames}; cfg=$(config "$frames"); one="$work/one-$frames" two="$work/two-$frames"
  rm -rf "$one" "$two"
  echo "1 process, $frames frames"
  /usr/bin/time -f '  %e s wall' "$bin" generate --quiet --config "$cfg" --out "$one"
  echo "2 shards side by side, then merge"
  t0=$(date +%s.%N)
  "$bin" generate --quiet --config "$cfg" --out "$two" --shard 0/2 & a=$!
  "$bin" generate --quiet --config "$cfg" --out "$two" --shard 1/2 & b=$!
  wait $a $b
  "$bin" merge "$two" >/dev/null
  printf '  %.1f s wall\n' "$(echo "$(date +%s.%N) - $t0" | bc)"
  if diff -r -q -x .arsynth "$one" "$two"; then echo "  the two datasets are identical"; else echo "  THE DATASETS DIFFER" >&2; exit 1; fi
  ;;
composite)
  count=${2:?count}; src="$root/../shared/assets/cutouts"; cut="$work/cutouts-$count" out="$work/composite-$count"
  rm -rf "$cut" "$out"
  mapfile -t originals < <(find "$src" -type f \( -name '*.png' -o -name '*.webp' \) | sort)
  [[ ${#originals[@]} -gt 0 ]] || { echo "no cut-outs under $src" >&2; exit 2; }
  echo "linking $count cut-outs (of ${#originals[@]} originals) into $cut"
  for ((i = 0; i < count; i++)); do
    f=${originals[i % ${#originals[@]}]}
    d="$cut/shoe/$((i / 1000))"; mkdir -p "$d"
    ln "$f" "$d/$i.${f##*.}"
  done
  for pass in first cached; do
    echo "composite --dry-run ($pass judging)"
    /usr/bin/time -f '  peak RSS %M KiB, %e s wall, %U s user' "$bin" composite --quiet --cutouts "$cut" \
      --backgrounds "$root/../shared/assets/backgrounds" --out "$out" --dry-run
  done
  ;;
*)
  sed -n 2,12p "$0" >&2
  exit 2
  ;;
esac
