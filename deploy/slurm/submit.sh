#!/usr/bin/env bash
# Usage: deploy/slurm/submit.sh [SLICES]   (default 8)
#
# Submits a job array of SLICES tasks, each one slice of the job (see
# ../run-shard.sh for RAILSTEER_JOB, RAILSTEER_CONFIG, RAILSTEER), and the
# merge, to start once every slice has ended with exit code 0. RUNS (default
# runs/slurm-<date>-<time> under the current folder) must be on a file
# system every node sees; the report is a run folder in it.
set -euo pipefail
slices=${1:-8}
if ! [[ "$slices" =~ ^[1-9][0-9]*$ ]]; then
    echo "submit.sh: SLICES must be a whole number from 1, not '$slices'" >&2
    exit 2
fi
here=$(cd "$(dirname "$0")/.." && pwd)
export RAILSTEER_DEPLOY=$here
export RUNS=${RUNS:-$PWD/runs/slurm-$(date +%Y%m%d-%H%M%S)}
export RAILSTEER=${RAILSTEER:-$(command -v railsteer || echo "$here/../target/release/railsteer")}
mkdir -p "$RUNS/parts"
array=$(sbatch --parsable --array=1-"$slices" --export=ALL "$here/slurm/shards.sbatch")
array=${array%%;*}
merge=$(sbatch --parsable --dependency=afterok:"$array" --kill-on-invalid-dep=yes \
    --export=ALL "$here/slurm/merge.sbatch")
echo "slices: array job $array ($slices tasks); merge: job ${merge%%;*}; report under $RUNS"
