#!/usr/bin/env bash
# yk6d setup: installs the Debian packages the project needs (only those missing), configures and builds.
#   scripts/setup.sh            install + build
#   scripts/setup.sh --demo     install + build + run the end-to-end demo (scripts/demo.sh)
#   scripts/setup.sh --test     install + build + run the test suite (ctest)
# Environment: BUILD_DIR (default build), BUILD_TYPE (default Release), JOBS (default nproc).
set -euo pipefail

cd "$(dirname "$0")/.."
mode=build
case "${1:-}" in
  "") ;;
  --demo) mode=demo ;;
  --test) mode=test ;;
  -h|--help) sed -n '2,6p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
  *) echo "setup.sh: unknown option '$1' (use --demo, --test or --help)" >&2; exit 2 ;;
esac

# One line per package; keep in step with the find_package calls in CMakeLists.txt.
packages=(
  build-essential cmake pkg-config
  libeigen3-dev libnanoflann-dev            # geometry
  libassimp-dev libtinygltf-dev libmeshoptimizer-dev  # model loading, simplification
  libopencv-dev                             # images, reference projections in tests
  nlohmann-json3-dev libcli11-dev libyaml-cpp-dev  # JSON, CLI, configs
  libvulkan-dev mesa-vulkan-drivers glslang-tools vulkan-validationlayers  # renderer (lavapipe on CPU)
  libtorch-dev libopenblas0-pthread         # trainer (LibTorch, CPU; OpenBLAS instead of the reference BLAS: 2x faster inference)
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
if [[ ! -f $build_dir/CMakeCache.txt ]]; then
  cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE="${BUILD_TYPE:-Release}" >/dev/null
fi
cmake --build "$build_dir" -j "$jobs"

case $mode in
  demo) BUILD_DIR=$build_dir scripts/demo.sh ;;
  test) ctest --test-dir "$build_dir" --output-on-failure -j "$jobs" ;;
esac
