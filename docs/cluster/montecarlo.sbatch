#!/bin/bash
# The Monte Carlo study as a Slurm job array: one shard per array task, then `needle merge`.
#   sbatch docs/cluster/montecarlo.sbatch                  # 16 shards of 2×10⁵ trajectories
#   needle merge shards/montecarlo-*.json --json montecarlo.json   # after the array finished
# Keep --array's size and SHARDS equal. Every task needs `needle` on its PATH (docs/cluster.md).
#SBATCH --job-name=steer-montecarlo
#SBATCH --array=0-15
#SBATCH --cpus-per-task=4
#SBATCH --time=00:30:00
#SBATCH --output=shards/montecarlo-%a.log
set -euo pipefail
SHARDS=${SHARDS:-16}
TRAJECTORIES=${TRAJECTORIES:-200000}
SEED=${SEED:-1}
OUT=${OUT:-shards}
mkdir -p "$OUT"
needle montecarlo --trajectories "$TRAJECTORIES" --seed "$SEED" \
    --shard "${SLURM_ARRAY_TASK_ID}/${SHARDS}" --threads "${SLURM_CPUS_PER_TASK:-1}" \
    --json "$OUT/montecarlo-${SLURM_ARRAY_TASK_ID}.json"
