#!/usr/bin/env bash
# scripts/fuzz.sh SECONDS [TARGET...]: builds the libFuzzer targets (fuzz/) with clang, ASan and UBSan into
# build-fuzz/ and runs each for SECONDS (default: all targets, one after another; FUZZ_PARALLEL=2 runs two at a
# time), seeded with the repo's own files (configs, models, fuzz/seeds, tests/data/fuzz). Crashing inputs land in
# build-fuzz/crashes/TARGET/; each one becomes a regression input in tests/data/fuzz/TARGET/ with its fix (ctest
# replays those). A summary with the executions and crashes per target goes to build-fuzz/summary.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:?usage: scripts/fuzz.sh SECONDS [TARGET...]}
shift
all=(generator_config train_config model_yaml bop_json results_csv camera_spec obj_model)
targets=("$@")
[[ $# -gt 0 ]] || targets=("${all[@]}")

if ! command -v clang++ >/dev/null; then
  echo "fuzz.sh: needs clang (Debian package clang): sudo apt-get install clang" >&2
  exit 2
fi
dir=${FUZZ_BUILD_DIR:-build-fuzz}
if [[ ! -f $dir/CMakeCache.txt ]]; then
  CC=clang CXX=clang++ cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=Release -DYK6D_BUILD_TESTS=OFF -DYK6D_FUZZ=ON \
    -DYK6D_SANITIZE=address,undefined >/dev/null
fi
cmake --build "$dir" --target fuzz_targets -j "${JOBS:-$(nproc)}"

supp=$PWD/tests/sanitizers
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:detect_odr_violation=0:detect_container_overflow=0}
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$supp/lsan.supp:print_suppressions=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1:suppressions=$supp/ubsan.supp}
export TMPDIR=${TMPDIR:-$( [[ -d /dev/shm ]] && echo /dev/shm || echo /tmp )}

# Seeds: the files a user would hand each parser, from this repo.
seed() {  # TARGET FILES...
  local t=$1; shift
  mkdir -p "$dir/corpus/$t"
  for f in "$@"; do [[ -f $f ]] && cp "$f" "$dir/corpus/$t/seed-$(basename "$f")"; done
}
seed generator_config configs/generate.yaml configs/demo/generate.yaml fuzz/seeds/generator_config/*
seed train_config configs/train.yaml configs/demo/train.yaml configs/recipes/*.yaml configs/datasets/*.yaml fuzz/seeds/train_config/*
seed model_yaml configs/models/*.yaml fuzz/seeds/model_yaml/*
seed bop_json fuzz/seeds/bop_json/*
seed results_csv fuzz/seeds/results_csv/*
seed camera_spec fuzz/seeds/camera_spec/*
seed obj_model fuzz/seeds/obj_model/*
for obj in assets/models/*/*.obj; do  # unit byte, the .obj, the marker, its .mtl
  mtl=${obj%.obj}.mtl
  out=$dir/corpus/obj_model/seed-$(basename "$obj")
  { printf '\0'; sed 's/^mtllib .*/mtllib model.mtl/' "$obj"; printf '\n#--mtl--\n'; [[ -f $mtl ]] && cat "$mtl"; } > "$out"
done
for t in "${all[@]}"; do [[ -d tests/data/fuzz/$t ]] && seed "$t" tests/data/fuzz/$t/*; done

summary=$dir/summary.txt
: > "$summary"
# One target per core at a time (FUZZ_PARALLEL, default 1): each target's line lands in the summary in order.
parallel=${FUZZ_PARALLEL:-1}
run_target() {  # TARGET: fuzz it, write its summary line to $dir/summary_TARGET.txt, return non-zero on a finding
  local t=$1 log=$dir/fuzz_$1.log rc execs crashes max_len=131072
  # The bundled OBJ seeds are megabytes: at full length obj_model runs at about 10 inputs/s.
  [[ $t == obj_model ]] && max_len=16384
  mkdir -p "$dir/crashes/$t"
  echo "fuzz: $t for $secs s"
  set +e
  "$dir/fuzz/fuzz_$t" "$dir/corpus/$t" -max_total_time="$secs" -timeout=30 -rss_limit_mb=4096 -max_len="$max_len" \
    -artifact_prefix="$dir/crashes/$t/" -print_final_stats=1 > "$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
  crashes=$(find "$dir/crashes/$t" -type f | wc -l)
  echo "$t: ${execs:-?} executions in $secs s, corpus $(find "$dir/corpus/$t" -type f | wc -l) inputs, $crashes crashing input(s), exit $rc" \
    > "$dir/summary_$t.txt"
  [[ $rc -eq 0 && $crashes -eq 0 ]]
}
status=0
pids=()
for t in "${targets[@]}"; do
  run_target "$t" &
  pids+=($!)
  if ((${#pids[@]} >= parallel)); then
    wait "${pids[0]}" || status=1
    pids=("${pids[@]:1}")
  fi
done
for p in "${pids[@]}"; do wait "$p" || status=1; done
for t in "${targets[@]}"; do cat "$dir/summary_$t.txt" | tee -a "$summary"; done
exit $status
