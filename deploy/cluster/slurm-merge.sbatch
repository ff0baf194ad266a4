#!/bin/bash
# Merges the slices of a campaign made by slurm-campaign.sbatch; docs/CAMPAIGNS.md.
#
#   sbatch --dependency=afterok:<array job id> deploy/cluster/slurm-merge.sbatch
#SBATCH --job-name=pgap-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=pgap-merge-%j.out
set -euo pipefail
: "${PGAP_BIN:?directory of the release binaries}" "${PGAP_OUT:?output directory of the campaign}"
"$PGAP_BIN/sim-feeder" bench merge "$PGAP_OUT"/shard-* --out "$PGAP_OUT/all"
