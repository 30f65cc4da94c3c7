#!/usr/bin/env bash
# Merges every slice under "$RUNS/parts/" (see run-shard.sh) into the report
# one unsharded run writes, in a new run folder under "$RUNS". Its exit code
# is the job's: 0 all passed, 3 a case or point failed, 4 inconclusive
# (process mode), 2 the slices do not make one job (one missing, one twice,
# another config).
set -euo pipefail
runs=${RUNS:-runs}
shopt -s nullglob
parts=("$runs"/parts/*/)
if [[ ${#parts[@]} -eq 0 ]]; then
    echo "merge.sh: no slices under $runs/parts/" >&2
    exit 2
fi
exec "${RAILSTEER:-railsteer}" merge --out "$runs" "${parts[@]}"
