#!/usr/bin/env bash
# Submits a sharded arsynth run to Slurm: a job array of SHARDS tasks, then its merge as a
# job that starts only when every task has succeeded (--dependency=afterok).
#
#   deploy/slurm/submit.sh [--wait] SHARDS DATASET -- generate --config shoes.toml
#   deploy/slurm/submit.sh 64 /shared/comp -- composite --cutouts /shared/cut --backgrounds /shared/bg
#
# DATASET is passed to the job as --out. ARSYNTH names the binary (default: arsynth on PATH);
# SBATCH_FLAGS adds sbatch options to both jobs (partition, account, --output, --chdir …).
# With --wait it returns when the merge has finished, with the merge's status.
# The tasks get ARSYNTH_SHARDS=SHARDS, so each task's ID is its shard index, also when one is
# resubmitted alone. The mesh cache (ARSYNTH_CACHE_DIR) defaults to arsynth-cache beside
# DATASET, on the same shared filesystem: the first task to derive a mesh's levels of detail
# and resting poses stores them, and every other task, or a later run, reads them. Prints the
# two job ids. A failed task I: resubmit it and then the merge,
#   ARSYNTH_SHARDS=SHARDS sbatch --array=I deploy/slurm/shard.sbatch ARGS --out DATASET
#   sbatch deploy/slurm/merge.sbatch DATASET
# finished units are checked and skipped.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
wait_flag=()
if [[ "${1:-}" == "--wait" ]]; then wait_flag=(--wait); shift; fi
if [[ $# -lt 4 || "$3" != "--" ]]; then
  echo "usage: $0 [--wait] SHARDS DATASET -- generate|composite ARGS..." >&2
  exit 2
fi
shards="$1" dataset="$2"; shift 3
if ! [[ "$shards" =~ ^[1-9][0-9]*$ ]]; then echo "SHARDS must be a positive number, not '$shards'" >&2; exit 2; fi
export ARSYNTH_SHARDS="$shards"
export ARSYNTH_CACHE_DIR="${ARSYNTH_CACHE_DIR:-$(dirname "$dataset")/arsynth-cache}"
# shellcheck disable=SC2206
extra=(${SBATCH_FLAGS:-})
array=$(sbatch --parsable "${extra[@]}" --array="0-$((shards - 1))" "$here/shard.sbatch" "$@" --out "$dataset")
merge=$(sbatch --parsable "${extra[@]}" "${wait_flag[@]}" --dependency="afterok:${array%%;*}" --kill-on-invalid-dep=yes \
  "$here/merge.sbatch" "$dataset")
echo "array job ${array%%;*}, merge job ${merge%%;*}"
