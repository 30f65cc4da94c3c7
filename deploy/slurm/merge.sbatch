#!/usr/bin/env bash
# The merge of a railsteer job's slices, queued by submit.sh to start when
# every task of the array has ended well.
#SBATCH --job-name=railsteer-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=1G
#SBATCH --time=00:10:00
#SBATCH --output=railsteer-merge-%j.out
set -euo pipefail
exec "${RAILSTEER_DEPLOY:?submit with deploy/slurm/submit.sh}/merge.sh"
