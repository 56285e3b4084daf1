#!/usr/bin/env bash
# The merge of a sharded dataset, run once every shard has succeeded:
#   sbatch --dependency=afterok:<array job id> deploy/slurm/merge.sbatch /shared/shoes
#SBATCH --job-name=arsynth-merge
set -euo pipefail
exec "${ARSYNTH:-arsynth}" merge "$@"
