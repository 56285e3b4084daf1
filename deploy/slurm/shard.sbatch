#!/usr/bin/env bash
# One shard of an arsynth dataset, as a task of a Slurm job array:
#   sbatch --array=0-15 deploy/slurm/shard.sbatch generate --config shoes.toml --out /shared/shoes
# The shard index and count come from SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT (or
# _MIN/_MAX); every task writes into the same dataset folder, each its own journal.
# Requeued or resubmitted, a task resumes: finished sequences are checked and skipped.
# `exec` makes arsynth the task's process, so preemption's SIGTERM reaches it: it finishes
# the frame in flight, records its journal and exits 143.
#SBATCH --job-name=arsynth
#SBATCH --requeue
#SBATCH --open-mode=append
set -euo pipefail
exec "${ARSYNTH:-arsynth}" "$@" --quiet
