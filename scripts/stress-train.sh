#!/usr/bin/env bash
# Issue 42: the heap corruption seen twice under load (`free(): corrupted unsorted chunks`, once in training,
# once in the end-of-training calibration). Short demo-recipe trainings with their calibration, with two CPU
# hogs beside them, on the sanitizer builds.
#   scripts/stress-train.sh N [BUILD_DIR...]     (default: build-asan build-tsan, those that exist)
# Build them with scripts/setup.sh --sanitize and --tsan. Each run: configs/demo/train.yaml for 2 epochs of 64
# images (validation 16, calibration on 64 held-out stream images), its own seed. A sanitizer report or any
# non-zero exit fails the run; every log stays in runs/stress/<build>/<k>.log. One line per run, then the counts.
set -euo pipefail
cd "$(dirname "$0")/.."
n=${1:?usage: stress-train.sh N [BUILD_DIR...]}
shift
builds=("$@")
if ((${#builds[@]} == 0)); then
  for b in build-asan build-tsan; do [[ -x $b/app/yk6d ]] && builds+=("$b"); done
fi
((${#builds[@]})) || { echo "stress-train: no sanitizer build (scripts/setup.sh --sanitize or --tsan)" >&2; exit 2; }
supp=$PWD/tests/sanitizers
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:detect_odr_violation=0:detect_container_overflow=0}
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$supp/lsan.supp:print_suppressions=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1:suppressions=$supp/ubsan.supp}
export TSAN_OPTIONS=${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1:suppressions=$supp/tsan.supp}
export OPENBLAS_NUM_THREADS=1  # as setup.sh --tsan (tests/sanitizers/tsan.supp); for both builds alike
hogs=()
trap 'kill "${hogs[@]}" 2>/dev/null || true' EXIT
for _ in 1 2; do (while :; do :; done) & hogs+=($!); done
failed=0 runs=0
for b in "${builds[@]}"; do
  [[ -x $b/app/yk6d ]] || { echo "stress-train: $b/app/yk6d: not built" >&2; exit 2; }
  out=runs/stress/$(basename "$b")
  mkdir -p "$out"
  for ((k = 1; k <= n; k++)); do
    SECONDS=0
    rc=0
    "$b/app/yk6d" train --config configs/demo/train.yaml epochs=2 epoch_images=64 val_images=16 calib_images=64 time=0 \
      seed=$((1000 + k)) project="$PWD/$out" name="run$k" exist_ok=true > "$out/$k.log" 2>&1 || rc=$?
    runs=$((runs + 1))
    if ((rc)) || grep -qE 'ERROR: (Address|Thread|Leak)Sanitizer|WARNING: ThreadSanitizer|runtime error:|corrupted' "$out/$k.log"; then
      failed=$((failed + 1))
      echo "$b run $k: FAILED (exit $rc, $SECONDS s): $out/$k.log"
    else
      echo "$b run $k: ok ($SECONDS s)"
    fi
  done
done
echo "stress-train: $runs runs, $failed failed"
((failed == 0))
