#!/usr/bin/env bash
# One shard of a Monte Carlo batch as a Slurm job-array task.
#
#   sbatch --array=0-9 scripts/slurm-batch.sh SCENARIO TRIALS OUTDIR
#   trepan merge OUTDIR/shard-* --out OUTDIR/all        # once every task is done
#
# Task i of N runs the trials k with k mod N = i into OUTDIR/shard-i, with --resume so that a
# requeued or preempted task goes on where it stopped (Slurm's SIGTERM at the time limit lets
# running trials finish). Without Slurm, set SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT.
#SBATCH --job-name=trepan-batch
#SBATCH --cpus-per-task=8
#SBATCH --time=04:00:00
#SBATCH --output=trepan-batch-%A_%a.out
#SBATCH --requeue
set -euo pipefail

if [ $# -ne 3 ]; then
    echo "usage: $0 SCENARIO TRIALS OUTDIR" >&2
    exit 2
fi
scenario=$1 trials=$2 out=$3
: "${SLURM_ARRAY_TASK_ID:?run as a job array (sbatch --array=0-9 …) or set SLURM_ARRAY_TASK_ID}"
: "${SLURM_ARRAY_TASK_COUNT:?set SLURM_ARRAY_TASK_COUNT (Slurm sets it for job arrays)}"

# The binary: $TREPAN, else the release build of this checkout, else trepan on PATH.
root=$(cd "$(dirname "$0")/.." && pwd)
trepan=${TREPAN:-$root/target/release/trepan}
[ -x "$trepan" ] || trepan=$(command -v trepan) || {
    echo "no trepan binary: build it with 'cargo build --release' or set TREPAN" >&2
    exit 2
}

exec "$trepan" batch "$scenario" \
    --trials "$trials" \
    --jobs "${SLURM_CPUS_PER_TASK:-$(nproc)}" \
    --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT" \
    --out "$out/shard-$SLURM_ARRAY_TASK_ID" \
    --resume
