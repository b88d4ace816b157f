#!/usr/bin/env bash
# push-sweep.toml's robustness sweep as a Slurm job array, one array task per shard. Submit it
# from the repository root (the sweep file's path is relative) with tandem-scenarios on PATH:
#   sbatch scenarios/sweeps/examples/slurm-array.sbatch
# Smaller or elsewhere: TRIALS=16 OUT=/scratch/sweep sbatch ... (sbatch passes the environment).
#SBATCH --job-name=tandem-sweep
#SBATCH --array=0-7
#SBATCH --cpus-per-task=2
#SBATCH --time=02:00:00
#SBATCH --output=tandem-sweep-%A_%a.log
set -euo pipefail

# Shards count from the array's first index, one per task, so any contiguous range works
# (sbatch --array=0-15 overrides the line above). Rerun a failed task with
# `scontrol requeue <jobid>_<task>`: a new sbatch --array=3 would be a sweep of one shard.
shard=$((SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN))
export TANDEM_SHARD="${shard}/${SLURM_ARRAY_TASK_COUNT}"

# exec: the scheduler's SIGTERM (time limit, preemption) goes straight to the runner, which
# stops its trials; the task run again into the same folder resumes the shard.
exec tandem-scenarios sweep "${SWEEP:-scenarios/sweeps/push-sweep.toml}" \
  --trials "${TRIALS:-1000}" --seed "${SEED:-1}" \
  --jobs "${SLURM_CPUS_PER_TASK:-1}" \
  --out "${OUT:-sweep-out}/shard-${shard}"

# Merging once every task has succeeded (afterok on an array waits for all its tasks):
#   jobid=$(sbatch --parsable scenarios/sweeps/examples/slurm-array.sbatch)
#   sbatch --dependency=afterok:"${jobid%%;*}" --cpus-per-task=1 --time=00:10:00 \
#     --wrap 'tandem-scenarios sweep-merge sweep-out/shard-*/ --out sweep-out/merged'
