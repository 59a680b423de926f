#!/usr/bin/env bash
# The end-to-end demo on the bundled assets (run by `scripts/setup.sh --demo`):
#   1. describes every bundled model and renders it with its 3D box overlaid,
#   2. generates a small synthetic BOP dataset of the default object and checks its labels independently,
#   3. benchmarks the renderer and the generator.
# Everything lands in runs/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
yk6d=${BUILD_DIR:-build}/app/yk6d
out=runs/demo
mkdir -p "$out"
for m in tetrapak iphone kalender teddyBear woodToy kitchenaid mamadeira desklamp; do
  "$yk6d" info "$m" --json > "$out/$m.json"
  "$yk6d" render "$m" --out "$out/$m" --seed 1
done
"$yk6d" generate --out "$out/synt" --count 200 --seed 0
"$yk6d" check-labels "$out/synt" --json "$out/check_labels.json"
"$yk6d" bench render --json > "$out/bench_render.json"
"$yk6d" bench generate --json > "$out/bench_generate.json"
"$yk6d" bench render
"$yk6d" bench generate
echo "demo: pictures, dataset and JSON in $out/"
