#!/usr/bin/env bash
# One slice of a sharded railsteer job, numbered by the batch system that
# started it; its partial result goes to "$RUNS/parts/". When every slice
# is done, merge.sh makes the report one unsharded run would have written.
#
# The slice number comes from, in this order:
#   a Slurm job array:       SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN, SLURM_ARRAY_TASK_MAX
#   a Kubernetes Indexed Job: JOB_COMPLETION_INDEX (from 0), SHARDS (the Job's completions)
#   by hand:                 SHARD_INDEX (from 1), SHARDS
# and the job from:
#   RAILSTEER_JOB     campaign (the simulation fault campaign, default),
#                     campaign-launch (process mode: one slice per machine),
#                     envelope (analyze envelope)
#   RAILSTEER_CONFIG  a config file (optional; every slice must use the same)
#   RUNS              the folder every slice and the merge share (default: runs)
#   RAILSTEER         the binary (default: railsteer on PATH)
#   RAILSTEER_JOBS    simulation runs at once in this slice (default: every core
#                     the slice is given)
set -euo pipefail
die() {
    echo "run-shard.sh: $*" >&2
    exit 2
}
if [[ -n "${SLURM_ARRAY_TASK_ID:-}" ]]; then
    min=${SLURM_ARRAY_TASK_MIN:-1}
    max=${SLURM_ARRAY_TASK_MAX:?run-shard.sh: SLURM_ARRAY_TASK_ID is set but not SLURM_ARRAY_TASK_MAX}
    index=$((SLURM_ARRAY_TASK_ID - min + 1))
    count=$((max - min + 1))
elif [[ -n "${JOB_COMPLETION_INDEX:-}" ]]; then
    index=$((JOB_COMPLETION_INDEX + 1))
    count=${SHARDS:?run-shard.sh: set SHARDS to the Job\'s completions}
else
    index=${SHARD_INDEX:?run-shard.sh: no slice number (SLURM_ARRAY_TASK_ID, JOB_COMPLETION_INDEX or SHARD_INDEX)}
    count=${SHARDS:?run-shard.sh: set SHARDS to the number of slices}
fi
case "${RAILSTEER_JOB:-campaign}" in
    campaign) args=(faults campaign) ;;
    campaign-launch) args=(faults campaign --mode launch) ;;
    envelope) args=(analyze envelope) ;;
    *) die "RAILSTEER_JOB=${RAILSTEER_JOB}: expected campaign, campaign-launch or envelope" ;;
esac
if [[ -n "${RAILSTEER_CONFIG:-}" ]]; then
    args+=(--config "$RAILSTEER_CONFIG")
fi
if [[ -n "${RAILSTEER_JOBS:-}" && "${RAILSTEER_JOB:-campaign}" != campaign-launch ]]; then
    args+=(--jobs "$RAILSTEER_JOBS")
fi
runs=${RUNS:-runs}
mkdir -p "$runs/parts"
exec "${RAILSTEER:-railsteer}" "${args[@]}" --shard "$index/$count" --out "$runs/parts"
