#!/usr/bin/env bash
# One slice of a railsteer job per task of a Slurm job array. Submit it with
# submit.sh, which also queues the merge after the last slice.
#SBATCH --job-name=railsteer-slices
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --time=01:00:00
#SBATCH --output=railsteer-slices-%A_%a.out
set -euo pipefail
exec "${RAILSTEER_DEPLOY:?submit with deploy/slurm/submit.sh}/run-shard.sh"
