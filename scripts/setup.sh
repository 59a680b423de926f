#!/usr/bin/env bash
# yk6d setup: installs the Debian packages the project needs (only those missing), configures and builds.
#   scripts/setup.sh                    install + build
#   scripts/setup.sh --demo             install + build + run the end-to-end demo (scripts/demo.sh)
#   scripts/setup.sh --test             install + build + run the test suite (ctest)
#   scripts/setup.sh --sanitize         install + build with ASan + UBSan (+ LSan) into build-asan/, run the unit suite there
#   scripts/setup.sh --test --sanitize  both suites, the normal one first (what CI runs)
#   scripts/setup.sh --tsan             install + build with ThreadSanitizer into build-tsan/, run the threaded tests there
# Environment: BUILD_DIR (default build), ASAN_BUILD_DIR (default build-asan), TSAN_BUILD_DIR (default
# build-tsan), BUILD_TYPE (default Release), JOBS (default nproc).
set -euo pipefail

cd "$(dirname "$0")/.."
demo=0 test=0 sanitize=0 tsan=0
for arg in "$@"; do
  case "$arg" in
    --demo) demo=1 ;;
    --test) test=1 ;;
    --sanitize) sanitize=1 ;;
    --tsan) tsan=1 ;;
    -h|--help) sed -n '2,10p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "setup.sh: unknown option '$arg' (use --demo, --test, --sanitize, --tsan or --help)" >&2; exit 2 ;;
  esac
done

# One line per package; keep in step with the find_package calls in CMakeLists.txt.
packages=(
  build-essential cmake pkg-config
  libeigen3-dev libnanoflann-dev            # geometry
  libassimp-dev libtinygltf-dev libmeshoptimizer-dev  # model loading, simplification
  libopencv-dev libopencv-contrib-dev       # images, reference projections in tests; ArUco boards (calib)
  zlib1g-dev                                # the board PNG's resolution chunk
  nlohmann-json3-dev libcli11-dev libyaml-cpp-dev  # JSON, CLI, configs
  libvulkan-dev mesa-vulkan-drivers glslang-tools vulkan-validationlayers  # renderer (lavapipe on CPU)
  libtorch-dev libopenblas0-pthread         # trainer (LibTorch, CPU; OpenBLAS instead of the reference BLAS: 2x faster inference)
  libgloo-dev                               # headers for LibTorch's ProcessGroupGloo (data-parallel training; no library linked)
  libonnx-dev                               # ONNX export (ModelProto, checker)
  libgtest-dev                              # tests
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${#missing[@]} missing package(s): ${missing[*]}"
  sudo_cmd=()
  if [[ $(id -u) -ne 0 ]]; then
    command -v sudo >/dev/null || { echo "setup: need root (or sudo) to install: ${missing[*]}" >&2; exit 2; }
    sudo_cmd=(sudo)
  fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get update -qq
  "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

build_dir=${BUILD_DIR:-build}
jobs=${JOBS:-$(nproc)}
if ((demo || test || !(sanitize || tsan))); then
  if [[ ! -f $build_dir/CMakeCache.txt ]]; then
    cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE="${BUILD_TYPE:-Release}" >/dev/null
  fi
  cmake --build "$build_dir" -j "$jobs"
fi
if ((demo)); then BUILD_DIR=$build_dir scripts/demo.sh; fi
if ((test)); then ctest --test-dir "$build_dir" --output-on-failure -j "$jobs"; fi

if ((sanitize)); then
  # The unit suite (ctest label "unit": every gtest and the fuzz replays) under AddressSanitizer, UBSan and
  # LeakSanitizer. Findings abort the test that triggers them. The suppressions name only other projects'
  # libraries (tests/sanitizers/), whose leaks at exit are theirs.
  asan_dir=${ASAN_BUILD_DIR:-build-asan}
  if [[ ! -f $asan_dir/CMakeCache.txt ]]; then
    # -O1: a third less compile time than -O3 on 2 cores; the tests' time is mostly in uninstrumented libraries.
    cmake -S . -B "$asan_dir" -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="-O1 -DNDEBUG" \
      -DYK6D_SANITIZE=address,undefined >/dev/null
  fi
  SECONDS=0
  cmake --build "$asan_dir" -j "$jobs"
  echo "setup: sanitizer build took ${SECONDS} s"
  supp=$PWD/tests/sanitizers
  # No container-overflow or ODR checks: libstdc++'s annotations exist only in instrumented code, so vectors passed
  # to and from LibTorch and OpenCV would read as overflows, and the static libraries inside libyk6d.so are also
  # linked into the test programs that use it (the same globals twice, by design).
  export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:detect_odr_violation=0:detect_container_overflow=0}
  export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$supp/lsan.supp:print_suppressions=0}
  export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1:suppressions=$supp/ubsan.supp}
  # Left out: the two overfit runs (hundreds of LibTorch steps, 9 minutes each under ASan, where every tensor
  # allocation goes through its allocator). The other training tests run the same code paths for a few steps.
  ctest --test-dir "$asan_dir" -L unit -E '^test_trainer\.Train\.Overfits' --output-on-failure -j "$jobs"
fi

if ((tsan)); then
  # The tests whose code runs on several threads (the generator's pipeline and workers, the training stream and
  # loaders, predict's reader and writer threads, calibration and annotation, data-parallel ranks) under
  # ThreadSanitizer. A race report fails its test. tests/sanitizers/tsan.supp names only other projects'
  # libraries, each with its reason. Not in CI (docs/hardening.md gives its cost).
  tsan_dir=${TSAN_BUILD_DIR:-build-tsan}
  if [[ ! -f $tsan_dir/CMakeCache.txt ]]; then
    cmake -S . -B "$tsan_dir" -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="-O1 -DNDEBUG" -DYK6D_SANITIZE=thread >/dev/null
  fi
  SECONDS=0
  cmake --build "$tsan_dir" -j "$jobs" --target yk6d test_generator test_trainer test_calib test_distributed
  echo "setup: thread-sanitizer build took ${SECONDS} s"
  export TSAN_OPTIONS=${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1:suppressions=$PWD/tests/sanitizers/tsan.supp}
  # OpenBLAS on one thread: its workers hand over through spin-waits TSan cannot see (tsan.supp says more).
  export OPENBLAS_NUM_THREADS=1
  SECONDS=0
  ctest --test-dir "$tsan_dir" -L unit -R '^test_(generator|trainer|calib|distributed)\.' -E '^test_trainer\.Train\.Overfits' \
    --output-on-failure -j "$jobs"
  echo "setup: thread-sanitizer tests took ${SECONDS} s"
fi
