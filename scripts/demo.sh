#!/usr/bin/env bash
# The end-to-end demo on the bundled assets (run by `scripts/setup.sh --demo`), about 20 minutes on 2 cores:
#   1. describes the bundled models and renders each with its 3D box overlaid          -> runs/demo/
#   2. writes a held-out BOP test set of the default object (woodToy) and checks its labels -> runs/demo/test/
#   3. trains Yolo-Key-6D (yk6d11n) on the generator's in-memory stream, time-bounded   -> runs/train/demo/
#   4. evaluates the untrained and the trained network on the test set (ADD(-S) 0.1d ...) -> runs/eval/demo*/
#   5. predicts on a few test images with 3D boxes drawn                                  -> runs/predict/demo/
#   6. deploys: exports the trained weights to ONNX, evaluates and predicts through it    -> runs/train/demo/weights/best.onnx, runs/eval/demo_onnx/, runs/predict/demo_onnx/
#   7. benchmarks the renderer and the generator                                          -> runs/demo/*.json
set -euo pipefail
cd "$(dirname "$0")/.."
yk6d=${BUILD_DIR:-build}/app/yk6d
out=runs/demo
rm -rf "$out" runs/train/demo runs/eval/demo_untrained runs/eval/demo runs/eval/demo_onnx runs/predict/demo runs/predict/demo_onnx
mkdir -p "$out"

echo "== 1. bundled models"
for m in tetrapak iphone kalender teddyBear woodToy kitchenaid mamadeira desklamp; do
  "$yk6d" info "$m" --json > "$out/$m.json"
  "$yk6d" render "$m" --out "$out/$m" --seed 1
done
"$yk6d" info --model yk6d11n | tail -1

echo "== 2. held-out test set (another seed, no colour augmentation)"
"$yk6d" generate --config configs/demo/generate.yaml --out "$out/test" --count 200 --seed 1000 split=test \
  hsv_h=0 hsv_s=0 hsv_v=0 blur_prob=0 noise_std=0
"$yk6d" check-labels "$out/test" --json "$out/check_labels.json"

echo "== 3. training on the stream"
"$yk6d" train --config configs/demo/train.yaml exist_ok=true

echo "== 4. evaluation"
"$yk6d" eval --weights runs/train/demo/weights/init.pt --data "$out/test" --name demo_untrained --overlays 0 \
  --json "$out/eval_untrained.json" | tee "$out/eval_untrained.txt"
"$yk6d" eval --weights runs/train/demo/weights/best.pt --data "$out/test" --name demo \
  --json "$out/eval_trained.json" | tee "$out/eval_trained.txt"

echo "== 5. prediction"
"$yk6d" predict --weights runs/train/demo/weights/best.pt --camera "$out/test/camera.json" --name demo \
  --source "$out/test/test/000000/rgb/000000.jpg" "$out/test/test/000000/rgb/000001.jpg" "$out/test/test/000000/rgb/000002.jpg"

echo "== 6. deployment: ONNX (OpenCV DNN), the same test set and images"
# export refuses (exit 2) a file whose outputs differ from LibTorch's, so a broken export fails the demo here.
"$yk6d" export --weights runs/train/demo/weights/best.pt
"$yk6d" eval --weights runs/train/demo/weights/best.onnx --data "$out/test" --name demo_onnx --overlays 0 \
  --json "$out/eval_onnx.json" | tee "$out/eval_onnx.txt"
"$yk6d" predict --weights runs/train/demo/weights/best.onnx --camera "$out/test/camera.json" --name demo_onnx \
  --source "$out/test/test/000000/rgb/000000.jpg" "$out/test/test/000000/rgb/000001.jpg" "$out/test/test/000000/rgb/000002.jpg"

echo "== 7. benchmarks"
"$yk6d" bench render --json > "$out/bench_render.json"
"$yk6d" bench generate --json > "$out/bench_generate.json"
"$yk6d" bench render
"$yk6d" bench generate

echo
echo "untrained: $(grep -E '^mean' "$out/eval_untrained.txt" || true)"
echo "trained:   $(grep -E '^mean' "$out/eval_trained.txt" || true)"
echo "ONNX:      $(grep -E '^mean' "$out/eval_onnx.txt" || true)"
echo "demo: runs/demo/ (models, test set, figures), runs/train/demo/ (results.png, val_pred.jpg, weights),"
echo "      runs/eval/demo/overlays/, runs/predict/demo/, runs/predict/demo_onnx/ (through weights/best.onnx)"
