#!/usr/bin/env bash
# Splits runs/exp/negative_photos (scripts/experiments/negative_photos.sh) by source photo into runs/exp/neg_dev
# and runs/exp/neg_test: each whole photo goes with its four quarters, alternating in name order (hard links).
set -euo pipefail
cd "$(dirname "$0")/../../runs/exp"
[[ -d negative_photos ]] || { echo "split_negatives.sh: runs/exp/negative_photos is missing (scripts/experiments/negative_photos.sh)" >&2; exit 2; }
mkdir -p neg_dev neg_test
i=0
for whole in negative_photos/*; do  # glob order is name order
  stem=$(basename "${whole%.*}")
  [[ $stem =~ _(North|South)(East|West)$ ]] && continue  # a quarter: goes with its whole photo
  (( i % 2 == 0 )) && dir=neg_dev || dir=neg_test
  for f in negative_photos/"$stem".* negative_photos/"$stem"_{North,South}{East,West}.*; do
    [[ -e $f ]] && ln -f "$f" "$dir/"
  done
  i=$((i + 1))
done
n_dev=(neg_dev/*) n_test=(neg_test/*)
echo "neg_dev: ${#n_dev[@]} images, neg_test: ${#n_test[@]} images"
