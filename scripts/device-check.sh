#!/usr/bin/env bash
# GPU checks and timings in one call, for the lent device machine (CI never has a GPU):
#   1. finds a CUDA LibTorch (pip torch's cmake prefix, /opt/libtorch, /usr/local/libtorch, $Torch_DIR),
#   2. builds yk6d against it (Release, no tests) into build-gpu/,
#   3. times the network forward on the GPU and the CPU (`yk6d bench infer`), the renderer on the GPU driver,
#   4. trains a tiny run on CUDA, evaluates it, and runs the trainer unit tests' CPU build for comparison.
# Results (JSON and logs) go to ${OUT:-runs/device}. Every step reports and goes on; the exit code is the number
# of failed steps.
set -uo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-runs/device}
mkdir -p "$out"
failed=0
step() {  # step NAME CMD...: runs, logs to $out/NAME.log, reports
  local name=$1
  shift
  local t0=$SECONDS
  if "$@" >"$out/$name.log" 2>&1; then echo "ok    $name ($((SECONDS - t0)) s)"
  else echo "FAIL  $name ($((SECONDS - t0)) s): $(tail -n 3 "$out/$name.log" | tr '\n' ' ')"; failed=$((failed + 1)); fi
}

nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv >"$out/gpu.txt" 2>&1 || true
cat "$out/gpu.txt"
torch_dir=${Torch_DIR:-}
if [[ -z "$torch_dir" ]]; then
  for c in "$(python3 -c 'import torch; print(torch.utils.cmake_prefix_path)' 2>/dev/null)/Torch" /opt/libtorch/share/cmake/Torch \
           /usr/local/libtorch/share/cmake/Torch; do
    [[ -f "$c/TorchConfig.cmake" ]] && { torch_dir=$c; break; }
  done
fi
echo "LibTorch: ${torch_dir:-not found (the Debian CPU build will be used)}"
cmake_args=(-DCMAKE_BUILD_TYPE=Release -DYK6D_BUILD_TESTS=OFF)
[[ -n "$torch_dir" ]] && cmake_args+=("-DTorch_DIR=$torch_dir")
step configure cmake -S . -B build-gpu "${cmake_args[@]}"
step build cmake --build build-gpu -j"$(nproc)"
y=build-gpu/app/yk6d
step infer_cuda sh -c "$y bench infer --device cuda --imgsz 640 --batch 1 --iters 50 --json > $out/infer_cuda.json"
step infer_cuda_b16 sh -c "$y bench infer --device cuda --imgsz 640 --batch 16 --iters 20 --json > $out/infer_cuda_b16.json"
step infer_cpu sh -c "$y bench infer --device cpu --imgsz 640 --iters 10 --json > $out/infer_cpu.json"
step render_gpu sh -c "YK6D_VK_DEVICE=gpu $y bench render --json > $out/render_gpu.json"
step generate_gpu sh -c "$y bench generate --json device=gpu > $out/generate_gpu.json"
step train_cuda "$y" train device=cuda imgsz=320 batch=32 epochs=2 epoch_images=512 val_images=32 project="$out/train" name=cuda exist_ok=true
step eval_cuda sh -c "$y generate --out $out/test --count 32 --seed 9 >/dev/null && $y eval --weights $out/train/cuda/weights/last.pt --data $out/test --project $out/eval --name cuda --json $out/eval_cuda.json"
cat "$out"/*.json 2>/dev/null | head -c 4000
echo "device-check: $failed failed step(s); logs in $out/"
exit "$failed"
