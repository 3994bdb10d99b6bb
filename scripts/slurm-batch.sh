#!/usr/bin/env bash
# One shard of a Monte Carlo batch as a Slurm job-array task.
#
#   sbatch --array=0-9 scripts/slurm-batch.sh SCENARIO TRIALS OUTDIR
#   sbatch --array=0-9 --cpus-per-task=8 scripts/slurm-batch.sh …   # more CPUs per task
#   trepan merge OUTDIR/shard-* --out OUTDIR/all                     # once every task is done
#
# Task i of N runs the trials k with k mod N = i into OUTDIR/shard-i, with --resume so that a
# requeued or preempted task goes on where it stopped (a trial cut off mid-way runs again
# from its start; one already written is not run twice). Each task runs as many trials at
# once as it has CPUs: Slurm's allocation (one CPU unless `sbatch --cpus-per-task` asks for
# more), or every CPU of the machine outside Slurm. Without Slurm, set SLURM_ARRAY_TASK_ID
# and SLURM_ARRAY_TASK_COUNT. Relative SCENARIO and OUTDIR paths are from the directory the
# job was submitted from (Slurm starts the task there).
#SBATCH --job-name=trepan-batch
#SBATCH --time=04:00:00
#SBATCH --output=trepan-batch-%A_%a.out
#SBATCH --requeue
set -euo pipefail

if [ $# -ne 3 ]; then
    echo "usage: slurm-batch.sh SCENARIO TRIALS OUTDIR" >&2
    exit 2
fi
scenario=$1 trials=$2 out=$3
: "${SLURM_ARRAY_TASK_ID:?run as a job array (sbatch --array=0-9 …) or set SLURM_ARRAY_TASK_ID}"
: "${SLURM_ARRAY_TASK_COUNT:?set SLURM_ARRAY_TASK_COUNT (Slurm sets it for job arrays)}"

# This script's own path. Under sbatch, $0 is Slurm's copy in its spool directory, so the
# checkout is found from the path the job was submitted with (scontrol's Command=).
script=$0
if [ -n "${SLURM_JOB_ID:-}" ] && command -v scontrol >/dev/null 2>&1; then
    submitted=$(scontrol show job "$SLURM_JOB_ID" -o 2>/dev/null | grep -o 'Command=[^ ]*' | head -1 | cut -d= -f2-)
    [ -n "$submitted" ] && [ -f "$submitted" ] && script=$submitted
fi
root=$(cd "$(dirname "$script")/.." && pwd)

# The binary: $TREPAN, else the release build of this checkout, else trepan on PATH.
trepan=${TREPAN:-$root/target/release/trepan}
if [ ! -x "$trepan" ]; then
    trepan=$(command -v trepan) || {
        echo "no trepan binary at $root/target/release/trepan nor on PATH: build it with 'cargo build --release' or set TREPAN" >&2
        exit 2
    }
fi

jobs=${SLURM_CPUS_PER_TASK:-${SLURM_CPUS_ON_NODE:-$(nproc)}}
exec "$trepan" batch "$scenario" \
    --trials "$trials" \
    --jobs "$jobs" \
    --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT" \
    --out "$out/shard-$SLURM_ARRAY_TASK_ID" \
    --resume
