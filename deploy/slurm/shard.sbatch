#!/usr/bin/env bash
# One shard of an arsynth dataset, as a task of a Slurm job array:
#   ARSYNTH_SHARDS=16 sbatch --array=0-15 deploy/slurm/shard.sbatch generate --config shoes.toml --out /shared/shoes
# The shard index is SLURM_ARRAY_TASK_ID and the count ARSYNTH_SHARDS (sbatch passes the
# environment on; without it the count is the array's, SLURM_ARRAY_TASK_COUNT). Every task
# writes into the same dataset folder, each its own journal. Requeued or resubmitted alone
# (ARSYNTH_SHARDS=16 sbatch --array=5 …), a task resumes: finished units are checked and skipped.
# `exec` makes arsynth the task's process, so preemption's SIGTERM reaches it: it finishes
# the frame in flight, records its journal and exits 143.
#SBATCH --job-name=arsynth
#SBATCH --requeue
#SBATCH --open-mode=append
set -euo pipefail
exec "${ARSYNTH:-arsynth}" "$@" --quiet
