#!/usr/bin/env bash
# Issue 14: training images/s on this machine for 1 rank x 2 threads against 2 ranks x 1 thread (yk6d launch),
# with the gradients summed after backward (dist_bucket_mb 0, the default) and during it (2 MiB buckets); the demo recipe (configs/demo/train.yaml) without validation, 3 epochs x 320 images, same global batch (16).
# images/s from results.csv: epochs 2-3 (the first epoch holds the start-up). Rank 0 prints the all-reduce ms.
#   scripts/experiments/ddp_throughput.sh        -> runs/exp/ddp_{one,two,two_buckets}/, runs/exp/ddp_throughput.txt
set -euo pipefail
cd "$(dirname "$0")/../.."
yk6d=${BUILD_DIR:-build}/app/yk6d
common=(--config configs/demo/train.yaml epochs=3 epoch_images=320 val_images=0 time=0 project=runs/exp exist_ok=true)
"$yk6d" train "${common[@]}" batch=16 threads=2 name=ddp_one > runs/exp/ddp_one.log 2>&1
"$yk6d" launch --nproc 2 -- train "${common[@]}" batch=8 threads=1 name=ddp_two > runs/exp/ddp_two.log 2>&1
"$yk6d" launch --nproc 2 -- train "${common[@]}" batch=8 threads=1 dist_bucket_mb=2 name=ddp_two_buckets > runs/exp/ddp_two_buckets.log 2>&1
rate() { awk -F, 'NR==2{t1=$2} NR==4{t3=$2} END{printf "%.2f", 640 / (t3 - t1)}' "runs/exp/$1/results.csv"; }
{
  echo "1 rank x 2 threads, batch 16: $(rate ddp_one) images/s"
  echo "2 ranks x 1 thread, batch 8 each, all-reduce after backward: $(rate ddp_two) images/s"
  grep "ranks:" runs/exp/ddp_two.log | tail -1
  echo "2 ranks x 1 thread, batch 8 each, 2 MiB buckets during backward: $(rate ddp_two_buckets) images/s"
  grep "ranks:" runs/exp/ddp_two_buckets.log | tail -1
} | tee runs/exp/ddp_throughput.txt
