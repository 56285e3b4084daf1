#!/usr/bin/env bash
# The merge of a sharded dataset, run once every shard has succeeded:
#   sbatch --dependency=afterok:<array job id> deploy/slurm/merge.sbatch /shared/shoes
# With output.bop the merge also draws every object alone (the BOP export): give it the
# shards' GPU (e.g. --gres=gpu:1) and their inputs at the same paths.
#SBATCH --job-name=arsynth-merge
set -euo pipefail
exec "${ARSYNTH:-arsynth}" merge "$@"
