#!/usr/bin/env bash
# End-to-end test of scripts/slurm/render-array.sbatch on a real single-node Slurm cluster:
# installs slurm-wlm and munge (Debian packages) when missing, starts munged, slurmctld and
# slurmd configured for this host only (in a scratch directory, on ports 16817/16818), submits
# the short sequence scripts/slurm/test-scene.toml as a 4-task job array, and checks that every
# frame exists exactly once, that the shards' manifests split the frames with no overlap, and
# that every frame's pixels are bit-identical to a local render (`volbatch pixel-hash`);
# then renders 3 frames split into as many bricks (split-frame.sbatch) and composites them in
# a job that depends on the array (composite.sbatch), within 1e-4 of the local frames.
# Exit 0 on success, non-zero on failure. Everything it starts is stopped on exit.
#
#   VOLBATCH       the binary to test (default: cargo build --release, then target/release)
#   SLURM_TASKS    array size (default 4)
#   VOLBATCH_SLURM_SIMULATE=1   skip the daemons: run the array script once per task with
#                  the SLURM_* variables set by hand (for machines where Slurm cannot run)
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
tasks="${SLURM_TASKS:-4}"
simulate="${VOLBATCH_SLURM_SIMULATE:-0}"
scratch="$(mktemp -d /tmp/volbatch-slurm.XXXXXX)"
chmod 755 "$scratch"
say() { echo "slurm-test: $*"; }
fail() { say "FAIL: $*"; exit 1; }

cleanup() {
  set +e
  if [[ -n "${SLURM_CONF:-}" && -f "${SLURM_CONF:-}" ]]; then
    scancel --quiet --user=root >/dev/null 2>&1
  fi
  local daemons=() pidfile p i
  for pidfile in "$scratch/slurmd.pid" "$scratch/slurmctld.pid" "$scratch/munge/munged.pid"; do
    [[ -f "$pidfile" ]] && daemons+=("$(cat "$pidfile")")
  done
  for p in "${daemons[@]}"; do
    kill "$p" 2>/dev/null
    # Wait for it to exit (daemons are not our children: poll), then insist.
    for i in $(seq 1 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$p" 2>/dev/null
  done
  rm -rf "$scratch"
}
trap cleanup EXIT

# -- the binary
if [[ -z "${VOLBATCH:-}" ]]; then
  say "building volbatch (release)"
  (cd "$repo" && cargo build --release --quiet)
  VOLBATCH="${CARGO_TARGET_DIR:-$repo/target}/release/volbatch"
fi
[[ -x "$VOLBATCH" ]] || fail "no volbatch binary at $VOLBATCH"
export VOLBATCH
cp "$repo/scripts/slurm/test-scene.toml" "$scratch/scene.toml"
nframes=10

# -- the cluster
start_cluster() {
  if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    say "installing slurm-wlm and munge"
    if [[ $(id -u) -ne 0 ]]; then say "not root: cannot apt-get install"; return 1; fi
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null && apt-get install -y -qq --no-install-recommends slurm-wlm munge >/dev/null || return 1
  fi
  local host cpus mem
  host="$(hostname -s)"
  cpus="$(nproc)"
  mem="$(awk '/MemTotal/ {print int($2 / 1024 / 2)}' /proc/meminfo)"

  # munge: a private key, socket and pid file in the scratch directory, run as user munge.
  mkdir -p "$scratch/munge"
  dd if=/dev/urandom of="$scratch/munge/munge.key" bs=1024 count=1 status=none
  chown -R munge:munge "$scratch/munge"
  chmod 711 "$scratch/munge"
  chmod 400 "$scratch/munge/munge.key"
  local sock="$scratch/munge/munge.socket"
  runuser -u munge -- munged --key-file="$scratch/munge/munge.key" --socket="$sock" \
    --pid-file="$scratch/munge/munged.pid" --log-file="$scratch/munge/munged.log" \
    --seed-file="$scratch/munge/seed" || { say "munged did not start"; return 1; }
  munge -n -S "$sock" | unmunge -S "$sock" >/dev/null || { say "munge round trip failed"; return 1; }

  mkdir -p "$scratch/state" "$scratch/spool"
  cat > "$scratch/slurm.conf" <<CONF
ClusterName=volbatchtest
SlurmctldHost=$host
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$sock
CredType=cred/munge
StateSaveLocation=$scratch/state
SlurmdSpoolDir=$scratch/spool
SlurmctldPidFile=$scratch/slurmctld.pid
SlurmdPidFile=$scratch/slurmd.pid
SlurmctldLogFile=$scratch/slurmctld.log
SlurmdLogFile=$scratch/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
MpiDefault=none
ReturnToService=2
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
SlurmdTimeout=60
InactiveLimit=0
MinJobAge=300
DependencyParameters=kill_invalid_depend
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
  export SLURM_CONF="$scratch/slurm.conf"
  slurmctld -f "$SLURM_CONF" || { say "slurmctld did not start:"; tail -5 "$scratch/slurmctld.log" 2>/dev/null; return 1; }
  slurmd -f "$SLURM_CONF" || { say "slurmd did not start:"; tail -5 "$scratch/slurmd.log" 2>/dev/null; return 1; }
  local i
  for i in $(seq 1 60); do
    if sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
      say "cluster up: $(sinfo -h -o '%N %c CPUs %T')"
      return 0
    fi
    sleep 1
  done
  say "the node did not come up: $(sinfo -h -o '%N %T' 2>&1)"
  tail -5 "$scratch/slurmctld.log" "$scratch/slurmd.log" 2>/dev/null
  return 1
}

farm="$scratch/farm/f.####.exr"
if [[ "$simulate" == 1 ]]; then
  say "simulating the job array (VOLBATCH_SLURM_SIMULATE=1): SLURM_* set by hand"
  for ((i = 0; i < tasks; i++)); do
    SLURM_ARRAY_JOB_ID=1 SLURM_ARRAY_TASK_ID=$i SLURM_ARRAY_TASK_MIN=0 \
      SLURM_ARRAY_TASK_MAX=$((tasks - 1)) SLURM_ARRAY_TASK_COUNT=$tasks SLURM_CPUS_PER_TASK=1 \
      "$repo/scripts/slurm/render-array.sbatch" "$scratch/scene.toml" --output "$farm" \
      > "$scratch/task-$i.log" 2>&1 || { cat "$scratch/task-$i.log"; fail "task $i failed"; }
  done
else
  start_cluster || fail "could not start a single-node Slurm cluster (see above); VOLBATCH_SLURM_SIMULATE=1 tests the script without it"
  say "submitting a $tasks-task array"
  cd "$scratch"
  if ! sbatch --wait --quiet --array=0-$((tasks - 1)) --cpus-per-task=1 \
      --output="$scratch/task-%a.log" \
      "$repo/scripts/slurm/render-array.sbatch" "$scratch/scene.toml" --output "$farm"; then
    for f in "$scratch"/task-*.log; do echo "== $f"; cat "$f"; done
    fail "the job array failed"
  fi
  cd "$repo"
  say "array finished: $(ls "$scratch"/task-*.log | wc -l) task logs"
fi
ls "$scratch"/task-*.log >/dev/null 2>&1 || fail "no task logs"
for ((i = 0; i < tasks; i++)); do
  grep -q '"event":"summary"' "$scratch/task-$i.log" || { cat "$scratch/task-$i.log"; fail "task $i wrote no summary"; }
done

# -- checks
say "rendering locally"
"$VOLBATCH" render "$scratch/scene.toml" --output "$scratch/local/f.####.exr" --progress none

frames=$(cd "$scratch/farm" && ls f.*.exr | sort)
count=$(echo "$frames" | wc -l)
[[ $count -eq $nframes ]] || fail "expected $nframes frames, found $count: $frames"
[[ -z "$(cd "$scratch/farm" && ls | grep -v -E '^f\.[0-9]{4}\.exr$|^f\.manifest\.shard-[0-9]+-of-[0-9]+\.json$')" ]] \
  || fail "unexpected files in the output: $(ls "$scratch/farm")"
# Every frame in exactly one shard manifest.
listed=$(cat "$scratch"/farm/f.manifest.shard-*-of-"$tasks".json \
  | grep -o '"file": *"[^"]*"' | sed 's/.*"\([^"]*\)"$/\1/' | xargs -n1 basename | sort)
[[ "$listed" == "$frames" ]] || fail "shard manifests do not list each frame once: $listed"
[[ -z "$(echo "$listed" | uniq -d)" ]] || fail "a frame is in two shards"
mismatch=0
for f in $frames; do
  a=$("$VOLBATCH" pixel-hash "$scratch/farm/$f" | cut -d' ' -f1)
  b=$("$VOLBATCH" pixel-hash "$scratch/local/$f" | cut -d' ' -f1)
  if [[ "$a" != "$b" ]]; then say "$f differs from the local render"; mismatch=1; fi
done
[[ $mismatch -eq 0 ]] || fail "farm frames differ from the local render"
say "frame array OK: $count frames from $tasks tasks, each once, bit-identical to a local render"

# -- one frame split across the array's tasks (split-frame.sbatch, then composite.sbatch)
split="$scratch/split/f.####.exr"
split_flags=(--frames 0-2 --output "$split")
if [[ "$simulate" == 1 ]]; then
  for ((i = 0; i < tasks; i++)); do
    SLURM_ARRAY_JOB_ID=2 SLURM_ARRAY_TASK_ID=$i SLURM_ARRAY_TASK_MIN=0 \
      SLURM_ARRAY_TASK_MAX=$((tasks - 1)) SLURM_ARRAY_TASK_COUNT=$tasks SLURM_CPUS_PER_TASK=1 \
      "$repo/scripts/slurm/split-frame.sbatch" "$tasks" "$scratch/scene.toml" "${split_flags[@]}" \
      > "$scratch/brick-$i.log" 2>&1 || { cat "$scratch/brick-$i.log"; fail "brick task $i failed"; }
  done
  "$repo/scripts/slurm/composite.sbatch" "$tasks" "$scratch/scene.toml" "${split_flags[@]}" \
    > "$scratch/composite.log" 2>&1 || { cat "$scratch/composite.log"; fail "compositing failed"; }
else
  say "submitting a $tasks-brick split frame and its compositing job"
  cd "$scratch"
  array=$(sbatch --parsable --array=0-$((tasks - 1)) --cpus-per-task=1 \
    --output="$scratch/brick-%a.log" \
    "$repo/scripts/slurm/split-frame.sbatch" "$tasks" "$scratch/scene.toml" "${split_flags[@]}")
  # The compositing job waits for every brick (afterok); a failed brick cancels it
  # (kill_invalid_depend), so --wait returns either way.
  if ! timeout 600 sbatch --wait --quiet --dependency=afterok:"${array%%;*}" --cpus-per-task=1 \
      --output="$scratch/composite.log" \
      "$repo/scripts/slurm/composite.sbatch" "$tasks" "$scratch/scene.toml" "${split_flags[@]}"; then
    for f in "$scratch"/brick-*.log "$scratch"/composite.log; do [[ -f "$f" ]] && { echo "== $f"; cat "$f"; }; done
    fail "the split frame failed"
  fi
  cd "$repo"
fi
grep -q "composited 3 frame(s) of $tasks bricks" "$scratch/composite.log" || { cat "$scratch/composite.log"; fail "the compositing job did not composite 3 frames"; }
parts=$(cd "$scratch/split" && ls f.*.brick-*-of-"$tasks".exr | wc -l)
[[ $parts -eq $((3 * tasks)) ]] || fail "expected $((3 * tasks)) parts, found $parts"
for f in f.0000.exr f.0001.exr f.0002.exr; do
  # Within the scene's early termination (1e-4: a part cannot stop at the opacity in front
  # of its brick), docs/farm.md.
  "$VOLBATCH" diff "$scratch/split/$f" "$scratch/local/$f" --fail 1e-4 >/dev/null \
    || fail "split frame $f differs from the local render by more than 1e-4: $("$VOLBATCH" diff "$scratch/split/$f" "$scratch/local/$f" 2>&1 | tail -3)"
done
mode=$([[ "$simulate" == 1 ]] && echo "simulated array" || echo "real Slurm")
say "OK ($mode): $count frames from $tasks tasks bit-identical to a local render; 3 frames split into $tasks bricks and composited within 1e-4 of it"
echo "2 passed, 0 failed"
