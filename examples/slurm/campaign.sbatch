#!/bin/bash
# One campaign as a Slurm job array: task k runs shard k of N, where N is the array's size,
# into OUT/shard=k. eha-mc reads its shard from SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN,
# SLURM_ARRAY_TASK_STEP and SLURM_ARRAY_TASK_COUNT, so the array must be contiguous
# (--array=0-15, or 1-16, or 0-30:2; not a list like 1,5,9).
#
#   jobid=$(sbatch --parsable --array=0-15 examples/slurm/campaign.sbatch campaigns/bench.toml out/bench)
#   sbatch --dependency=afterok:$jobid --wrap "eha-mc summary out/bench"    # merge the shards
#
# --resume makes a task safe to run again: a requeued or preempted task continues from its
# finished chunks, and a finished one does nothing. Slurm's SIGTERM at the time limit or on
# scancel stops eha-mc after its chunk in progress (KillWait leaves it 30 s by default).
# EHA_MC names the binary (default: eha-mc on PATH).
#SBATCH --job-name=eha-mc
#SBATCH --array=0-3
#SBATCH --cpus-per-task=2
#SBATCH --requeue
#SBATCH --output=eha-mc-%A_%a.out
set -euo pipefail

campaign=${1:?usage: sbatch campaign.sbatch CAMPAIGN.toml OUT}
out=${2:?usage: sbatch campaign.sbatch CAMPAIGN.toml OUT}
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
exec "${EHA_MC:-eha-mc}" campaign "$campaign" --out "$out" --resume
