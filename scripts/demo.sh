#!/usr/bin/env bash
# The end-to-end demo on the bundled assets (run by `scripts/setup.sh --demo`): describes every bundled model,
# renders each with its 3D box overlaid into runs/demo/, and benchmarks the renderer.
set -euo pipefail
cd "$(dirname "$0")/.."
yk6d=${BUILD_DIR:-build}/app/yk6d
out=runs/demo
mkdir -p "$out"
for m in tetrapak iphone kalender teddyBear woodToy kitchenaid mamadeira desklamp; do
  "$yk6d" info "$m" --json > "$out/$m.json"
  "$yk6d" render "$m" --out "$out/$m" --seed 1
done
"$yk6d" bench render --json > "$out/bench_render.json"
"$yk6d" bench render
echo "demo: pictures and JSON in $out/"
