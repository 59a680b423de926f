#!/usr/bin/env bash
# Data-parallel training on bad input and lost ranks: each case ends with a clear error and a non-zero exit,
# never a hang. Usage: cli_launch_test.sh /path/to/yk6d
set -u
YK6D=${1:?usage: cli_launch_test.sh /path/to/yk6d}
TMP=$(mktemp -d "${TMPDIR:-/tmp}/yk6d_cli_launch.XXXXXX")
pids=()
trap 'for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null; done; rm -rf "$TMP"' EXIT
failures=0
checks=0
fail() { echo "FAIL: $*" >&2; failures=$((failures + 1)); }

small=(imgsz=128 val_images=0 calib_images=8 workers=1 warmup_epochs=0 threads=1 gen.width=160 gen.height=120 gen.fx=143.1 gen.fy=143.4
       gen.cx=80.1 gen.cy=60.0 gen.d_min=0.3 gen.d_max=0.5 gen.distractors_per_image=0 gen.renderers=1 project="$TMP/runs" exist_ok=true)
port() { echo $((20000 + RANDOM % 40000)); }

# expect_error NAME PATTERN CMD...: exit code 2 and a last stderr line "error: ..." matching PATTERN.
expect_error() {
  local name=$1 pattern=$2
  shift 2
  checks=$((checks + 1))
  "$@" >"$TMP/out" 2>"$TMP/err"
  local rc=$?
  local last
  last=$(grep '^error: ' "$TMP/err" | tail -1)
  if [[ $rc -ne 2 ]]; then fail "$name: exit code $rc, expected 2 ($(tail -1 "$TMP/err"))"
  elif ! grep -Eq "$pattern" <<<"$last"; then fail "$name: expected an error matching '$pattern', got: $(tail -2 "$TMP/err")"
  fi
}

expect_error "WORLD_SIZE without MASTER_ADDR" "WORLD_SIZE=2 but MASTER_ADDR is not set" \
  env WORLD_SIZE=2 RANK=0 "$YK6D" train "${small[@]}" epochs=1 epoch_images=4 batch=2 name=nomaster
expect_error "rank past the world" "RANK='5' is not a whole number in 0..1" \
  env WORLD_SIZE=2 RANK=5 MASTER_ADDR=127.0.0.1 "$YK6D" train "${small[@]}" epochs=1 epoch_images=4 batch=2 name=badrank
expect_error "launch of another command" "only 'train' runs data-parallel" "$YK6D" launch --nproc 2 -- eval --results x.csv

# An address nobody answers on: the rendezvous gives up after dist_timeout, naming it.
checks=$((checks + 1))
start=$(date +%s)
env WORLD_SIZE=2 RANK=1 MASTER_ADDR=127.0.0.1 MASTER_PORT="$(port)" "$YK6D" train "${small[@]}" epochs=1 epoch_images=4 batch=2 name=nobody \
  dist_timeout=3 >"$TMP/out" 2>"$TMP/err"
rc=$?
took=$(( $(date +%s) - start ))
if ! "$YK6D" --version | grep -q "data-parallel: gloo"; then
  # --version must say what a run finds: without Gloo a 2-rank run refuses at once.
  grep -q "built without ProcessGroupGloo" "$TMP/err" || fail "--version says no Gloo, but a 2-rank run did not refuse: $(tail -1 "$TMP/err")"
  ((failures)) && exit 1
  echo "cli_launch_test: $checks checks passed; the rest skipped: $(tail -1 "$TMP/err")"
  exit 77
fi
if [[ $rc -ne 2 ]] || ! grep -q "no rendezvous at 127.0.0.1:[0-9]* within 3 s" "$TMP/err" || (( took > 60 )); then
  fail "unreachable MASTER_ADDR: exit $rc after ${took}s: $(tail -1 "$TMP/err")"
fi

# Ranks started with different configs: both refuse, naming the rank that differs.
checks=$((checks + 1))
p=$(port)
env WORLD_SIZE=2 RANK=0 MASTER_ADDR=127.0.0.1 MASTER_PORT="$p" "$YK6D" train "${small[@]}" epochs=1 epoch_images=4 batch=2 name=cfg lr0=0.001 \
  dist_timeout=60 >"$TMP/out0" 2>"$TMP/err0" &
r0=$!
pids+=("$r0")
env WORLD_SIZE=2 RANK=1 MASTER_ADDR=127.0.0.1 MASTER_PORT="$p" "$YK6D" train "${small[@]}" epochs=1 epoch_images=4 batch=2 name=cfg lr0=0.002 \
  dist_timeout=60 >"$TMP/out1" 2>"$TMP/err1"
rc1=$?
wait "$r0"
rc0=$?
if [[ $rc0 -ne 2 || $rc1 -ne 2 ]] || ! grep -q "rank(s) 1 were started with a different training config than rank 0" "$TMP/err0" "$TMP/err1"; then
  fail "different configs: exit $rc0 / $rc1: $(tail -1 "$TMP/err0") | $(tail -1 "$TMP/err1")"
fi

# A rank killed mid-run: the survivor stops at its next collective with an error naming the lost rank, and
# launch names it too; no hang (the whole case is bounded by the test's timeout, the survivor by seconds).
checks=$((checks + 1))
"$YK6D" launch --nproc 2 -- train "${small[@]}" epochs=50 epoch_images=64 batch=2 name=killed dist_timeout=30 >"$TMP/out" 2>"$TMP/err" &
launcher=$!
pids+=("$launcher")
# Rank 1 is the launcher's second child; wait until rank 0 has written its first checkpoint (training is running).
for _ in $(seq 600); do [[ -f $TMP/runs/killed/weights/init.pt ]] && break; sleep 0.1; done
sleep 3
rank1=$(pgrep -P "$launcher" | sort -n | tail -1)
if [[ -z $rank1 ]]; then
  fail "killed rank: no rank processes under the launcher"
else
  kill -9 "$rank1"
  start=$(date +%s)
  wait "$launcher"
  rc=$?
  took=$(( $(date +%s) - start ))
  if [[ $rc -eq 0 ]] || ! grep -q "error: launch: rank 1 was killed by signal 9" "$TMP/err" || ! grep -q "lost rank 1" "$TMP/err" || (( took > 60 )); then
    fail "killed rank: launch exit $rc after ${took}s; stderr: $(grep -E 'error|lost' "$TMP/err" | head -3)"
  fi
fi

echo "cli_launch_test: $((checks - failures)) passed, $failures failed"
[[ $failures -eq 0 ]]
