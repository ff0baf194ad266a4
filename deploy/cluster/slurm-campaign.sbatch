#!/bin/bash
# One slice of a benchmark campaign per Slurm array task; docs/CAMPAIGNS.md.
#
#   PGAP_BIN=/opt/pgap/bin PGAP_WORLDS=/opt/pgap/worlds PGAP_OUT=/scratch/campaign \
#   PGAP_BENCH_ARGS="--paper --seeds 0-9,40-99" \
#   sbatch --array=0-15 deploy/cluster/slurm-campaign.sbatch
#
# Task i of an array of N tasks runs `sim-feeder bench ... --shard (i+1)/N` into
# $PGAP_OUT/shard-(i+1); `sim-feeder bench merge $PGAP_OUT/shard-* --out $PGAP_OUT/all` (the
# job slurm-merge.sbatch, submitted with --dependency=afterok:<array job id>) combines them.
# Only the release binaries (sim-feeder, planner-service, driver-shim) and the worlds are needed
# on the nodes; every run uses a private iceoryx2 domain under the task's temporary directory.
#SBATCH --job-name=pgap-campaign
#SBATCH --cpus-per-task=2
#SBATCH --output=pgap-campaign-%A_%a.out
set -euo pipefail
: "${PGAP_BIN:?directory of the release binaries}" "${PGAP_WORLDS:?directory of worlds/ (scenarios.csv and maps)}"
: "${PGAP_OUT:?output directory shared by the tasks}"
count=${SLURM_ARRAY_TASK_COUNT:?run as an array job: sbatch --array=0-(N-1)}
index=$((SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN + 1))
export TMPDIR="${TMPDIR:-/tmp}/pgap-$SLURM_JOB_ID-$index"
mkdir -p "$TMPDIR" "$PGAP_OUT"
trap 'rm -rf "$TMPDIR"' EXIT
# shellcheck disable=SC2086 # PGAP_BENCH_ARGS is a list of arguments
"$PGAP_BIN/sim-feeder" bench --scenarios "$PGAP_WORLDS/scenarios.csv" ${PGAP_BENCH_ARGS:-} \
    --jobs "${SLURM_CPUS_PER_TASK:-1}" --shard "$index/$count" --out "$PGAP_OUT/shard-$index"
