#!/usr/bin/env bash
# Issue 43: `yk6d annotate --weights` with a checkpoint trained on the object, against the truth.
#   scripts/experiments/annotate_weights.sh WEIGHTS [SEEDS...]     (default seeds 5 6 7)
# WEIGHTS: a checkpoint of woodToy, e.g. the demo's (runs/train/demo/weights/best.pt), or one trained with
#   yk6d train --config configs/demo/train.yaml time=0 name=woodtoy_ann
# For each seed, yk6d_board_shots renders 24 photos of woodToy standing on a 7x5 ChArUco sheet (a camera held
# upright round its front, 0.30-0.50 m, distorted, blurred, noisy; the object turned by a seed-dependent angle),
# then annotate runs twice: --no-refine (the estimates' robust mean) and refined. Prints the error of each
# against the truth (degrees, mm) and the seconds. Output in runs/exp/annotate_weights/.
set -euo pipefail
cd "$(dirname "$0")/../.."
weights=${1:?usage: annotate_weights.sh WEIGHTS [SEEDS...]}
shift
seeds=("$@")
((${#seeds[@]})) || seeds=(5 6 7)
build=${BUILD_DIR:-build}
out=runs/exp/annotate_weights
[[ -f $weights ]] || { echo "annotate_weights: $weights: no such checkpoint" >&2; exit 2; }
mkdir -p "$out"
# The angle and distance between two --object-pose strings (R row-major, t mm).
err() { python3 -c '
import math, sys
a = [float(x) for x in sys.argv[1].split()]; b = [float(x) for x in sys.argv[2].split()]
tr = sum(a[i] * b[i] for i in range(9))
print("%.2f deg %.2f mm" % (math.degrees(math.acos(max(-1, min(1, (tr - 1) / 2)))), math.dist(a[9:], b[9:])))' "$1" "$2"; }
pose_of() { grep "$1 as --object-pose:" "$2" | sed 's/.*--object-pose://'; }
for seed in "${seeds[@]}"; do
  d=$out/seed$seed
  rm -rf "$d"
  "$build/tests/yk6d_board_shots" --out "$d" --views 24 --seed "$seed" --turn $(( (seed * 67) % 360 - 180 )) >/dev/null
  common=(--images "$d/shots" --board "$d/board.yaml" --camera "$d/camera.json" --model woodToy --weights "$weights")
  "$build/app/yk6d" annotate "${common[@]}" --out "$d/mean" --no-refine --no-check > "$d/mean.log" 2>&1
  SECONDS=0
  "$build/app/yk6d" annotate "${common[@]}" --out "$d/refined" > "$d/refined.log" 2>&1
  secs=$SECONDS
  truth=$(cat "$d/truth.txt")
  photos=$(grep -o 'annotate: [0-9]* of [0-9]* photos labelled' "$d/refined.log" | sed 's/annotate: //')
  kept=$(grep -o 'estimates ([0-9]* kept' "$d/refined.log" | grep -o '[0-9]*')
  echo "seed $seed: $photos, $kept estimates kept; robust mean $(err "$(pose_of 'the robust mean' "$d/refined.log")" "$truth"); refined $(err "$(pose_of refined "$d/refined.log")" "$truth"); $secs s; $(grep -o 'outline cost [0-9.]* -> [0-9.]* px' "$d/refined.log")"
done
