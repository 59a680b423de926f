#!/usr/bin/env bash
# `yk6d generate` on bad input: each case exits with code 2 and one stderr line (after any progress output)
# that names the problem. Usage: cli_generate_test.sh /path/to/yk6d
set -u
YK6D=${1:?usage: cli_generate_test.sh /path/to/yk6d}
TMP=$(mktemp -d "${TMPDIR:-/tmp}/yk6d_cli_gen.XXXXXX")
trap 'rm -rf "$TMP"' EXIT
failures=0
checks=0

# expect_error NAME PATTERN ARGS...: exit code 2 and an "error: ..." line matching PATTERN.
expect_error() {
  local name=$1 pattern=$2
  shift 2
  "$YK6D" "$@" >"$TMP/out" 2>"$TMP/err"
  local rc=$?
  checks=$((checks + 1))
  local err_lines
  err_lines=$(grep -c '^error: ' "$TMP/err")
  if [[ $rc -ne 2 ]]; then
    echo "FAIL: $name: exit code $rc, expected 2 ($(tail -1 "$TMP/err"))" >&2
    failures=$((failures + 1))
  elif [[ $err_lines -ne 1 ]] || ! grep '^error: ' "$TMP/err" | grep -Eq "$pattern"; then
    echo "FAIL: $name: expected one error line matching '$pattern', got: $(cat "$TMP/err")" >&2
    failures=$((failures + 1))
  fi
}

small=(--count 2 width=160 height=120 fx=150 fy=150 cx=80 cy=60 distractors_per_image=0)
expect_error "d_min >= d_max" "d_min" generate --out "$TMP/a" "${small[@]}" d_min=1.0 d_max=0.5
expect_error "unknown key" "unknown key 'colour'" generate --out "$TMP/b" "${small[@]}" colour=red
expect_error "unknown object" "no_such_object" generate --out "$TMP/c" "${small[@]}" objects=[no_such_object]
expect_error "missing config" "/nonexistent.yaml" generate --config /nonexistent.yaml --out "$TMP/d" "${small[@]}"
mkdir -p "$TMP/empty"
expect_error "empty background folder" "no images" generate --out "$TMP/e" "${small[@]}" backgrounds="$TMP/empty"
expect_error "missing background folder" "does not exist" generate --out "$TMP/f" "${small[@]}" backgrounds="$TMP/nope"
expect_error "unknown device" "no device matches 'no-such-gpu'" generate --out "$TMP/dev" "${small[@]}" device=no-such-gpu
expect_error "bad shard" "shard" generate --out "$TMP/g" "${small[@]}" --shard 3/2
unset SLURM_ARRAY_TASK_ID SLURM_ARRAY_TASK_COUNT SLURM_ARRAY_TASK_MIN SLURM_ARRAY_TASK_STEP JOB_COMPLETION_INDEX
expect_error "shard auto without a scheduler" "shard auto: no scheduler variables" generate --out "$TMP/g" "${small[@]}" --shard auto
JOB_COMPLETION_INDEX=3 expect_error "Indexed Job without --shards" "JOB_COMPLETION_INDEX is set .* but not --shards N" \
  generate --out "$TMP/g" "${small[@]}" --shard auto
expect_error "shard against --shards" "disagree on the shard count" generate --out "$TMP/g" "${small[@]}" --shard 1/2 --shards 3
# A K with a focal length so short that every object is smaller than a pixel.
expect_error "no object in view" "no target was visible" generate --out "$TMP/h" --count 4 width=160 height=120 fx=0.05 fy=0.05 cx=80 cy=60 \
  d_min=0.4 d_max=1.2 distractors_per_image=0
# The same K with the automatic depth range: no range fits a sub-pixel object.
expect_error "automatic range for a sub-pixel object" "d_min 0.05 m is not below d_max" generate --out "$TMP/h2" --count 4 width=160 height=120 \
  fx=0.05 fy=0.05 cx=80 cy=60 distractors_per_image=0
# A suite entry naming a missing asset or an unknown view preset: one line naming the object, exit 2.
printf 'objects:\n  - name: noSuchThing\n    assets: bundled\n    views: any\n    size: 0\n    split: dev\n    kinds: [small]\n' >"$TMP/suite1.yaml"
printf 'objects:\n  - name: woodToy\n    assets: bundled\n    views: sideways\n    size: 0\n    split: dev\n    kinds: [small]\n' >"$TMP/suite2.yaml"
SRC=$(cd "$(dirname "$0")/.." && pwd)
BUILD=$(cd "$(dirname "$YK6D")/.." && pwd)
for s in suite1:noSuchThing suite2:sideways; do
  (cd "$SRC" && SUITE="$TMP/${s%%:*}.yaml" BUILD_DIR="$BUILD" scripts/suite.sh >"$TMP/suite.out" 2>"$TMP/suite.err")
  rc=$?
  checks=$((checks + 1))
  if [[ $rc -ne 2 || $(awk 'END { print NR }' "$TMP/suite.err") -ne 1 ]] || ! grep -q "${s#*:}" "$TMP/suite.err"; then
    echo "FAIL: suite.sh with ${s%%:*}: exit $rc, $(cat "$TMP/suite.err")" >&2
    failures=$((failures + 1))
  fi
done
# Output folder that cannot be created (a file is in the way).
touch "$TMP/file"
expect_error "unwritable output" "file" generate --out "$TMP/file/sub" "${small[@]}"

# A full disk, simulated by a 20 KB file-size limit (SIGXFSZ ignored, so write() fails with EFBIG).
(
  trap "" XFSZ
  failures=0
  ulimit -f 20
  expect_error "write failure" "write failed" generate --out "$TMP/full" "${small[@]}" jpeg_quality=0
  exit $failures
) || failures=$((failures + 1))
checks=$((checks + 1))

# One writer per folder: while a run writes, a second run into the same --out is refused and names the first; a
# shard of it too. After the first is SIGKILLed its lock is stale, and the next run takes over and finishes.
lockrun=(--out "$TMP/lock" --count 600 width=160 height=120 fx=150 fy=150 cx=80 cy=60 distractors_per_image=0)
"$YK6D" generate "${lockrun[@]}" >/dev/null 2>&1 &
first=$!
for _ in $(seq 200); do [[ -f $TMP/lock/.yk6d_generate.lock ]] && break; sleep 0.05; done
# Stopped while it holds the lock, so a loaded machine cannot let it finish before the checks below.
kill -STOP "$first" 2>/dev/null
[[ -f $TMP/lock/.yk6d_generate.lock ]] || { echo "FAIL: the first run ended before it could be checked" >&2; failures=$((failures + 1)); }
expect_error "second writer" "lock: in use by pid $first on .* \\(yk6d generate --shard 0/1\\)" generate "${lockrun[@]}"
expect_error "shard beside a whole run" "in use by pid $first" generate "${lockrun[@]}" --shard 1/2
kill -9 "$first" 2>/dev/null
wait "$first" 2>/dev/null
checks=$((checks + 1))
if ! "$YK6D" generate "${lockrun[@]}" >/dev/null 2>"$TMP/err"; then
  echo "FAIL: a stale lock blocked the next run: $(tail -1 "$TMP/err")" >&2
  failures=$((failures + 1))
elif [[ $(find "$TMP/lock/train_synt" -path '*/rgb/*' -type f | wc -l) -ne 600 || -e $TMP/lock/.yk6d_generate.lock ]]; then
  echo "FAIL: the run after the stale lock left $(find "$TMP/lock/train_synt" -path '*/rgb/*' -type f | wc -l) of 600 images (or its lock)" >&2
  failures=$((failures + 1))
fi

# check-labels compares a generated folder with the count its yk6d_generate.yaml records: shard 0 of 2 alone
# (scene 000001 not copied in) fails and names the missing scene; with shard 1 written too it passes.
merge=(--out "$TMP/merge" --count 4 width=160 height=120 fx=150 fy=150 cx=80 cy=60 distractors_per_image=0 images_per_scene=2)
checks=$((checks + 1))
"$YK6D" generate "${merge[@]}" --shard 0/2 >/dev/null 2>&1
"$YK6D" check-labels "$TMP/merge" >"$TMP/out" 2>&1
rc=$?
if [[ $rc -ne 1 ]] || ! grep -q "count 4 but train_synt/ holds 2 of those images; incomplete or missing scenes: 000001 " "$TMP/out"; then
  echo "FAIL: check-labels on one shard of two: exit $rc, $(grep -m1 'FAIL:' "$TMP/out")" >&2
  failures=$((failures + 1))
fi
checks=$((checks + 1))
"$YK6D" generate "${merge[@]}" --shard 1/2 >/dev/null 2>&1
if ! "$YK6D" check-labels "$TMP/merge" >"$TMP/out" 2>&1; then
  echo "FAIL: check-labels on both shards: $(grep -m1 'FAIL' "$TMP/out")" >&2
  failures=$((failures + 1))
fi

echo "cli_generate_test: $((checks - failures)) passed, $failures failed"
[[ $failures -eq 0 ]]
