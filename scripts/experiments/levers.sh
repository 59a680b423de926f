#!/usr/bin/env bash
# Issue 10: more levers, one change each from the demo recipe (docs/experiments.md, "More levers"), run one
# after another through accuracy.sh. Figures in runs/exp/NAME/eval_{head,pnp}.txt and results.csv.
#   scripts/experiments/levers.sh [NAME...]      (default: all, in this order)
set -euo pipefail
cd "$(dirname "$0")/../.."
mkdir -p runs/exp
# The rotation branch 4x wider (rot_ch 64; automatic is max(P3 channels / 4, 9) = 16 for scale n).
sed 's/^rot_ch: 0 .*/rot_ch: 64       # levers.sh: 4x the automatic width/' configs/models/yk6d11.yaml > runs/exp/yk6d11n_rot64.yaml
grep -q '^rot_ch: 64' runs/exp/yk6d11n_rot64.yaml || { echo "levers.sh: configs/models/yk6d11.yaml has no 'rot_ch: 0' line to widen" >&2; exit 2; }
declare -A overrides=(
  [s22_base]=""
  [s22_lr6]="lr0=0.006"
  [s22_ema300]="ema_tau=300"
  [s22_rotch64]="model=runs/exp/yk6d11n_rot64.yaml"
  [s22_rot4]="rot=4.0"
  [s22_topk20]="topk=20"
  [s22_img320]="imgsz=320"
  # 2026-12-18: on the shipped demo recipe (which trains s22_rotch64 bit for bit)
  [s26_warmup2]="warmup_epochs=2"
  [s26_topk20]="topk=20"
  [s26_rot4]="rot=4"
  [s26_img192]="imgsz=192"
  [s26_symhints]="sym_hints=true"
  [s26_demo_bce64]="depth_loss=bce depth_ch=64"
  # 2026-12-18, third session: issue 15 on the demo recipe, one change each
  [s27_neg10]="gen.negatives=0.1"
  [s27_proc30]="gen.background_procedural=0.3"
  [s27_neg10_cls15]="gen.negatives=0.1 cls=1.5"
  [s27_neg20]="gen.negatives=0.2"
  # 2026-12-18, fourth session: issue 15, procedural distractors (boxes, cylinders, cones, ellipsoids)
  [s28_prim3]="gen.distractor_primitives=3"
  [s28_prim3_neg10]="gen.distractor_primitives=3 gen.negatives=0.1"
  [s28_recipe]=""  # the demo recipe as it is, calibrated on 1000 images
  # 2026-12-18, fifth session: the seed-to-seed spread of the recipe and of negatives 0.1 (seed 0 is s28_recipe, s27_neg10)
  [s29_recipe_seed1]="seed=1"
  [s29_neg10_seed1]="seed=1 gen.negatives=0.1"
  [s29_recipe_seed2]="seed=2"
  [s29_neg10_seed2]="seed=2 gen.negatives=0.1"
  # 2026-12-18, sixth session: the recipe and negatives 0.1 on the code that counts a cut-off target's whole
  # silhouette (587a69e: bop_toolkit's visib_fract, so visib_min and calib_visib see the part beyond the border)
  [s30_recipe]=""
  [s30_neg10]="gen.negatives=0.1"
  [s30_recipe_e40]="epochs=40"  # twice the demo's budget: where the photos that fire go between 20 and 90 epochs
  [s30_neg10_e40]="epochs=40 gen.negatives=0.1"
  # 2026-12-20: the demo recipe from the pretrained start (scripts/pretrain.sh first; class rows afresh)
  [s31_pretrained]="weights=runs/pretrain/yk6d11n-stream.pt weights_classes=false weights_strict=false"
  # 2026-12-20, second session: issue 15, every fetched model as clutter (scripts/fetch-assets first)
  [s32_distractor_pack]="gen.distractor_assets=${XDG_CACHE_HOME:-$HOME/.cache}/yk6d/assets"
  [s32_distractor_pack_neg10]="gen.distractor_assets=${XDG_CACHE_HOME:-$HOME/.cache}/yk6d/assets gen.negatives=0.1"
  [s32_distractor_pack_seed1]="seed=1 gen.distractor_assets=${XDG_CACHE_HOME:-$HOME/.cache}/yk6d/assets"  # against s29_recipe_seed1
  # 2026-12-20, third session: the demo recipe on channels-last training with OpenMP's PASSIVE wait (21-40% more
  # images/s): 26 epochs in about the 16 minutes 20 took before
  [s33_e26]="epochs=26"
  [s33_e22]="epochs=22"  # what fits the demo's 16 minutes of training on these cores now (42 s per epoch)
  # 2026-12-20, fourth session: issue 15, class targets of 1 at each object's best anchor (a presence score),
  # against s33_e22: the weakest 1% of true detections set the threshold, and IoU targets score them by their box
  [s34_one]="cls_target=one"
  [s34_one_neg10]="cls_target=one gen.negatives=0.1"
  # The letterbox padded to multiples of 32 (rect: true, now the default): 320 x 240 trains as 256 x 192
  [s34_rect]=""
  [s34_rect_e26]="epochs=26"
  [s34_rect_e25]="epochs=25"  # what the 16 minutes hold with rect (36 s per epoch against 42)
  [s34_square]="rect=false"
  # 2026-12-21: issue 15, decoys: woodToy's shape in other skins, placed like a target and unlabelled
  [s35_decoy1]="gen.decoys=1"
  [s35_decoy2]="gen.decoys=2"
  [s35_e60]="epochs=60"  # the demo recipe with 2.4x its budget (38 minutes): where the photo share goes with epochs
  # 2026-12-21, second session: issue 15, more pose and score supervision per forward pass (3 targets gave the most so far)
  [s36_t5]="gen.targets_per_image=5"
  [s36_t4]="gen.targets_per_image=4"
  [s36_t5_seed1]="gen.targets_per_image=5 seed=1"
  # five targets cost 8% more per image (bench train: 27.3 against 29.7 images/s), so 23 epochs are the 25's time
  [s36_t5_e23]="gen.targets_per_image=5 epochs=23"
  [s36_t5_e23_seed1]="gen.targets_per_image=5 epochs=23 seed=1"
  [s36_recipe_seed1]="seed=1"  # the recipe on today's code, seed 1: the baseline for s36_t5_e23_seed1
  [s36_t7_e21]="gen.targets_per_image=7 epochs=21"  # seven targets: about 16% more per image than three, so 21 epochs
  [s36_qfl]="cls_loss=qfl"  # GFL's quality focal loss: the class loss weighs the anchors whose score is far from its target
  # 2026-12-21, third session: issue 15 on the five-target recipe: negatives again, and six targets
  [s37_neg10]="gen.negatives=0.1"
  [s37_neg10_seed1]="gen.negatives=0.1 seed=1"
  [s37_t6_e22]="gen.targets_per_image=6 epochs=22"  # six targets: about 4% more per image than five, so 22 epochs
  [s37_t6_e22_seed1]="gen.targets_per_image=6 epochs=22 seed=1"
  [s37_b8]="batch=8"  # twice the optimiser steps on the same images (+0.035 ADD(-S) on three targets, 2026-12-18)
  [s37_b8_seed1]="batch=8 seed=1"
  [s37_b8_e18]="batch=8 epochs=18"  # batch 8 costs 30% more per image on five targets (47 s per epoch against 36): 18 epochs
  [s37_b8_e18_seed1]="batch=8 epochs=18 seed=1"
  [s37_recipe_seed2]="seed=2"  # a third seed of the recipe as it ships
  # 2026-12-24: issue 41, stream render reuse (each render trains N times, freshly augmented): bench train gives
  # 1.145x (N = 2) and 1.195x (N = 4) the recipe's images/s, so 26 and 27 epochs fill its 16 minutes
  [s50_reuse2_e26]="stream_reuse=2 epochs=26"
  [s50_reuse4_e27]="stream_reuse=4 epochs=27"
  # the demo's 16 minutes at reuse 2 (27.8 s per epoch on quiet cores, with validation): 33 epochs, three seeds
  [s50_reuse2_e33]="stream_reuse=2 epochs=33"
  [s50_reuse2_e33_seed1]="stream_reuse=2 epochs=33 seed=1"
  [s50_reuse2_e33_seed2]="stream_reuse=2 epochs=33 seed=2"
  # 2026-12-25: issue 41, batch 8 on reuse 2 in the same 16 minutes, OpenBLAS on one thread and a short OpenMP spin
  [s51_b8_e30]="batch=8 epochs=30"
  [s51_b8_e30_seed1]="batch=8 epochs=30 seed=1"
  [s51_b8_e30_seed2]="batch=8 epochs=30 seed=2"
  # 2026-12-25, second session: the recipe with depth_norm focal (now in configs/demo/train.yaml)
  [s53_focal]=""
  [s31_pretrained_neg10]="weights=runs/pretrain/yk6d11n-stream.pt weights_classes=false weights_strict=false gen.negatives=0.1"
)
order=(s22_base s22_lr6 s22_ema300 s22_rotch64 s22_rot4 s22_topk20 s22_img320 s26_warmup2 s26_topk20 s26_rot4 s26_img192 s26_symhints s26_demo_bce64 s27_neg10 s27_proc30 s27_neg10_cls15 s27_neg20 s28_prim3 s28_prim3_neg10 s28_recipe s29_recipe_seed1 s29_neg10_seed1 s29_recipe_seed2 s29_neg10_seed2 s30_recipe s30_neg10 s30_recipe_e40 s30_neg10_e40 s31_pretrained s31_pretrained_neg10 s32_distractor_pack s32_distractor_pack_neg10 s32_distractor_pack_seed1 s33_e26 s33_e22 s34_one s34_one_neg10 s34_rect s34_rect_e26 s34_rect_e25 s34_square s35_decoy1 s35_decoy2 s35_e60 s36_t5 s36_t4 s36_t5_seed1 s36_t5_e23 s36_t5_e23_seed1 s36_recipe_seed1 s36_t7_e21 s36_qfl s37_neg10 s37_neg10_seed1 s37_t6_e22 s37_t6_e22_seed1 s37_b8 s37_b8_seed1 s37_b8_e18 s37_b8_e18_seed1 s37_recipe_seed2 s50_reuse2_e26 s50_reuse4_e27 s50_reuse2_e33 s50_reuse2_e33_seed1 s50_reuse2_e33_seed2 s51_b8_e30 s51_b8_e30_seed1 s51_b8_e30_seed2 s53_focal)
(($#)) && order=("$@")
for name in "${order[@]}"; do
  [[ -v overrides[$name] ]] || { echo "levers.sh: unknown run '$name' (one of: ${!overrides[*]})" >&2; exit 2; }
  echo "=== $(date +%T) $name ${overrides[$name]}"
  # shellcheck disable=SC2086  # the overrides, split into words
  scripts/experiments/accuracy.sh "$name" ${overrides[$name]} > "runs/exp/$name.log" 2>&1
  # Object-free photos at the run's calibrated threshold (when scripts/experiments/negative_photos.sh made them).
  if [[ -d runs/exp/negative_photos ]]; then
    "${BUILD_DIR:-build}/app/yk6d" eval --weights "runs/exp/$name/weights/best.pt" --negatives runs/exp/negative_photos \
      > "runs/exp/$name/eval_neg.txt" 2>&1 || true
  fi
done
