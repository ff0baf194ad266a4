#!/bin/bash
# The Slurm path of docs/CAMPAIGNS.md, for real, on this machine: starts a one-node Slurm
# cluster on localhost (munge, slurmctld, slurmd, with a private configuration), submits
# slurm-campaign.sbatch as a two-task array and slurm-merge.sbatch after it, waits, and
# compares the merged campaign with the same selection run unsharded.
#
#   deploy/cluster/slurm-selftest.sh BIN_DIR [--install]
#
# BIN_DIR holds sim-feeder, planner-service and driver-shim. --install first installs Debian's
# slurm-wlm and munge (root and apt-get needed). Exit 0 when the merged campaign matches, 1 when
# it does not or a step fails, 77 when Slurm is not there to run (the test harness's "skipped").
set -euo pipefail
bin=$(cd "${1:?usage: slurm-selftest.sh BIN_DIR [--install]}" && pwd)
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
if [ "${2:-}" = "--install" ]; then
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge >/dev/null
fi
for tool in munged slurmctld slurmd sbatch squeue scontrol; do
    command -v "$tool" >/dev/null || { echo "slurm-selftest: $tool not found (install slurm-wlm and munge)"; exit 77; }
done
[ "$(id -u)" = 0 ] || { echo "slurm-selftest: needs root to start munged and slurmd"; exit 77; }

work=$(mktemp -d /tmp/pgap-slurm.XXXXXX)
export SLURM_CONF="$work/slurm.conf"
cleanup() {
    for d in slurmd slurmctld munged; do
        [ -f "$work/$d.pid" ] && kill "$(cat "$work/$d.pid")" 2>/dev/null || true
    done
    sleep 1
    rm -rf "$work"
}
trap cleanup EXIT

# munge: a key of our own, a socket of our own.
mkdir -p "$work/munge"
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 status=none
chmod 700 "$work/munge" && chmod 400 "$work/munge/munge.key"
munged --force --key-file="$work/munge/munge.key" --socket="$work/munge/socket" \
    --pid-file="$work/munged.pid" --log-file="$work/munged.log" --seed-file="$work/munge/seed"
host=$(hostname -s)
node=$(slurmd -C | head -1 | sed "s/^NodeName=[^ ]*/NodeName=$host/; s/ UpTime=.*//")
mkdir -p "$work/spool/ctld" "$work/spool/d" "$work/logs"
cat > "$SLURM_CONF" <<CONF
ClusterName=pgapselftest
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
AuthInfo=socket=$work/munge/socket
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MinJobAge=600
StateSaveLocation=$work/spool/ctld
SlurmdSpoolDir=$work/spool/d
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/logs/slurmctld.log
SlurmdLogFile=$work/logs/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
$node State=UNKNOWN
PartitionName=selftest Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
for _ in $(seq 60); do
    sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)' && break
    sleep 1
done
sinfo -h -o %T | grep -qE '^(idle|mixed|allocated)' || {
    echo "slurm-selftest: the node did not come up"; cat "$work/logs/"*; exit 1; }

# The campaign: three short unicycle runs in two slices, then the merge after both.
export PGAP_BIN="$bin" PGAP_WORLDS="$repo/worlds" PGAP_OUT="$work/campaign"
export PGAP_BENCH_ARGS="--family sector --seeds 0 --fov 60,180,360 --robot unicycle --timeout 8"
cd "$work"
array=$(sbatch --parsable --array=0-1 --cpus-per-task=1 "$here/slurm-campaign.sbatch")
merge=$(sbatch --parsable --dependency=afterok:"$array" "$here/slurm-merge.sbatch")
echo "slurm-selftest: array job $array, merge job $merge"
for _ in $(seq 600); do
    [ -z "$(squeue -h -j "$array,$merge" 2>/dev/null)" ] && break
    sleep 1
done
for j in "$array" "$merge"; do
    state=$(scontrol show job "$j" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | sort -u | tr '\n' ' ')
    echo "slurm-selftest: job $j: $state"
    case "$state" in *COMPLETED*) ;; *) cat "$work"/pgap-*.out 2>/dev/null; exit 1 ;; esac
    case "$state" in *FAILED*|*CANCELLED*|*TIMEOUT*) cat "$work"/pgap-*.out; exit 1 ;; esac
done

# The same selection unsharded, on this machine; the runs must agree run for run on what
# lockstep determines (wall and compute times differ between any two executions).
# shellcheck disable=SC2086
"$bin/sim-feeder" bench --scenarios "$repo/worlds/scenarios.csv" $PGAP_BENCH_ARGS --jobs 1 \
    --out "$work/whole" >/dev/null
python3 - "$work/campaign/all" "$work/whole" <<'PY'
import csv, json, sys
def rows(d):
    r = list(csv.reader(open(f"{d}/runs.csv")))
    keep = [i for i, h in enumerate(r[0]) if "wall" not in h and "_us_" not in h]
    return [[x[i] for i in keep] for x in r]
merged, whole = rows(sys.argv[1]), rows(sys.argv[2])
assert len(merged) == 4, merged
assert merged == whole, (merged, whole)
a, b = (json.load(open(f"{d}/summary.json")) for d in sys.argv[1:3])
for k in ["runs", "success", "collision", "abort", "timeout", "error", "sim_s", "planned"]:
    assert a[k] == b[k], (k, a[k], b[k])
print(f"slurm-selftest: the merged campaign matches the unsharded bench: {a['runs']} runs, {a['success']} successes")
PY
