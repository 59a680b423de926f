#!/usr/bin/env bash
# test-slurm: runs deploy/slurm/generate.sbatch on a real one-node Slurm and checks that the shards, merged by
# copying, equal one unsharded run byte for byte (issue 14); then runs deploy/slurm/train.sbatch as a 2-rank
# data-parallel step on the same node (skipped when yk6d was built without Gloo).
#   scripts/test-slurm.sh [--install]      (--install: apt-get install slurm-wlm munge when missing)
# Starts munged, slurmctld and slurmd on this machine, configured in a temporary folder (nothing under /etc is
# touched; fresh ports), submits a 4-task array, compares, runs `yk6d check-labels` on the merged dataset and
# stops everything, also on failure or Ctrl-C. Needs root (slurmd launches the tasks) and Debian's slurm-wlm
# and munge. Environment: YK6D (default build/app/yk6d), COUNT (images, default 40), TIMEOUT (seconds, 600).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
say() { echo "test-slurm: $*" >&2; }
fail() { say "FAIL: $*"; exit 1; }

if [[ ${1:-} == --install ]]; then
  missing=()
  for p in slurm-wlm munge; do dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p"); done
  if ((${#missing[@]})); then
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
elif [[ -n ${1:-} ]]; then
  say "unknown option '$1' (use --install)"; exit 2
fi
for c in munged slurmctld slurmd sbatch sinfo squeue scancel scontrol ss; do
  command -v "$c" >/dev/null || { say "needs '$c': apt-get install slurm-wlm munge (or run with --install)"; exit 2; }
done
[[ $(id -u) -eq 0 ]] || { say "needs root: slurmd launches the job's tasks"; exit 2; }
yk6d=$(realpath "${YK6D:-build/app/yk6d}")
[[ -x $yk6d ]] || { say "no yk6d binary at $yk6d (build first, or set YK6D)"; exit 2; }
count=${COUNT:-40}
timeout_s=${TIMEOUT:-600}

tmp=$(mktemp -d /tmp/yk6d-slurm.XXXXXX)
chmod 700 "$tmp"
pids=()
cleanup() {
  set +e
  if [[ -f $tmp/slurm.conf ]]; then
    # scancel only asks; stopping slurmd would leave running steps (slurmstepd and yk6d) behind, so wait for
    # the queue to empty, then kill whatever slurmd still lists.
    export SLURM_CONF=$tmp/slurm.conf
    scancel --quiet --user="$(id -un)" 2>/dev/null
    for _ in $(seq 30); do [[ -z $(squeue -h 2>/dev/null) ]] && break; sleep 1; done
    for j in $(squeue -h -o %A 2>/dev/null); do
      scontrol listpids "$j" 2>/dev/null | awk 'NR > 1 { print $1 }' | xargs -r kill -9 2>/dev/null
    done
  fi
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done
  [[ -f $tmp/munged.pid ]] && kill "$(cat "$tmp/munged.pid")" 2>/dev/null
  sleep 1
  for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null; done
  if [[ ${KEEP:-0} == 1 ]]; then say "kept $tmp"; else rm -rf "$tmp"; fi
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# Two free TCP ports for slurmctld and slurmd.
free_port() {
  local p
  for _ in $(seq 200); do
    p=$((20000 + RANDOM % 20000))
    ss -Hltn "sport = :$p" | grep -q . || { echo "$p"; return; }
  done
  fail "no free port"
}
ctld_port=$(free_port)
slurmd_port=$(free_port)
[[ $slurmd_port != "$ctld_port" ]] || slurmd_port=$((ctld_port + 1))

# munge: a fresh key, its own socket.
dd if=/dev/urandom of="$tmp/munge.key" bs=1024 count=1 status=none
chmod 400 "$tmp/munge.key"
munged --force --key-file="$tmp/munge.key" --socket="$tmp/munge.sock" --pid-file="$tmp/munged.pid" \
  --log-file="$tmp/munged.log" --seed-file="$tmp/munged.seed" || fail "munged did not start ($(tail -1 "$tmp/munged.log" 2>/dev/null))"

node=$(hostname -s)
cpus=$(nproc)
mkdir -p "$tmp/state" "$tmp/spool"
cat > "$tmp/slurm.conf" <<CONF
ClusterName=yk6dtest
SlurmctldHost=$node
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$tmp/munge.sock
CredType=cred/munge
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool/%n
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/slurmctld.log
SlurmdLogFile=$tmp/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
NodeName=$node CPUs=$cpus State=UNKNOWN
PartitionName=test Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$tmp/slurm.conf
slurmctld -D -c -i -f "$SLURM_CONF" > "$tmp/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" -N "$node" > "$tmp/slurmd.out" 2>&1 &
pids+=($!)
for _ in $(seq 60); do
  state=$(sinfo -h -N -o %T 2>/dev/null | head -1 || true)
  [[ $state == idle* ]] && break
  sleep 1
done
[[ ${state:-} == idle* ]] || fail "the node did not come up (state '${state:-none}'; $(tail -1 "$tmp/slurmctld.log" 2>/dev/null))"
say "Slurm up: node $node, $cpus CPUs, ports $ctld_port/$slurmd_port"

# The same small dataset two ways: a 4-task array with one folder per task, and one run.
args=(width=160 height=120 fx=150 fy=150 cx=80 cy=60 images_per_scene=5 threads=1)
seed=11
start=$SECONDS
timeout "$timeout_s" sbatch --wait --quiet --array=0-3 --cpus-per-task=1 --chdir="$tmp" --output="$tmp/gen-%A_%a.log" \
  --export=ALL,YK6D="$yk6d" "$root/deploy/slurm/generate.sbatch" "$tmp/shard_%a" "$count" "$seed" "" "${args[@]}" ||
  fail "the array failed: $(tail -n 2 "$tmp"/gen-*.log 2>/dev/null | tr '\n' ' ')"
say "array of 4 done in $((SECONDS - start)) s"
"$yk6d" generate --out "$tmp/whole" --count "$count" --seed "$seed" "${args[@]}" > "$tmp/whole.log" 2>&1 ||
  fail "the unsharded run failed: $(tail -1 "$tmp/whole.log")"

mkdir "$tmp/merged"
scenes=0
for i in 0 1 2 3; do
  [[ -d $tmp/shard_$i ]] || fail "task $i wrote nothing ($tmp/shard_$i)"
  # Task i holds only the scenes k with k % 4 == i (scene folders are SPLIT/NNNNNN).
  for d in "$tmp/shard_$i"/*/[0-9][0-9][0-9][0-9][0-9][0-9]; do
    [[ -d $d ]] || continue  # a task with no scene (count < 4 scenes)
    k=$((10#$(basename "$d")))
    ((k % 4 == i)) || fail "task $i wrote scene $k, which belongs to shard $((k % 4))"
    scenes=$((scenes + 1))
  done
  cp -r "$tmp/shard_$i/." "$tmp/merged/"
done
((scenes == (count + 4) / 5)) || fail "the tasks wrote $scenes scenes, expected $(((count + 4) / 5))"
diff -r "$tmp/whole" "$tmp/merged" > "$tmp/diff.txt" || fail "merged shards differ from the unsharded run: $(head -3 "$tmp/diff.txt" | tr '\n' ' ')"
files=$(find "$tmp/merged" -type f | wc -l)
"$yk6d" check-labels "$tmp/merged" > "$tmp/check.log" 2>&1 || fail "check-labels on the merged dataset: $(tail -1 "$tmp/check.log")"
say "OK: 4 Slurm array tasks ($scenes scenes, each in its shard), merged by copying, equal one run byte for byte ($count images, $files files); check-labels passed"

# deploy/slurm/train.sbatch as a 2-task step on this one node (its #SBATCH lines ask for 2 nodes x 1 task):
# srun starts two ranks that meet over Gloo at the job's first node; rank 0 alone writes the run.
if ! "$yk6d" --version | grep -q "data-parallel: gloo"; then
  say "skipped train.sbatch: this yk6d was built without ProcessGroupGloo (libgloo-dev)"
  exit 0
fi
train_args=(imgsz=128 val_images=0 workers=1 warmup_epochs=0 epochs=1 epoch_images=8 batch=2 gen.width=160 gen.height=120
            gen.fx=143.1 gen.fy=143.4 gen.cx=80.1 gen.cy=60.0 gen.d_min=0.3 gen.d_max=0.5 gen.distractors_per_image=0
            gen.renderers=1 project="$tmp/runs" name=slurm)
start=$SECONDS
MASTER_PORT=$(free_port) timeout "$timeout_s" sbatch --wait --quiet --nodes=1 --ntasks-per-node=2 --cpus-per-task=1 --chdir="$tmp" \
  --output="$tmp/train-%j.log" --export=ALL,YK6D="$yk6d" "$root/deploy/slurm/train.sbatch" "${train_args[@]}" ||
  fail "train.sbatch failed: $(tail -n 3 "$tmp"/train-*.log 2>/dev/null | tr '\n' ' ')"
log=$(cat "$tmp"/train-*.log)
grep -q "batch 2 per rank x 2 ranks = 4 (data-parallel, Slurm step" <<<"$log" || fail "train.sbatch: no 2-rank srun line in its log: $(head -c 600 <<<"$log")"
[[ -f $tmp/runs/slurm/weights/last.pt && -f $tmp/runs/slurm/results.csv ]] || fail "train.sbatch: rank 0 wrote no run ($tmp/runs/slurm)"
runs=$(find "$tmp/runs" -mindepth 1 -maxdepth 1 | wc -l)
((runs == 1)) || fail "train.sbatch: $runs run folders, expected rank 0's one"
say "OK: train.sbatch ran 2 ranks under srun in $((SECONDS - start)) s (batch 2 per rank x 2 = 4); rank 0 wrote the one run folder"
