#!/usr/bin/env bash
# The rooms' include rules (docs/architecture.md): each folder may include only the folders below it, the
# generator and eval never include LibTorch, and inside trainer/ the network, weights, inference and training
# rooms point one way. A violation prints the file, its line and the rule, and fails.
#   tests/arch_test.sh [SOURCE_ROOT]
set -uo pipefail
root=${1:-$(cd "$(dirname "$0")/.." && pwd)}
cd "$root" || exit 2
fail=0

# allowed FOLDER "ours it may include" (yk6d/<name>/ include prefixes)
declare -A allowed=(
  [core]="core"
  [geometry]="geometry"
  [model]="core geometry model"
  [renderer]="core geometry model renderer shaders"  # shaders: the SPIR-V compiled at build time
  [generator]="core geometry model renderer shaders generator"
  [viz]="core geometry viz"
  [calib]="core geometry model renderer shaders generator viz calib"
  [eval]="core geometry model renderer generator eval"  # renderer: render-and-compare (verify.hpp)
  [trainer]="core geometry model renderer generator viz eval trainer"
)
for folder in "${!allowed[@]}"; do
  while IFS= read -r hit; do
    file=${hit%%:*}
    rest=${hit#*:}
    line=${rest%%:*}
    inc=$(sed -n 's|.*#include [<"]yk6d/\([a-z_]*\)/.*|\1|p' <<<"$rest")
    [[ -z $inc ]] && continue
    if [[ " ${allowed[$folder]} " != *" $inc "* ]]; then
      echo "arch: $file:$line: $folder/ includes yk6d/$inc/ (allowed: ${allowed[$folder]})"
      fail=1
    fi
  done < <(grep -rn '#include [<"]yk6d/' "$folder" --include='*.hpp' --include='*.cpp' 2>/dev/null)
done

# LibTorch stays in trainer/ (and what builds on it: api/, app/, tests).
for folder in core geometry model renderer generator viz calib eval; do
  if hits=$(grep -rn '#include <torch/' "$folder" --include='*.hpp' --include='*.cpp'); then
    echo "arch: $folder/ includes LibTorch:"
    echo "$hits"
    fail=1
  fi
done

# Inside trainer/: network <- weights <- inference <- training.
declare -A rooms=(
  [network]="network"
  [weights]="network weights"
  [inference]="network weights inference"
  [training]="network weights inference training"
)
for room in "${!rooms[@]}"; do
  for dir in "trainer/include/yk6d/trainer/$room" "trainer/src/$room"; do
    [[ -d $dir ]] || { echo "arch: $dir is missing"; fail=1; continue; }
    while IFS= read -r hit; do
      inc=$(sed -n 's|.*#include "yk6d/trainer/\([a-z_]*\)/.*|\1|p' <<<"$hit")
      [[ -z $inc ]] && continue
      if [[ " ${rooms[$room]} " != *" $inc "* ]]; then
        echo "arch: ${hit%%:*}: trainer/$room includes trainer/$inc (allowed: ${rooms[$room]})"
        fail=1
      fi
    done < <(grep -rn '#include "yk6d/trainer/' "$dir")
  done
done
# Every trainer header sits in a room.
if stray=$(find trainer/include/yk6d/trainer -maxdepth 1 -name '*.hpp' | grep .); then
  echo "arch: trainer headers outside a room: $stray"
  fail=1
fi

((fail)) && exit 1
echo "arch: the include rules hold"
