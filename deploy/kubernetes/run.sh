#!/usr/bin/env bash
# Usage: deploy/kubernetes/run.sh
#
# Runs railsteer-slices (slices-job.yaml) to its end, then railsteer-merge
# on its slices, prints the merge's report and exits with its code (0 all
# passed, 3 a case failed, ...). Needs kubectl on a cluster with the
# railsteer:latest image (deploy/Dockerfile) and the railsteer-runs volume
# (pvc.yaml). Earlier Jobs of these names are deleted first.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
kubectl delete job railsteer-slices railsteer-merge --ignore-not-found
kubectl apply -f "$here/slices-job.yaml"
# Wait for either end: Complete, or Failed (a slice failed its retries).
wait_for() {
    local job=$1
    while true; do
        local done failed
        done=$(kubectl get job "$job" -o jsonpath='{.status.conditions[?(@.type=="Complete")].status}')
        failed=$(kubectl get job "$job" -o jsonpath='{.status.conditions[?(@.type=="Failed")].status}')
        [[ "$done" == True ]] && return 0
        [[ "$failed" == True ]] && return 1
        sleep 10
    done
}
if ! wait_for railsteer-slices; then
    echo "run.sh: a slice failed; see kubectl logs -l job-name=railsteer-slices" >&2
    exit 1
fi
uid=$(kubectl get job railsteer-slices -o jsonpath='{.metadata.uid}')
sed "s|RUNS_OF_SLICES|/runs/$uid|" "$here/merge-job.yaml" | kubectl apply -f -
status=0
wait_for railsteer-merge || status=$?
kubectl logs job/railsteer-merge
if [[ $status -ne 0 ]]; then
    code=$(kubectl get pods -l job-name=railsteer-merge \
        -o jsonpath='{.items[0].status.containerStatuses[0].state.terminated.exitCode}')
    exit "${code:-1}"
fi
