#!/usr/bin/env bash
# Smoke test of docksim on a real Slurm (issue 15): a single-node cluster started here
# (Debian's slurm-wlm and munge, installed when absent and root; no systemd: munged,
# slurmctld and slurmd started directly, stopped by PID on exit, even on failure), then
#   1. the README's job script (docksim.sbatch, taken from README.md) as an array of 4,
#      the merge chained with --dependency=afterok, merged summary.json == one machine's;
#   1b. a lost task resubmitted (sbatch --array=2): refused alone, run as shard 2 of 4
#      with --shard-count 4, merged again, the same;
#   1c. a list array with no regular step (--array=0,3,7): every task refused;
#   2. the offset array --array=1-4 and 3. the stepped array --array=0-6:2, the same;
#   4. a task requeued (scontrol requeue) while it runs: it resumes, its run indices are
#      unique, the merge complete and equal, its log holds both attempts (--open-mode);
#   5. the README's srun job (shards from SLURM_PROCID/SLURM_NTASKS), the same.
# Exit 0: passed; 77: skipped (one line on stderr says why: not root, no apt-get, the
# install failed); anything else: failed.
#
# DOCKSIM=/path/to/docksim uses that binary; else `cargo build -p sim --bin docksim`
# (the dev profile, as `cargo test` leaves it: about as fast as release for batches).
# SMOKE_RUNS (default 8) runs per batch; SMOKE_KEEP=1 keeps the temp folder.
set -euo pipefail
cd "$(dirname "$0")/../.."
REPO=$PWD
RUNS=${SMOKE_RUNS:-8}
started=$(date +%s)

skip() {
    echo "slurm smoke test skipped: $*" >&2
    exit 77
}
say() { echo "== slurm smoke [$(($(date +%s) - started)) s]: $*"; }

# ---- Slurm and munge --------------------------------------------------------------
# The daemons live in /usr/sbin, which a PATH may lack.
export PATH="$PATH:/usr/sbin:/sbin"
have_all() {
    local c
    for c in munged slurmctld slurmd sbatch squeue scontrol sinfo; do
        command -v "$c" >/dev/null || return 1
    done
}
[ "$(id -u)" = 0 ] || skip "not root (the daemons run as root; install slurm-wlm and munge and run as root)"
command -v jq >/dev/null || missing_jq=1
if ! have_all || [ -n "${missing_jq:-}" ]; then
    command -v apt-get >/dev/null || skip "slurm-wlm/munge/jq absent and no apt-get to install them"
    say "installing slurm-wlm, munge and jq (apt-get)"
    # No service may start on install: policy-rc.d says no (removed after, if ours).
    own_policy=
    if [ ! -e /usr/sbin/policy-rc.d ]; then
        printf '#!/bin/sh\nexit 101\n' >/usr/sbin/policy-rc.d
        chmod 755 /usr/sbin/policy-rc.d
        own_policy=1
    fi
    apt_install() {
        DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
            slurm-wlm munge jq >/tmp/docksim-slurm-apt.log 2>&1
    }
    ok=0
    apt_install || { apt-get update >/dev/null 2>&1 && apt_install; } || ok=$?
    [ -n "$own_policy" ] && rm -f /usr/sbin/policy-rc.d
    [ "$ok" = 0 ] || skip "apt-get install slurm-wlm munge jq failed (log: /tmp/docksim-slurm-apt.log)"
    have_all || skip "slurm-wlm installed but its commands are not on PATH"
fi

# ---- docksim ----------------------------------------------------------------------
if [ -z "${DOCKSIM:-}" ]; then
    nice -n 10 cargo build -q -p sim --bin docksim
    DOCKSIM=$REPO/target/debug/docksim
fi
[ -x "$DOCKSIM" ] || { echo "DOCKSIM=$DOCKSIM is not an executable" >&2; exit 1; }
BIN=$(mktemp -d /tmp/docksim-slurm-bin.XXXXXX)
ln -s "$(readlink -f "$DOCKSIM")" "$BIN/docksim"
# The README: docksim on every node's PATH (here the one node; sbatch exports PATH).
export PATH="$BIN:$PATH"

# ---- the cluster ------------------------------------------------------------------
T=$(mktemp -d /tmp/docksim-slurm.XXXXXX)
chmod 700 "$T"
export SLURM_CONF=$T/slurm.conf
PIDS=()
cleanup() {
    local rc=$? p i
    trap - EXIT
    set +e
    if [ "$rc" != 0 ] && [ "$rc" != 77 ]; then
        echo "== slurm smoke FAILED (rc $rc): the logs" >&2
        for f in "$T"/slurmctld.log "$T"/slurmd.log "$T"/work/*/logs/*; do
            [ -f "$f" ] && { echo "--- $f" >&2; tail -n 25 "$f" >&2; }
        done
    fi
    # Jobs first (their processes belong to slurmstepd, not to the daemons' PIDs).
    if [ "${#PIDS[@]}" -gt 0 ] && command -v scancel >/dev/null; then
        scancel --quiet --full --user=root >/dev/null 2>&1 || true
        for i in $(seq 1 20); do
            [ -z "$(squeue -h 2>/dev/null)" ] && break
            sleep 0.5
        done
    fi
    # The daemons, by PID, newest first.
    for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do
        kill "${PIDS[i]}" 2>/dev/null
    done
    for p in "${PIDS[@]}"; do
        for i in $(seq 1 20); do kill -0 "$p" 2>/dev/null || break; sleep 0.25; done
        kill -9 "$p" 2>/dev/null
        wait "$p" 2>/dev/null
    done
    # Anything left that this cluster started (a slurmstepd, a job's process): its
    # environment names this cluster's slurm.conf.
    for p in /proc/[0-9]*; do
        p=${p#/proc/}
        { [ "$p" = $$ ] || [ "$p" = "$BASHPID" ]; } && continue
        if { tr '\0' '\n' <"/proc/$p/environ"; } 2>/dev/null | grep -qxF "SLURM_CONF=$SLURM_CONF"; then
            kill -9 "$p" 2>/dev/null && echo "killed leftover PID $p ($(cat /proc/$p/comm 2>/dev/null))" >&2
        fi
    done
    if [ -n "${SMOKE_KEEP:-}" ]; then
        echo "kept $T" >&2
    else
        rm -rf "$T"
    fi
    rm -rf "$BIN"
    say "done, rc $rc, $(($(date +%s) - started)) s"
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# Two free TCP ports for slurmctld and slurmd.
port_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
pick_port() {
    local p
    for p in $(shuf -i 20000-60000 -n 50); do
        [ "$p" != "${1:-}" ] && port_free "$p" && { echo "$p"; return; }
    done
    echo "no free port" >&2
    return 1
}
CTLD_PORT=$(pick_port)
SLURMD_PORT=$(pick_port "$CTLD_PORT")

mkdir -p "$T/munge" "$T/state" "$T/spool" "$T/work"
chmod 700 "$T/munge"
if command -v mungekey >/dev/null; then
    mungekey --create --keyfile="$T/munge/munge.key"
else
    dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 status=none
fi
chmod 600 "$T/munge/munge.key"
munged --foreground --force --socket="$T/munge/munge.socket" --key-file="$T/munge/munge.key" \
    --pid-file="$T/munge/munged.pid" --log-file="$T/munge/munged.log" \
    --seed-file="$T/munge/munged.seed" >/dev/null 2>&1 &
PIDS+=($!)
for i in $(seq 1 40); do [ -S "$T/munge/munge.socket" ] && break; sleep 0.25; done
[ -S "$T/munge/munge.socket" ] || { echo "munged did not start: $(cat "$T/munge/munged.log")" >&2; exit 1; }

HOST=$(hostname -s)
# The node as slurmd sees it (CPUs, sockets, RealMemory), minus the uptime.
NODE_LINE=$(slurmd -C | head -n 1)
case "$NODE_LINE" in NodeName=*) ;; *) echo "slurmd -C: $NODE_LINE" >&2; exit 1 ;; esac
NODE=$(sed 's/^NodeName=\([^ ]*\).*/\1/' <<<"$NODE_LINE")
CPUS=$(sed -n 's/.* CPUs=\([0-9]*\).*/\1/p' <<<"$NODE_LINE")
cat >"$SLURM_CONF" <<EOF
ClusterName=docksimsmoke
SlurmctldHost=$HOST
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$T/munge/munge.socket
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
KillWait=5
MinJobAge=600
$NODE_LINE State=UNKNOWN
PartitionName=smoke Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -D -f "$SLURM_CONF" >"$T/slurmctld.out" 2>&1 &
PIDS+=($!)
slurmd -D -f "$SLURM_CONF" >"$T/slurmd.out" 2>&1 &
PIDS+=($!)
for i in $(seq 1 120); do
    state=$(sinfo -h -n "$NODE" -o %T 2>/dev/null || true)
    [ "$state" = idle ] && break
    sleep 0.5
done
[ "$state" = idle ] || { echo "the node is not idle after 60 s: '$state'" >&2; cat "$T"/slurm*.out >&2; exit 1; }
say "cluster up ($(sinfo --version)): node $NODE ($CPUS CPUs), ports $CTLD_PORT/$SLURMD_PORT, PIDs ${PIDS[*]}"

# ---- the jobs ---------------------------------------------------------------------
# The README's fenced block holding `#SBATCH --job-name=docksim`, the batch made small.
readme_block() {
    awk -v key="$1" '
        /^```/ { if (inblock) { if (hit) { printf "%s", buf; exit } inblock = 0; buf = ""; hit = 0 } else { inblock = 1 } next }
        inblock { buf = buf $0 "\n"; if (index($0, key)) hit = 1 }
    ' "$REPO/README.md"
}
ARRAY_SCRIPT=$(readme_block '#SBATCH --job-name=docksim')
SRUN_SCRIPT=$(readme_block 'srun bash -c')
grep -q -- '--runs 10000' <<<"$ARRAY_SCRIPT" || { echo "README: the job script was not found" >&2; exit 1; }
grep -q -- '--runs 10000' <<<"$SRUN_SCRIPT" || { echo "README: the srun script was not found" >&2; exit 1; }

# A fresh shared directory for one experiment, as the README's user has it.
workdir() {
    local w=$T/work/$1
    mkdir -p "$w/logs" "$w/runs"
    ln -s "$REPO/scenes" "$w/scenes"
    sed "s/--runs 10000/--runs $RUNS/" <<<"$ARRAY_SCRIPT" >"$w/docksim.sbatch"
    sed "s/--runs 10000/--runs $RUNS/" <<<"$SRUN_SCRIPT" >"$w/srun.sbatch"
    echo "$w"
}

# Waits for job $1 to finish; fails unless it COMPLETED.
wait_job() {
    local id=$1 limit=${2:-300} i state reason
    for ((i = 0; i < limit * 2; i++)); do
        state=$(scontrol show job "$id" 2>/dev/null | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | sort -u | tr '\n' ' ' || true)
        reason=$(scontrol show job "$id" 2>/dev/null | sed -n 's/.*Reason=\([^ ]*\).*/\1/p' | sort -u | tr '\n' ' ' || true)
        case "$state" in
            "COMPLETED ") return 0 ;;
            *FAILED* | *CANCELLED* | *TIMEOUT* | *NODE_FAIL* | *OUT_OF_MEMORY*)
                echo "job $id: $state" >&2; scontrol show job "$id" >&2; return 1 ;;
        esac
        if [[ "$reason" == *DependencyNeverSatisfied* ]]; then
            echo "job $id: DependencyNeverSatisfied (a task failed)" >&2; return 1
        fi
        sleep 0.5
    done
    echo "job $id still $state after $limit s" >&2
    return 1
}

# Waits until every task of job $1 has ended, however; prints their states.
wait_ended() {
    local id=$1 limit=${2:-300} i state
    for ((i = 0; i < limit * 2; i++)); do
        state=$(scontrol show job "$id" 2>/dev/null | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | sort -u | tr '\n' ' ' || true)
        case "$state" in
            *PENDING* | *RUNNING* | *CONFIGURING* | *COMPLETING* | *REQUEUE* | "") sleep 0.5 ;;
            *) echo "$state"; return 0 ;;
        esac
    done
    echo "job $id still $state after $limit s" >&2
    return 1
}

# The README's submission: the array, then the merge after it with afterok.
submit_array() {
    local w=$1 spec=$2 job merge
    shift 2
    job=$(cd "$w" && sbatch --parsable --array="$spec" docksim.sbatch "$@")
    job=${job%%;*}
    merge=$(cd "$w" && sbatch --parsable --dependency=afterok:"$job" --output=logs/merge-%j.out --wrap \
        'docksim merge runs/shard-* --out runs/all && jq -e ".runs == .runs_planned" runs/all/summary.json')
    merge=${merge%%;*}
    echo "$job $merge"
}

# The merged summary must be one machine's, byte for byte; each shard folder one shard.
same_as_one_machine() {
    local w=$1 what=$2 n
    cmp "$ONE/summary.json" "$w/runs/all/summary.json" \
        || { echo "$what: the merged summary differs from one machine's" >&2; diff "$ONE/summary.json" "$w/runs/all/summary.json" >&2; return 1; }
    n=$(jq -r .index "$w"/runs/all/runs.jsonl | sort -n | uniq | wc -l)
    [ "$n" = "$RUNS" ] || { echo "$what: $n distinct runs merged, not $RUNS" >&2; return 1; }
    say "$what: merged summary == one machine's (cmp), $n runs"
}

# One machine, outside Slurm.
ONE=$T/work/one
(cd "$REPO" && env -u SLURM_ARRAY_TASK_ID -u JOB_COMPLETION_INDEX \
    docksim batch scenes/z-motion.json --runs "$RUNS" --seed 1 --jobs "$CPUS" --out "$ONE" >/dev/null)
say "one machine: $RUNS runs"

# 1-3: the arrays, all submitted at once (the node runs what fits).
declare -A JOBS
for spec in 0-3 1-4 0-6:2; do
    w=$(workdir "array-${spec//[:]/_}")
    JOBS[$spec]="$w $(submit_array "$w" "$spec")"
done
for spec in 0-3 1-4 0-6:2; do
    read -r w job merge <<<"${JOBS[$spec]}"
    wait_job "$merge" 600
    shards=$(for d in "$w"/runs/shard-*; do jq -c .shard "$d/batch.json"; done | sort | tr '\n' ' ')
    [ "$shards" = "[0,4] [1,4] [2,4] [3,4] " ] || { echo "--array=$spec: shards $shards" >&2; exit 1; }
    same_as_one_machine "$w" "--array=$spec (tasks $(cd "$w/runs" && echo shard-* | tr -d '\n'))"
done

# 1b: resubmitting a lost task as the README says: its shard folder gone (as when a task
# failed before writing), `sbatch --array=2` alone is refused (a one-task array); with
# the original count, `sbatch --array=2 docksim.sbatch --shard-count 4`, it runs shard 2
# of 4 again, and the merge (again into runs/all) equals one machine's.
read -r w _ <<<"${JOBS[0-3]}"
rm -rf "$w/runs/shard-2" "$w/runs/all"
job=$(cd "$w" && sbatch --parsable --array=2 docksim.sbatch)
job=${job%%;*}
state=$(wait_ended "$job")
[ "$state" = "FAILED " ] || { echo "resubmit: sbatch --array=2 without --shard-count: $state, not FAILED (refused)" >&2; exit 1; }
grep -q "one-task array" "$w/logs/docksim-${job}_2.out" \
    || { echo "resubmit: the refusal is not in the task's log" >&2; cat "$w/logs/docksim-${job}_2.out" >&2; exit 1; }
[ ! -e "$w/runs/shard-2" ] || { echo "resubmit: the refused task wrote runs/shard-2" >&2; exit 1; }
read -r job merge <<<"$(cd "$w" && submit_array . 2 --shard-count 4)"
wait_job "$merge" 300
[ "$(jq -c .shard "$w/runs/shard-2/batch.json")" = "[2,4]" ] || { echo "resubmit: not shard 2 of 4" >&2; exit 1; }
same_as_one_machine "$w" "resubmitted task 2 (sbatch --array=2 docksim.sbatch --shard-count 4; refused without it)"

# 1c: a list array with no regular step (--array=0,3,7): every task refused, naming the
# variables and the fix, nothing written.
w=$(workdir list)
job=$(cd "$w" && sbatch --parsable --array=0,3,7 docksim.sbatch)
job=${job%%;*}
state=$(wait_ended "$job")
[ "$state" = "FAILED " ] || { echo "--array=0,3,7: tasks $state, not all FAILED (refused)" >&2; exit 1; }
for id in 0 3 7; do
    log=$w/logs/docksim-${job}_$id.out
    grep -q "SLURM_ARRAY_TASK_ID=$id.*--shard-count" "$log" \
        || { echo "--array=0,3,7: task $id's log lacks the refusal" >&2; cat "$log" >&2; exit 1; }
done
[ -z "$(ls "$w/runs")" ] || { echo "--array=0,3,7: a refused task wrote runs/" >&2; exit 1; }
say "--array=0,3,7: each task refused: $(grep -h "docksim: error" "$w/logs/docksim-${job}_3.out" | cut -c1-160)..."

# 4: a task requeued while it runs.
w=$(workdir requeue)
read -r job merge <<<"$(submit_array "$w" 0-1)"
# Task 0 has RUNS/2 runs, --jobs 2 (the script's --cpus-per-task): requeue it once its
# first run is in and before its last.
for i in $(seq 1 600); do
    lines=0
    [ -f "$w/runs/shard-0/runs.jsonl" ] && lines=$(wc -l <"$w/runs/shard-0/runs.jsonl")
    [ "$lines" -ge 1 ] && break
    sleep 0.2
done
[ "$lines" -ge 1 ] && [ "$lines" -lt $((RUNS / 2)) ] \
    || { echo "requeue: task 0 had $lines of $((RUNS / 2)) runs at the requeue point" >&2; exit 1; }
scontrol requeue "${job}_0"
say "requeued task ${job}_0 with $lines of its $((RUNS / 2)) runs done"
# A requeued job waits (its BeginTime); make it eligible now.
sleep 1
scontrol update jobid="${job}_0" StartTime=now >/dev/null 2>&1 || true
wait_job "$merge" 600
dups=$(jq -r .index "$w/runs/shard-0/runs.jsonl" | sort -n | uniq -d | tr '\n' ' ')
[ -z "$dups" ] || { echo "requeue: run indices repeated in shard 0: $dups" >&2; exit 1; }
log0=$(ls "$w"/logs/docksim-"$job"_0.out)
grep -q "restart 0" "$log0" && grep -q "restart 1" "$log0" \
    || { echo "requeue: $log0 lacks one attempt (--open-mode=append)" >&2; cat "$log0" >&2; exit 1; }
# The second attempt resumed: it ran only the runs the first had not finished.
rerun=$(sed -n 's/.*; \([0-9]*\) run now in.*/\1/p' "$log0" | tail -n 1)
[ -n "$rerun" ] && [ "$rerun" -le $((RUNS / 2 - lines)) ] \
    || { echo "requeue: the second attempt ran '$rerun' runs, not at most $((RUNS / 2 - lines))" >&2; exit 1; }
same_as_one_machine "$w" "requeued task (resumed: $rerun runs rerun; both attempts in its log; no repeated index)"

# 5: the README's srun job on the node's CPUs, one CPU per task.
w=$(workdir srun)
job=$(cd "$w" && sbatch --parsable --ntasks="$CPUS" --cpus-per-task=1 --output=logs/srun-%j.out srun.sbatch)
job=${job%%;*}
wait_job "$job" 600
n_steps=$(ls -d "$w"/runs/step-* | wc -l)
[ "$n_steps" = "$CPUS" ] || { echo "srun: $n_steps step folders, not $CPUS" >&2; exit 1; }
same_as_one_machine "$w" "srun --ntasks=$CPUS (SLURM_PROCID/SLURM_NTASKS)"

say "passed"
