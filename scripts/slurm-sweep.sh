#!/bin/bash
# Run one sweep as a SLURM array job: every array task computes a disjoint
# shard of the parts and writes into the same result folder.
#
#   sbatch --array=0-63 scripts/slurm-sweep.sh sweeps/stable-region.toml
#   sbatch --array=0-63 scripts/slurm-sweep.sh sweeps/stable-region.toml /scratch/$USER/results
#
# Re-submitting the same array after a timeout or preemption resumes: each
# task skips the parts it (or any earlier run) already finished. To start
# over after changing the spec, delete the result folder first (--fresh on a
# task only deletes that task's own parts). A task resubmitted while its old
# run still writes is refused (the shard's lock) instead of racing it.
# When all tasks are done, run the spec once without --shard (a fixed-points
# sweep's flood fill retries points without a gait from their neighbours'
# gaits, which needs every shard's parts; for other analyses it only checks
# that every part is there), then check the folder:
#   JOB=$(sbatch --parsable --array=0-63 scripts/slurm-sweep.sh SPEC.toml)
#   sbatch --dependency=afterok:$JOB --wrap "fmch sweep SPEC.toml --out results"
#   python3 scripts/check_results.py results/stable-region
#
#SBATCH --job-name=fmch-sweep
#SBATCH --cpus-per-task=8
#SBATCH --mem=4G
#SBATCH --time=12:00:00
#SBATCH --output=fmch-sweep-%A_%a.log

set -euo pipefail

SPEC=${1:?usage: sbatch --array=0-N scripts/slurm-sweep.sh SPEC.toml [OUT]}
OUT=${2:-results}
FMCH=${FMCH:-fmch}            # path to a release build: target/release/fmch

: "${SLURM_ARRAY_TASK_ID:?run with sbatch --array=0-N}"
# The number of shards is the array size (array indices must be 0..N-1).
N=${SLURM_ARRAY_TASK_COUNT:-$((SLURM_ARRAY_TASK_MAX + 1))}
I=$SLURM_ARRAY_TASK_ID
THREADS=${SLURM_CPUS_PER_TASK:-1}

echo "fmch sweep $SPEC shard $I/$N with $THREADS threads into $OUT on $(hostname)"
exec "$FMCH" sweep "$SPEC" --out "$OUT" --shard "$I/$N" --threads "$THREADS"
