#!/usr/bin/env bash
# Continues symmetry3.sh after its first run (the raw row was dropped for time this session): scores
# mama3_canonical, then trains and scores canonical without sym_min.
set -u
cd "$(dirname "$0")/../.."
Y=${YK6D:-build/app/yk6d}
D="distractors=[tetrapak,iphone,kalender,teddyBear,kitchenaid,desklamp,woodToy]"
while pgrep -f "name=mama3_canonical exist_ok" > /dev/null; do sleep 20; done
score() {
  for p in head pnp; do
    $Y eval --weights runs/exp/$1/weights/best.pt --data runs/exp/mama_test --project runs/exp --name eval_${1}_$p \
      --pose $p --json runs/exp/eval_${1}_$p.json > runs/exp/eval_${1}_$p.txt 2>&1
  done
}
score mama3_canonical
n=mama3_canonical_nosymmin
/usr/bin/time -f "%e s" $Y train --config configs/demo/train.yaml gen.objects=[mamadeira] "gen.$D" time=0 sym_targets=canonical \
  sym_min=false project=runs/exp name=$n exist_ok=true > runs/exp/$n.log 2>&1
score $n
echo done > runs/exp/sym3.done
