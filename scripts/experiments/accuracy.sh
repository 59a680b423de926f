#!/usr/bin/env bash
# Issue 10 experiments: the demo recipe (configs/demo/train.yaml, 25 epochs x 960 stream images (20, then 22, before 2026-12-20), time limit off)
# with one change per run, scored on the demo's held-out test set (seed 1000) with each pose decoding.
#   scripts/experiments/accuracy.sh NAME [train overrides...]
# Results: runs/exp/NAME/ (training), runs/exp/NAME/eval_{head,pnp}.txt; figures go in docs/experiments.md.
set -euo pipefail
cd "$(dirname "$0")/../.."
yk6d=${BUILD_DIR:-build}/app/yk6d
name=$1; shift
test=runs/exp/demo_test
if [[ ! -d $test ]]; then
  "$yk6d" generate --config configs/demo/generate.yaml --out "$test" --count 200 --seed 1000 split=test \
    hsv_h=0 hsv_s=0 hsv_v=0 blur_prob=0 noise_std=0
fi
start=$(date +%s)
"$yk6d" train --config configs/demo/train.yaml time=0 project=runs/exp name="$name" exist_ok=true "$@"
echo "train_seconds $(( $(date +%s) - start ))" > "runs/exp/$name/train_seconds.txt"
for pose in head pnp; do
  "$yk6d" eval --weights "runs/exp/$name/weights/best.pt" --data "$test" --pose $pose --overlays 0 \
    --name "exp_${name}_$pose" > "runs/exp/$name/eval_$pose.txt" 2>&1 || true
done
grep -E "^mean" "runs/exp/$name"/eval_*.txt
