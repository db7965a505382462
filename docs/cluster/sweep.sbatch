#!/bin/bash
# A Table 2.1 sweep as a Slurm job array: one shard of the sweep's points per task, then
#   needle sweep --param guess --merge shards/sweep_guess.shard-*.json --out out/sweep
# which writes the CSV, JSON and plot as one process would. Keep --array's size and SHARDS
# equal (at most the sweep's points: 16 for guess, 5 for kappa-true and n, 4 for q-true).
#SBATCH --job-name=steer-sweep
#SBATCH --array=0-3
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --output=shards/sweep-%a.log
set -euo pipefail
PARAM=${PARAM:-guess}
SHARDS=${SHARDS:-4}
SEED=${SEED:-1}
OUT=${OUT:-shards}
needle sweep --param "$PARAM" --seed "$SEED" --shard "${SLURM_ARRAY_TASK_ID}/${SHARDS}" --out "$OUT"
