#!/usr/bin/env bash
# Cluster smoke test: follows docs/cluster.md literally on a real one-node Slurm and on GNU parallel.
#
# What it does:
#   1. installs slurm-wlm, munge and parallel with apt-get if a command is missing (needs root);
#   2. starts munged, slurmctld and slurmd as a one-node cluster (CPUs=2, no systemd, no cgroups),
#      with its own slurm.conf, key, sockets, ports and state in a temporary directory; their PIDs
#      are recorded and they are stopped by PID at exit, also on failure;
#   3. extracts the guide's job script (the fenced block after `<!-- cluster-smoke: slurm-job -->`)
#      and its GNU parallel recipe (after `<!-- cluster-smoke: parallel -->`) from docs/cluster.md;
#   4. Slurm: submits the job script as a 4-task array, merges with a dependent job
#      (`--dependency=afterok`) and `cmp`s every output file against the unsharded run of the same
#      study; deletes one shard and checks that `fdi merge` exits 2 naming it; then the failure path
#      of the guide: one task fails, the merge job waits with `DependencyNeverSatisfied`, only that
#      index is re-submitted (`--array=2`) and merged, and the result is again compared;
#      before all that, a control: a bare `fdi` under `--export=NONE` must not be found;
#   5. GNU parallel: runs the recipe on this machine only (`:` login) and checks it the same way.
#
# The only changes made to the guide's text (each must match exactly one line, or the test fails):
#   job script:  `FDI=…` → the binary under test (absolute path), `RUNS=…` → $SMOKE_RUNS, `N=…` → 4;
#                sbatch command-line options override the `#SBATCH` ones for this 2-CPU node:
#                `--array=0-3 --cpus-per-task=1 --mem=$SMOKE_MEM --time=00:10:00`
#                (`#SBATCH --export=NONE` stays: the tasks see no PATH of ours);
#   parallel:    `FDI=…`, `RUNS=…` as above, `HOSTS=…` → `2/:` (two jobs at a time, this machine).
# fdi montecarlo has no duration option, so the scenario `study.toml` is a short variant of the
# default scenario written below (0.4 s instead of 3 s, two sweep points, calibrated per run), so that
# a debug binary runs the whole test in well under a minute.
#
# Environment: FDI_BIN (default: target/debug/fdi, or $CARGO_TARGET_DIR/debug/fdi, as `cargo test
# --workspace` leaves it; built with `cargo build -p fdi` if absent), SMOKE_RUNS (default 40),
# SMOKE_KEEP=1 keeps the temporary directory. Prints PASS or FAIL with the reasons; exits non-zero
# on failure.
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
GUIDE=$REPO/docs/cluster.md
SMOKE_RUNS=${SMOKE_RUNS:-40}
SMOKE_MEM=${SMOKE_MEM:-500M}
START=$(date +%s)

log() { printf '[cluster-smoke %3ss] %s\n' "$(($(date +%s) - START))" "$*"; }
FAILURES=()
fail() {
    FAILURES+=("$*")
    log "FAIL: $*"
}
die() {
    fail "$*"
    exit 1
}

T=$(mktemp -d /tmp/fdi-cluster-smoke.XXXXXX)
chmod 755 "$T"
mkdir -p "$T"/{munge,state,spool,log,run}
chmod 700 "$T/munge"
DAEMONS=() # "name:pid"
JOBS=()    # every job id we submitted

dump_logs() {
    for f in "$T"/log/*.log; do
        [[ -f $f ]] || continue
        echo "---- $f (last 40 lines)"
        tail -n 40 "$f"
    done
    for f in "$T"/work*/slurm-*.out; do
        [[ -f $f ]] || continue
        echo "---- $f"
        tail -n 20 "$f"
    done
}

stop_all() {
    local rc=$?
    set +e
    if ((${#JOBS[@]})) && [[ -n ${SLURM_CONF:-} ]]; then
        scancel "${JOBS[@]}" 2>/dev/null
        for _ in $(seq 1 20); do
            [[ -z $(squeue -h -o %i 2>/dev/null) ]] && break
            sleep 0.5
        done
    fi
    # Stop in reverse order of start, each by its PID.
    local i
    for ((i = ${#DAEMONS[@]} - 1; i >= 0; i--)); do
        local name=${DAEMONS[i]%%:*} pid=${DAEMONS[i]##*:}
        if kill -0 "$pid" 2>/dev/null; then
            kill -TERM "$pid" 2>/dev/null
            for _ in $(seq 1 20); do
                kill -0 "$pid" 2>/dev/null || break
                sleep 0.25
            done
            kill -0 "$pid" 2>/dev/null && { log "$name ($pid) did not stop: SIGKILL"; kill -KILL "$pid" 2>/dev/null; }
        fi
    done
    if ((rc != 0 || ${#FAILURES[@]})); then
        dump_logs
        echo "cluster-smoke: FAIL ($(($(date +%s) - START)) s)"
        for f in "${FAILURES[@]}"; do echo "  - $f"; done
        ((${#FAILURES[@]})) || echo "  - exited with status $rc"
        echo "  (logs and work directories kept in $T)"
        exit 1
    fi
    if [[ ${SMOKE_KEEP:-0} == 1 ]]; then
        echo "  (kept $T)"
    else
        rm -rf "$T"
    fi
    echo "cluster-smoke: PASS ($(($(date +%s) - START)) s)"
    exit 0
}
trap stop_all EXIT
trap 'exit 130' INT TERM

# ---------------------------------------------------------------------------------------------
# 1. tools
need_install=()
for c in sbatch slurmctld slurmd munged mungekey parallel; do
    command -v "$c" >/dev/null 2>&1 || need_install+=("$c")
done
if ((${#need_install[@]})); then
    log "missing ${need_install[*]}: installing slurm-wlm munge parallel"
    [[ $(id -u) == 0 ]] || die "need root to install slurm-wlm, munge and parallel (missing: ${need_install[*]})"
    export DEBIAN_FRONTEND=noninteractive
    pkgs=(slurm-wlm munge parallel)
    if ! timeout 600 apt-get install -y --no-install-recommends "${pkgs[@]}" >"$T/log/apt.log" 2>&1; then
        timeout 300 apt-get update >>"$T/log/apt.log" 2>&1 || true
        timeout 600 apt-get install -y --no-install-recommends "${pkgs[@]}" >>"$T/log/apt.log" 2>&1 ||
            { tail -20 "$T/log/apt.log"; die "apt-get install ${pkgs[*]} failed"; }
    fi
fi
[[ $(id -u) == 0 ]] || die "slurmd must run as root here (SlurmdUser=root): run as root"

# The binary under test, by absolute path (the job script runs with --export=NONE: no PATH).
# Not given: the debug binary that `cargo test --workspace` left, built here only if absent.
if [[ -z ${FDI_BIN:-} ]]; then
    FDI_BIN=${CARGO_TARGET_DIR:-target}/debug/fdi
    if [[ ! -x $FDI_BIN ]]; then
        log "building fdi (cargo build -p fdi) for $FDI_BIN"
        timeout 1800 cargo build -p fdi --quiet || die "cargo build -p fdi failed"
    fi
fi
[[ -x $FDI_BIN ]] || die "no fdi binary at $FDI_BIN (FDI_BIN)"
FDI=$(cd "$(dirname "$FDI_BIN")" && pwd)/$(basename "$FDI_BIN")
log "fdi: $FDI ($("$FDI" --version 2>/dev/null | head -1))"

# ---------------------------------------------------------------------------------------------
# 2. the one-node cluster

# wait_for SECONDS WHAT COMMAND...: polls COMMAND every 0.5 s until it succeeds.
wait_for() {
    local secs=$1 what=$2
    shift 2
    local end=$(($(date +%s) + secs))
    until "$@" >/dev/null 2>&1; do
        if (($(date +%s) >= end)); then
            fail "timed out after ${secs}s waiting for $what"
            return 1
        fi
        sleep 0.5
    done
}

free_port() {
    local p
    for _ in $(seq 1 50); do
        p=$((10000 + RANDOM % 20000)) # below the ephemeral range
        [[ -z $(ss -Hltn "sport = :$p" 2>/dev/null) ]] && { echo "$p"; return; }
    done
    echo 0
}

HOST=$(hostname -s)
mkdir -p "$T/spool/slurmd-$HOST"
CPORT=$(free_port)
DPORT=$(free_port)
while [[ $DPORT == "$CPORT" ]]; do DPORT=$(free_port); done
MEM_MB=$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)

mungekey --create --keyfile="$T/munge/munge.key" >/dev/null 2>&1 ||
    dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 status=none
chmod 600 "$T/munge/munge.key"
munged --foreground --force --key-file="$T/munge/munge.key" --socket="$T/munge/munge.sock" \
    --pid-file="$T/munge/munged.pid" --seed-file="$T/munge/munged.seed" \
    --log-file="$T/log/munged.log" >"$T/log/munged.out" 2>&1 &
DAEMONS+=("munged:$!")
wait_for 15 "munged's socket" test -S "$T/munge/munge.sock" || exit 1

cat >"$T/slurm.conf" <<EOF
# Written by tools/cluster-smoke.sh: a one-node cluster without systemd or cgroups.
ClusterName=fdismoke
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=$CPORT
SlurmdPort=$DPORT
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$T/munge/munge.sock
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool/slurmd-%n
SlurmctldPidFile=$T/run/slurmctld.pid
SlurmdPidFile=$T/run/slurmd.pid
SlurmctldLogFile=$T/log/slurmctld.log
SlurmdLogFile=$T/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
PlugStackConfig=$T/plugstack.conf
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SwitchType=switch/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MinJobAge=600
MailProg=/bin/true
SlurmdTimeout=60
InactiveLimit=0
KillWait=5
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=2 RealMemory=$MEM_MB State=UNKNOWN
PartitionName=smoke Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF
: >"$T/plugstack.conf"
export SLURM_CONF=$T/slurm.conf

slurmctld -D -i -f "$SLURM_CONF" >"$T/log/slurmctld.out" 2>&1 &
DAEMONS+=("slurmctld:$!")
wait_for 30 "slurmctld to answer" scontrol ping || exit 1
slurmd -D -f "$SLURM_CONF" -N "$HOST" >"$T/log/slurmd.out" 2>&1 &
DAEMONS+=("slurmd:$!")
node_idle() { [[ $(sinfo -h -n "$HOST" -o %T 2>/dev/null) == idle ]]; }
wait_for 60 "node $HOST to be idle in sinfo" node_idle || exit 1
log "one-node cluster up: $(sinfo -h -o '%P %D %T %c CPUs') (slurmctld :$CPORT, slurmd :$DPORT)"

# ---------------------------------------------------------------------------------------------
# 3. the guide's text
extract() { # extract TAG: the fenced block that follows `<!-- cluster-smoke: TAG -->`
    awk -v tag="<!-- cluster-smoke: $1 -->" '
        $0 == tag { found = 1; next }
        found == 1 && /^```/ { found = 2; next }
        found == 1 && NF { exit }
        found == 2 && /^```/ { exit }
        found == 2 { print }' "$GUIDE"
}
# substitute FILE KEY VALUE: replaces the one line `KEY=…` (keeping a trailing comment).
substitute() {
    local file=$1 key=$2 value=$3 n
    n=$(grep -c "^$key=" "$file" || true)
    [[ $n == 1 ]] || die "$(basename "$file"): expected one line '$key=…' in the guide's block, found $n"
    sed -i -E "s|^$key=[^ ]*|$key=$value|" "$file"
}

JOB=$T/job.sh.guide
RECIPE=$T/parallel.sh.guide
extract slurm-job >"$JOB"
extract parallel >"$RECIPE"
[[ -s $JOB ]] || die "docs/cluster.md has no block after <!-- cluster-smoke: slurm-job -->"
[[ -s $RECIPE ]] || die "docs/cluster.md has no block after <!-- cluster-smoke: parallel -->"
grep -q '^#SBATCH --export=NONE' "$JOB" || die "the guide's job script lost '#SBATCH --export=NONE'"
seed_of() { grep -o -- '--seed [0-9]*' "$1" | awk '{print $2}' | sort -u; }
SEED=$(seed_of "$JOB")
[[ -n $SEED && $SEED != *$'\n'* ]] || die "the guide's job script has no single --seed"
[[ $(seed_of "$RECIPE") == "$SEED" ]] || die "the guide's two recipes use different seeds"

cp "$JOB" "$T/job.sh"
substitute "$T/job.sh" FDI "$FDI"
substitute "$T/job.sh" RUNS "$SMOKE_RUNS"
substitute "$T/job.sh" N 4
cp "$RECIPE" "$T/parallel.sh"
substitute "$T/parallel.sh" FDI "$FDI"
substitute "$T/parallel.sh" RUNS "$SMOKE_RUNS"
substitute "$T/parallel.sh" HOSTS "2/:"
log "guide's blocks extracted; changed lines:"
diff "$JOB" "$T/job.sh" | grep '^>' | sed 's/^/    job.sh      /' || true
diff "$RECIPE" "$T/parallel.sh" | grep '^>' | sed 's/^/    parallel.sh /' || true

# A short variant of the default scenario: 0.4 s at T = 0.1 ms with the fault at 0.25 s, per-run
# calibration on 8 runs, and a sweep of two points (so sweep.csv and the per-point calibration are
# merged too). `[fault]` in the file replaces the default events, hence R and L0 again.
cat >"$T/study.toml" <<'EOF2'
[run]
duration = 0.4
[fault]
onset = 0.25
[fault.R]
factor = 1.9
[fault.L0]
factor = 1.9
[tests]
reference_start = 0.05
reference_end = 0.15
horizon = 0.1
calibration_runs = 8
calibration_target = "per_run"
calibration_rate = 0.2
[report]
estimate_window = 0.05
[sweep]
key = "fault.L0.factor"
values = [1.02, 1.9]
EOF2

# The unsharded run of the same study: what every merge must reproduce byte for byte.
"$FDI" montecarlo "$T/study.toml" --runs "$SMOKE_RUNS" --seed "$SEED" --quiet --out "$T/reference" ||
    die "the unsharded reference run failed"
log "unsharded reference: $(ls -A "$T/reference" | tr '\n' ' ')"

# same_as_reference DIR WHAT: the same file names and every file byte for byte.
same_as_reference() {
    local dir=$1 what=$2 ok=1 f
    if [[ $(cd "$T/reference" && ls -A | sort) != $(cd "$dir" && ls -A | sort) ]]; then
        fail "$what: files differ from the unsharded run: $(cd "$dir" && ls -A | tr '\n' ' ')"
        return 1
    fi
    for f in $(cd "$T/reference" && ls -A); do
        cmp "$T/reference/$f" "$dir/$f" || { fail "$what: $f differs from the unsharded run"; ok=0; }
    done
    ((ok)) && log "$what: every file ($(ls -A "$dir" | wc -l)) identical to the unsharded run"
    ((ok))
}

# merge_refuses_missing DIR WHAT N: delete shard 2 (of N) and check that fdi merge exits 2 naming it.
merge_refuses_missing() {
    local dir=$1 what=$2 n=$3 rc=0
    rm -rf "$dir/shards/mc-2"
    (cd "$dir" && "$FDI" merge shards/mc-* --out "$T/missing-$what") >"$T/missing-$what.log" 2>&1 || rc=$?
    if [[ $rc != 2 ]]; then
        fail "$what: merge without shard 2 exited $rc, expected 2: $(cat "$T/missing-$what.log")"
    elif ! grep -q "shard 2 of $n .*is missing" "$T/missing-$what.log"; then
        fail "$what: merge without shard 2 did not name it: $(cat "$T/missing-$what.log")"
    else
        log "$what: merge without shard 2 refused (exit 2): $(tr '\n' ' ' <"$T/missing-$what.log")"
    fi
}

# ---------------------------------------------------------------------------------------------
# 4. Slurm
job_field() { scontrol show job "$1" -o 2>/dev/null | tr ' ' '\n' | sed -n "s/^$2=//p"; }
terminal() { # all tasks of job $1 finished
    local states
    states=$(scontrol show job "$1" -o 2>/dev/null | grep -o 'JobState=[A-Z_]*' | sort -u) || return 1
    [[ -n $states ]] && ! grep -qE 'PENDING|RUNNING|CONFIGURING|COMPLETING|SUSPENDED' <<<"$states"
}
not_completed() { # the tasks of job $1 that did not end COMPLETED, as "index:STATE ..."
    scontrol show job "$1" -o 2>/dev/null | grep -v 'JobState=COMPLETED' |
        sed -n 's/.*ArrayTaskId=\([0-9]*\).*JobState=\([A-Z_]*\).*/\1:\2/p' | sort -n | tr '\n' ' '
}
submit() { # submit VAR DIR SBATCH-ARGS...: sbatch in DIR, the job id into VAR
    local var=$1 dir=$2 out
    shift 2
    out=$(cd "$dir" && sbatch --parsable "$@") || die "sbatch $* failed"
    out=${out%%;*}
    JOBS+=("$out")
    printf -v "$var" %s "$out"
}
merge_job() { # merge_job VAR DIR DEPENDENCY: the guide's dependent merge job
    submit "$1" "$2" --dependency="afterok:$3" --export=NONE --job-name=fdi-merge \
        --wrap "$FDI merge shards/mc-* --out results/mc"
}
ARRAY_OPTS=(--array=0-3 --cpus-per-task=1 --mem="$SMOKE_MEM" --time=00:10:00)

slurm_run() {
    local W=$T/work-slurm
    mkdir -p "$W"
    cp "$T/study.toml" "$T/job.sh" "$W/"
    local jid mjid
    submit jid "$W" "${ARRAY_OPTS[@]}" job.sh
    merge_job mjid "$W" "$jid"
    log "slurm: array job $jid (4 tasks), merge job $mjid (afterok:$jid)"
    wait_for 300 "array job $jid to finish" terminal "$jid" || return 1
    local bad
    bad=$(not_completed "$jid")
    if [[ -n $bad ]]; then
        fail "slurm: tasks of array job $jid did not complete: $bad; $(tail -q -n 3 "$W"/slurm-"$jid"_*.out 2>/dev/null | tr '\n' ' ')"
        return 1
    fi
    wait_for 120 "merge job $mjid to finish" terminal "$mjid" || return 1
    local st
    st=$(job_field "$mjid" JobState)
    [[ $st == COMPLETED ]] || { fail "slurm: merge job $mjid ended $st"; return 1; }
    same_as_reference "$W/results/mc" "slurm" || return 1
    merge_refuses_missing "$W" slurm 4
}

slurm_failure_path() {
    local W=$T/work-slurm-fail
    mkdir -p "$W/shards/mc-2"
    cp "$T/study.toml" "$T/job.sh" "$W/"
    # Task 2 fails: its output folder is a non-empty folder that fdi did not write.
    echo "not an fdi output" >"$W/shards/mc-2/notes.txt"
    local jid mjid
    submit jid "$W" "${ARRAY_OPTS[@]}" job.sh
    merge_job mjid "$W" "$jid"
    log "slurm failure path: array job $jid with task 2 failing, merge job $mjid"
    wait_for 300 "array job $jid to finish" terminal "$jid" || return 1
    local failed
    failed=$(not_completed "$jid")
    [[ $failed == "2:FAILED " ]] || { fail "slurm failure path: tasks not completed '$failed', expected '2:FAILED'"; return 1; }
    never() { [[ $(job_field "$mjid" Reason) == DependencyNeverSatisfied ]]; }
    wait_for 60 "merge job $mjid to show DependencyNeverSatisfied (it is $(job_field "$mjid" JobState)/$(job_field "$mjid" Reason))" never ||
        return 1
    log "slurm failure path: task 2 FAILED, merge job $mjid PENDING ($(job_field "$mjid" Reason))"
    scancel "$mjid"
    rm -r "$W/shards/mc-2"
    local jid2 mjid2
    submit jid2 "$W" --array=2 --cpus-per-task=1 --mem="$SMOKE_MEM" --time=00:10:00 job.sh
    merge_job mjid2 "$W" "$jid2"
    log "slurm failure path: re-submitted --array=2 as job $jid2, merge job $mjid2"
    wait_for 300 "job $jid2 to finish" terminal "$jid2" || return 1
    [[ -z $(not_completed "$jid2") ]] || { fail "slurm failure path: re-submitted task 2 ended $(not_completed "$jid2")"; return 1; }
    wait_for 120 "merge job $mjid2 to finish" terminal "$mjid2" || return 1
    local st
    st=$(job_field "$mjid2" JobState)
    [[ $st == COMPLETED ]] || { fail "slurm failure path: merge job $mjid2 ended $st"; return 1; }
    same_as_reference "$W/results/mc" "slurm after re-submitting task 2"
}

# Why the guide insists on an absolute path: under --export=NONE a bare `fdi` is not found, even
# with fdi's directory on the submitting shell's PATH.
path_control() {
    local W=$T/work-path jid st
    mkdir -p "$W"
    PATH="$(dirname "$FDI"):$PATH" submit jid "$W" --export=NONE --job-name=fdi-path --wrap 'fdi --version'
    wait_for 60 "job $jid to finish" terminal "$jid" || return 1
    st=$(job_field "$jid" JobState)
    if [[ $st == COMPLETED ]]; then
        fail "a bare 'fdi' ran under --export=NONE: this test cannot show that the absolute path matters"
    else
        log "control: a bare 'fdi' under --export=NONE ends $st: $(cat "$W"/slurm-"$jid".out 2>/dev/null | tr '\n' ' ')"
    fi
}

path_control || true
slurm_run || true
slurm_failure_path || true

# ---------------------------------------------------------------------------------------------
# 5. GNU parallel, this machine only (`:`)
parallel_run() {
    local W=$T/work-parallel rc=0
    mkdir -p "$W"
    cp "$T/study.toml" "$T/parallel.sh" "$W/"
    (cd "$W" && timeout 300 bash -euo pipefail parallel.sh) >"$T/log/parallel.log" 2>&1 || rc=$?
    if [[ $rc != 0 ]]; then
        fail "parallel: the guide's recipe exited $rc: $(tail -5 "$T/log/parallel.log")"
        return 1
    fi
    log "parallel: recipe finished, $(ls "$W/shards" | wc -l) shards"
    same_as_reference "$W/results/mc" parallel || return 1
    merge_refuses_missing "$W" parallel "$(sed -n 's/^N=\([0-9]*\).*/\1/p' "$W/parallel.sh")"
}
parallel_run || true

((${#FAILURES[@]} == 0))
