#!/usr/bin/env bash
# CLI of the network: `info --model` figures, a tiny train -> eval --weights -> predict round trip, and bad
# input (exit 2 and one stderr line naming the file or value): unknown keys, bad values, missing or foreign
# weights, weights that do not match the model config, a bad camera, an object id with no model, a NaN loss, a
# full disk.
# Usage: cli_train_test.sh /path/to/yk6d      (bash, grep, awk only)
set -u
YK6D=${1:?usage: cli_train_test.sh /path/to/yk6d}
TMP=$(mktemp -d "${TMPDIR:-/tmp}/yk6d_cli_train.XXXXXX")
trap 'rm -rf "$TMP"' EXIT
cd "$TMP"
failures=0
checks=0
fail() { echo "FAIL: $*" >&2; failures=$((failures + 1)); }
pass() { checks=$((checks + 1)); }
in_range() { awk -v v="$1" -v lo="$2" -v hi="$3" 'BEGIN { exit !(v ~ /^-?[0-9.eE+-]+$/ && v + 0 >= lo && v + 0 <= hi) }'; }
scalar() { tr -d ' \n' <"$2" | grep -o "\"$1\":[^,}]*" | head -n1 | sed 's/^"[^"]*"://'; }

expect_error() {
  local needle=$1
  shift
  "$YK6D" "$@" >"$TMP/out" 2>"$TMP/err"
  local rc=$? lines
  lines=$(awk 'END { print NR }' "$TMP/err")
  if [[ $rc -ne 2 ]]; then fail "'yk6d $*' exited with $rc, expected 2 (stderr: $(cat "$TMP/err"))"
  elif [[ "$lines" -ne 1 ]]; then fail "'yk6d $*' printed $lines stderr lines, expected 1: $(cat "$TMP/err")"
  elif ! grep -qF -- "$needle" "$TMP/err"; then fail "'yk6d $*' error does not name '$needle': $(cat "$TMP/err")"
  else pass; fi
}

# ---- info --model: the paper's 2.85 M parameters and 7.3 GFLOPs ----------------------------------------------
"$YK6D" info --model yk6d11n --json >info.json 2>err || fail "info --model yk6d11n: $(cat err)"
in_range "$(scalar parameters info.json)" 2800000 2900000 && pass || fail "parameters $(scalar parameters info.json)"
in_range "$(scalar gflops info.json)" 7.1 7.5 && pass || fail "gflops $(scalar gflops info.json)"

# ---- bench infer: predict's input pads the 640 x 480 image to multiples of 32 (320 x 256 at 320), the square
# comparison is imgsz x imgsz ---------------------------------------------------------------------------------
"$YK6D" bench infer --imgsz 320 --iters 1 --no-onnx --json >bench.json 2>err || fail "bench infer: $(cat err)"
[[ "$(scalar input bench.json)" == '"320x256"' && "$(scalar square_input bench.json)" == '"320x320"' ]] && pass ||
  fail "bench infer inputs: $(tr -d ' \n' <bench.json)"
in_range "$(scalar square_network_ms bench.json)" 0.01 100000 && pass || fail "bench infer has no square_network_ms"
expect_error nosuchnet info --model nosuchnet
expect_error "--imgsz" info --model yk6d11n --imgsz 100
printf 'nc: 1\nbackbone:\n  - [-1, x, Conv, [16, 3, 2]]\nhead:\n  - [[0, 0, 0], 1, Pose6D, [nc]]\n' >badnet.yaml
expect_error "$TMP/badnet.yaml" info --model "$TMP/badnet.yaml"
printf 'nc: 1\nbackbone:\n  - [-1, 1, Conv, [16, 3, 2]]\nhead:\n  - [-1, 1, Frobnicate, [1]]\n' >unknown.yaml
expect_error "Frobnicate" info --model "$TMP/unknown.yaml"

# ---- a tiny run: train, eval --weights, predict ------------------------------------------------------------
gen=(gen.width=160 gen.height=120 gen.fx=143.1 gen.fy=143.4 gen.cx=80 gen.cy=60 gen.d_min=0.3 gen.d_max=0.5 gen.renderers=1 calib_images=8)
"$YK6D" train imgsz=64 batch=2 epochs=1 epoch_images=2 val_images=1 project=runs/train name=tiny "${gen[@]}" >out 2>err
rc=$?
[[ $rc -eq 0 ]] && pass || fail "tiny train exited $rc: $(tail -3 err)"
for f in args.yaml results.csv results.png weights/init.pt weights/last.pt weights/best.pt; do
  [[ -s runs/train/tiny/$f ]] && pass || fail "train did not write $f"
done
# Training runs itself again with libgomp's PASSIVE wait policy unless the user chose one (app/main.cpp), and lays
# the network out channels-last on the CPU; its first line says both.
if [[ -z "${OMP_WAIT_POLICY:-}" ]]; then
  grep -q "^train: .*channels-last, OpenMP wait PASSIVE)" err && pass || fail "train without OMP_WAIT_POLICY: $(head -n1 err)"
fi
OMP_WAIT_POLICY=ACTIVE "$YK6D" train imgsz=64 batch=2 epochs=1 epoch_images=2 val_images=0 memory_format=contiguous \
  project=runs/train name=active "${gen[@]}" >out 2>err || fail "train with OMP_WAIT_POLICY=ACTIVE: $(tail -3 err)"
grep -q "^train: .*contiguous, OpenMP wait ACTIVE)" err && pass || fail "train with OMP_WAIT_POLICY=ACTIVE, memory_format=contiguous: $(head -n1 err)"
"$YK6D" generate --out data --count 3 --seed 5 width=160 height=120 fx=143.1 fy=143.4 cx=80 cy=60 d_min=0.3 d_max=0.5 renderers=1 >/dev/null 2>err ||
  fail "generate: $(cat err)"
"$YK6D" eval --weights runs/train/tiny/weights/best.pt --data data --project runs/eval --name e --json eval.json >out 2>err
rc=$?
[[ $rc -eq 0 ]] && pass || fail "eval --weights exited $rc: $(tail -3 err)"
grep -q '^mean' out && pass || fail "eval --weights printed no mean row: $(cat out)"
cp out eval_best.txt
for k in add_s_01d proj2d_5px cm5deg5 rot_err_med_deg trans_err_med_mm; do
  grep -q "\"$k\"" eval.json && pass || fail "eval.json has no $k"
done
[[ -s runs/eval/e/results.csv ]] && pass || fail "eval --weights wrote no results.csv"
[[ $(ls runs/eval/e/overlays | wc -l) -eq 3 ]] && pass || fail "eval --weights: expected 3 overlays"
# The CSV it wrote scores the same through --results.
"$YK6D" eval --results runs/eval/e/results.csv --data data >out2 2>err || fail "eval --results on its CSV: $(cat err)"
diff <(grep '^mean' out) <(grep '^mean' out2) >/dev/null && pass || fail "eval --weights and --results of its CSV differ"
# --depth box moves each head pose along its own ray: the same detections and rotations, each translation a
# positive multiple of sigma's.
"$YK6D" eval --weights runs/train/tiny/weights/best.pt --data data --depth box --project runs/eval --name e_box --overlays 0 >out2 2>err ||
  fail "eval --depth box: $(tail -3 err)"
bad=$(paste -d, <(tail -n +2 runs/eval/e/results.csv) <(tail -n +2 runs/eval/e_box/results.csv) | awk -F, '
  { split($6, a, " "); split($13, b, " "); k = b[3] / a[3]
    if ($1 != $8 || $2 != $9 || $4 != $11 || $5 != $12 || !(k > 0)) { n++; next }
    for (i = 1; i <= 3; ++i) if ((b[i] - k * a[i]) ^ 2 > 1e-6 * (b[1] ^ 2 + b[2] ^ 2 + b[3] ^ 2)) { n++; next } }
  END { print n + 0 }')
rows=$(tail -n +2 runs/eval/e_box/results.csv | wc -l)
[[ $rows -gt 0 && $rows -eq $(tail -n +2 runs/eval/e/results.csv | wc -l) && $bad -eq 0 ]] && pass ||
  fail "eval --depth box: $bad of $rows rows are not the sigma row moved along its ray"
"$YK6D" predict --weights runs/train/tiny/weights/best.pt --camera data/camera.json --source data/train_synt/000000/rgb \
  --project runs/predict --name p >out 2>err
rc=$?
[[ $rc -eq 0 ]] && pass || fail "predict exited $rc: $(cat err)"
[[ -s runs/predict/p/predictions.json && $(ls runs/predict/p/*.jpg | wc -l) -eq 3 ]] && pass || fail "predict outputs missing"

# ---- export: ONNX next to the weights, and predict through OpenCV DNN with the same decoding ---------------
"$YK6D" export --weights runs/train/tiny/weights/best.pt >out 2>err || fail "export: $(cat err)"
[[ -s runs/train/tiny/weights/best.onnx ]] && pass || fail "export wrote no best.onnx next to the weights"
grep -q "OpenCV DNN matches LibTorch" out && pass || fail "export did not check its file: $(cat out)"
"$YK6D" export --weights runs/train/tiny/weights/best.pt --imgsz 96 --out tiny96.onnx >/dev/null 2>err && [[ -s tiny96.onnx ]] && pass ||
  fail "export --imgsz 96 --out: $(cat err)"
# --format pt: last.pt's EMA alone, which after one epoch is what best.pt holds: the same figures, a smaller file.
"$YK6D" export --weights runs/train/tiny/weights/last.pt --format pt >out 2>err || fail "export --format pt: $(cat err)"
[[ -s runs/train/tiny/weights/last_weights.pt ]] && pass || fail "export --format pt wrote no last_weights.pt"
(( $(stat -c %s runs/train/tiny/weights/last_weights.pt) < $(stat -c %s runs/train/tiny/weights/last.pt) / 2 )) && pass ||
  fail "last_weights.pt is not much smaller than last.pt (optimiser state kept?)"
"$YK6D" eval --weights runs/train/tiny/weights/last_weights.pt --data data --project runs/eval --name e_pt >out 2>err || fail "eval of last_weights.pt: $(cat err)"
[[ "$(grep '^mean' out)" == "$(grep '^mean' eval_best.txt)" ]] && pass ||
  fail "last_weights.pt scores differently from best.pt: $(grep '^mean' out) against $(grep '^mean' eval_best.txt)"
expect_error "is the input" export --weights runs/train/tiny/weights/last.pt --format pt --out runs/train/tiny/weights/last.pt
for w in best.pt best.onnx; do
  "$YK6D" predict --weights runs/train/tiny/weights/$w --camera data/camera.json --source data/train_synt/000000/rgb --conf 0 \
    --save-csv --project runs/predict --name "x_$w" >/dev/null 2>err || fail "predict --weights $w: $(cat err)"
done
# The same best pose per image from both (score to 1e-4, t to 0.1 mm): BOP CSV columns 4 (score) and 6 (t, mm).
# Only the best: an untrained net's near-tied low scores may order (and NMS) differently at float precision.
best() { awk -F, 'NR > 1 && !seen[$1 "," $2]++ { print $4, $6 }' "$1"; }
paste -d' ' <(best runs/predict/x_best.pt/results.csv) <(best runs/predict/x_best.onnx/results.csv) | awk '
  function d(a, b) { return a > b ? a - b : b - a }
  NF != 8 { bad++ } NF == 8 && (d($1, $5) > 1e-4 || d($2, $6) > 0.1 || d($3, $7) > 0.1 || d($4, $8) > 0.1) { bad++ }
  END { exit !(NR > 0 && bad == 0) }' && pass || fail "predict through ONNX differs from LibTorch"
expect_error "static input of 96" predict --weights tiny96.onnx --imgsz 64 --camera data/camera.json --source data/train_synt/000000/rgb
expect_error "$TMP/none.pt" export --weights "$TMP/none.pt"
head -c 4000 runs/train/tiny/weights/best.onnx >truncated.onnx
expect_error "rect letterbox" predict --weights runs/train/tiny/weights/best.onnx --rect --camera data/camera.json --source data/train_synt/000000/rgb
expect_error "truncated.onnx" predict --weights truncated.onnx --camera data/camera.json --source data/train_synt/000000/rgb
printf '{"fx": 0, "fy": 500, "cx": 80, "cy": 60, "width": 160, "height": 120}\n' >cam0.json
expect_error "cam0.json" predict --weights runs/train/tiny/weights/best.onnx --camera cam0.json --source data/train_synt/000000/rgb
expect_error "--camera" predict --weights runs/train/tiny/weights/best.onnx --camera -5,500,80,60,160,120 --source data/train_synt/000000/rgb
# Debian's python3-onnx, where present, accepts the file too (skipped without it).
if python3 -c "import onnx" 2>/dev/null; then
  python3 -c "import onnx, sys; onnx.checker.check_model(onnx.load(sys.argv[1]))" runs/train/tiny/weights/best.onnx 2>err && pass ||
    fail "python onnx.checker: $(cat err)"
fi
printf 'not onnx' >junk.onnx
expect_error "junk.onnx" predict --weights junk.onnx --camera data/camera.json --source data/train_synt/000000/rgb

# ---- the demo's head options (rot_ch 64, ray frame, rect letterbox): export and predict through the ONNX file,
# then fine-tune from the weights without naming them (the checkpoint's network), and with a key that contradicts
# them (one line naming the key and both values) --------------------------------------------------------------
dh=(imgsz=64 batch=2 val_images=1 rot_ch=64 rot_frame=ray rect=true project=runs/train "${gen[@]}")
"$YK6D" train "${dh[@]}" epochs=2 epoch_images=2 name=demohead >out 2>err || fail "train with the demo's head options: $(tail -3 err)"
"$YK6D" export --weights runs/train/demohead/weights/best.pt >out 2>err && grep -q "OpenCV DNN matches LibTorch" out && pass ||
  fail "export with the demo's head options: $(cat out err)"
for w in best.pt best.onnx; do
  "$YK6D" predict --weights runs/train/demohead/weights/$w --camera data/camera.json --source data/train_synt/000000/rgb --conf 0 \
    --save-csv --project runs/predict --name "dh_$w" >/dev/null 2>err || fail "predict --weights demohead $w: $(cat err)"
done
paste -d' ' <(best runs/predict/dh_best.pt/results.csv) <(best runs/predict/dh_best.onnx/results.csv) | awk '
  function d(a, b) { return a > b ? a - b : b - a }
  NF != 8 { bad++ } NF == 8 && (d($1, $5) > 1e-4 || d($2, $6) > 0.1 || d($3, $7) > 0.1 || d($4, $8) > 0.1) { bad++ }
  END { exit !(NR > 0 && bad == 0) }' && pass || fail "predict through the demo-head ONNX differs from LibTorch"
# eval through the export (its default threshold read from the ONNX metadata) scores as LibTorch on the square input.
"$YK6D" eval --weights runs/train/demohead/weights/best.onnx --data data --project runs/eval --name dh_onnx --overlays 0 >out 2>err &&
  grep -q '^mean' out && pass || fail "eval --weights best.onnx: $(tail -2 err)"
"$YK6D" eval --weights runs/train/demohead/weights/best.pt --square --data data --project runs/eval --name dh_pt --overlays 0 >out2 2>err &&
  [[ "$(grep '^mean' out)" == "$(grep '^mean' out2)" ]] && pass || fail "eval through ONNX and LibTorch --square differ: $(grep '^mean' out) / $(grep '^mean' out2)"
ft=(imgsz=64 batch=2 val_images=0 epochs=1 epoch_images=2 project=runs/train weights=runs/train/demohead/weights/best.pt "${gen[@]}")
"$YK6D" train "${ft[@]}" name=ft >out 2>err || fail "fine-tuning without architecture keys: $(tail -3 err)"
grep -q "the checkpoint's network and coding (model yk6d11n (scale n), rot_ch 64, depth_ch 16, kpt true, rot_frame ray, depth_norm none, f_ref 0, rect true)" err &&
  pass || fail "fine-tuning did not say it took the checkpoint's network: $(head -n3 err)"
grep -q "^rot_ch: 64$" runs/train/ft/args.yaml && grep -q "^rot_frame: ray$" runs/train/ft/args.yaml && pass ||
  fail "the fine-tuning run's args.yaml does not record the adopted keys"
expect_error "rot_ch: 64 in the checkpoint, 16 here (the command line)" train "${ft[@]}" name=ft_bad rot_ch=16
expect_error "rot_frame: ray in the checkpoint, camera here" train "${ft[@]}" name=ft_bad2 rot_frame=camera
"$YK6D" train "${ft[@]}" name=ft_loose rot_ch=16 weights_strict=false >out 2>err && grep -q "kept from this run (weights_strict=false): rot_ch 16" err && pass ||
  fail "weights_strict=false with rot_ch=16: $(tail -3 err)"

# ---- bench train --batches: one run per batch, the fixed cost per step, training GFLOP/s against a GEMM probe; the
# training FLOPs per image are 3 x info --model's forward GFLOPs at the rect input (160 x 120 -> 128 x 96 at 128) ----
printf 'model: yk6d11n\nimgsz: 128\nbatch: 2\n' >bt.yaml
"$YK6D" bench train --config bt.yaml --batches 2,4 --images 4 --json "${gen[@]}" >bt.json 2>err || fail "bench train --batches: $(tail -3 err)"
"$YK6D" info --model yk6d11n --imgsz 128 --json >info128.json 2>err || fail "info --model --imgsz 128: $(cat err)"
expect_flops=$(awk -v g="$(scalar gflops info128.json)" 'BEGIN { printf "%.6f", 3 * g * 96 / 128 }')
in_range "$(scalar train_gflops_per_image bt.json)" "$(awk -v e="$expect_flops" 'BEGIN { print 0.99 * e }')" \
  "$(awk -v e="$expect_flops" 'BEGIN { print 1.01 * e }')" && pass || fail "train_gflops_per_image $(scalar train_gflops_per_image bt.json), expected $expect_flops"
[[ "$(scalar input bt.json)" == '"128x96"' ]] && pass || fail "bench train input $(scalar input bt.json)"
in_range "$(scalar gemm_peak_gflops_per_s bt.json)" 0.1 1000000 && pass || fail "no GEMM probe: $(tr -d ' \n' <bt.json | head -c 300)"
[[ $(grep -c '"s_per_step"' bt.json) -eq 3 ]] && grep -q '"fixed_s_per_step"' bt.json && pass || fail "bench train --batches 2,4: no sweep of two"
in_range "$(scalar fixed_s_per_step bt.json)" -1000 1000 && pass || fail "fixed_s_per_step is not a number: $(scalar fixed_s_per_step bt.json)"

# ---- bench predict: the predict path's stages on a rendered clip, against the network alone; the mean stages add
# up to the wall time per frame within 10% ----
"$YK6D" bench predict --frames 8 --iters 2 --imgsz 128 --json >bp.json 2>err || fail "bench predict: $(tail -3 err)"
for key in read_ms letterbox_ms network_ms heads_ms draw_ms encode_ms json_ms stages_sum_ms frame_ms fps latency_ms \
  sequential poses_only annotated live dropped latency_p90_ms poses_only_fps_over_network_rate annotated_fps_over_poses_only live_latency_over_network omp_wait_policy; do
  grep -q "\"$key\":" bp.json && pass || fail "bench predict --json has no '$key'"
done
# The sequential mode (the first): every stage on one thread, so they add up; the pipelined modes overlap them.
sums=$(grep -o '"stages_sum_ms": [0-9.e+-]*' bp.json | awk '{ print $2 }' | head -n1)
frames=$(grep -o '"frame_ms": [0-9.e+-]*' bp.json | awk '{ print $2 }' | head -n1)
paste <(echo "$sums") <(echo "$frames") | awk '{ if ($1 < 0.9 * $2 || $1 > 1.1 * $2) bad = 1; n++ } END { exit (n == 1 && !bad) ? 0 : 1 }' && pass ||
  fail "bench predict: the stages ($sums ms) do not add up to the frame times ($frames ms) within 10%"
[[ -z "${OMP_WAIT_POLICY:-}" ]] && { grep -q '"omp_wait_policy": "PASSIVE"' bp.json && pass || fail "bench predict without OMP_WAIT_POLICY should run PASSIVE"; }
[[ -z "${OMP_WAIT_POLICY:-}" && -z "${GOMP_SPINCOUNT:-}" ]] && { grep -q '"gomp_spincount": "3000"' bp.json && pass || fail "bench predict without GOMP_SPINCOUNT should spin 3000 before sleeping"; }
[[ -z "${OMP_WAIT_POLICY:-}" && -z "${GOMP_SPINCOUNT:-}" ]] && { grep -q '"gomp_spincount": "3000"' bt.json && pass || fail "bench train without GOMP_SPINCOUNT should spin 3000 before sleeping"; }
[[ -z "${OMP_WAIT_POLICY:-}" && -z "${OPENBLAS_NUM_THREADS:-}" ]] && { grep -q '"openblas_threads": "1"' bt.json && pass || fail "bench train without OPENBLAS_NUM_THREADS should run OpenBLAS on one thread"; }
grep -q '"idle_io": false' bp.json && grep -q '"network_after_ms":' bp.json && pass || fail "bench predict --json: no idle_io false or network_after_ms"
"$YK6D" bench predict --clip-size 640by480 >out 2>err
rc=$?
[[ $rc -eq 2 && $(wc -l <err) -eq 1 ]] && grep -q -- "--clip-size 640by480: expected WxH" err && pass || fail "bench predict --clip-size 640by480: rc $rc, $(cat err)"

# ---- negatives: object-free stream images in training, false positives and object-free photos in eval ---------
"$YK6D" train imgsz=64 batch=2 epochs=1 epoch_images=4 val_images=2 project=runs/train name=neg gen.negatives=0.5 "${gen[@]}" >out 2>err
rc=$?
[[ $rc -eq 0 ]] && pass || fail "train with gen.negatives=0.5 exited $rc: $(tail -3 err)"
head -n1 runs/train/neg/results.csv | grep -q "metrics/conf99,metrics/fp_per_img" && pass || fail "results.csv has no conf99 / fp_per_img"
# conf99 (column 20): the printed calibrated score, or -1 when validation found nothing to calibrate on.
conf99=$(tail -n1 runs/train/neg/results.csv | cut -d, -f20)
# (validation's line: the calibration at the end prints its own, for best.pt)
if grep -q "val: score keeping 99% of" err; then
  printed=$(grep "val: score keeping 99% of" err | grep -o "true detections [0-9.]*" | tail -n1 | awk '{print $3}')
  awk -v a="$conf99" -v b="$printed" 'BEGIN { d = a - b; exit !(d < 0.0006 && d > -0.0006) }' && pass || fail "conf99 $conf99 but printed $printed"
else
  [[ "$conf99" == "-1" ]] && pass || fail "nothing calibrated, yet conf99 is $conf99"
fi
"$YK6D" eval --weights runs/train/tiny/weights/best.pt --data data --overlays 0 --project runs/eval --name fp --json fp.json >out 2>err
grep -q '"false_positives"' fp.json && grep -q "false positives at score" out && pass || fail "eval --weights reports no false positives: $(cat out)"
# --negatives: the fraction of photos with a detection equals the count of photos predict finds something on, at
# the same threshold (the median of the highest scores, so that the count is neither 0 nor all).
photos=data/train_synt/000000/rgb
"$YK6D" eval --weights runs/train/tiny/weights/best.pt --negatives $photos --fp-conf 0 --json neg0.json >out 2>err ||
  fail "eval --negatives: $(cat err)"
med=$(tr -d ' \n' <neg0.json | grep -o '"max_score_median":[^,}]*' | sed 's/^"[^"]*"://')
"$YK6D" eval --weights runs/train/tiny/weights/best.pt --negatives $photos --fp-conf "$med" --json neg.json >out 2>err ||
  fail "eval --negatives --fp-conf $med: $(cat err)"
"$YK6D" predict --weights runs/train/tiny/weights/best.pt --camera data/camera.json --source $photos --conf "$med" \
  --project runs/predict --name neg >pout 2>err || fail "predict --conf $med: $(cat err)"
found=$(grep -c ": [1-9][0-9]* object(s)" pout)
counted=$(tr -d ' \n' <neg.json | grep -o '"images_with_detection":[^,}]*' | sed 's/^"[^"]*"://')
[[ "$found" -ge 1 && "$found" == "$counted" ]] && pass || fail "eval --negatives counts $counted images with a detection at $med, predict $found"
grep -q "object-free images" out && pass || fail "eval --negatives printed no summary: $(cat out)"
# Without --conf, predict takes the checkpoint's calibrated threshold.
"$YK6D" predict --weights runs/train/neg/weights/best.pt --camera data/camera.json --source $photos --project runs/predict --name cal \
  >/dev/null 2>err || fail "predict without --conf: $(cat err)"
# (A one-epoch run may have found nothing to calibrate on: then it says so and takes 0.25.)
if grep -Eq "\(the checkpoint's( calibrated threshold|, from its (validation|calibration) \()" err; then
  score=$(grep -o "detections from score [0-9.e-]*" err | awk '{print $4}')
  in_range "$score" 0 1 && pass || fail "predict's calibrated threshold is $score"
else
  grep -q "detections from score 0.25 (the checkpoint has no calibrated threshold)" err && pass || fail "predict's threshold: $(cat err)"
fi
mkdir -p nophotos badphotos && printf 'not a jpeg' >badphotos/a.jpg
expect_error "nophotos" eval --weights runs/train/tiny/weights/best.pt --negatives "$TMP/nophotos"
expect_error "badphotos/a.jpg" eval --weights runs/train/tiny/weights/best.pt --negatives "$TMP/badphotos"
expect_error "negatives" train gen.negatives=1.5 "${gen[@]}"
expect_error "negatives" generate --out never --count 1 negatives=-0.1
expect_error "--weights" eval --results obj.csv --negatives "$TMP/nophotos"
expect_error "--fp-conf" eval --weights runs/train/tiny/weights/best.pt --negatives $photos --fp-conf -0.5
expect_error "--data" eval --weights runs/train/tiny/weights/best.pt --negatives $photos --split test
expect_error "--conf, --pose, --depth and --overlays apply to --data" eval --weights runs/train/tiny/weights/best.pt --negatives $photos --conf 0.5
expect_error "--conf, --pose, --depth and --overlays apply to --data" eval --weights runs/train/tiny/weights/best.pt --negatives $photos --pose pnp
expect_error "--conf, --pose, --depth and --overlays apply to --data" eval --weights runs/train/tiny/weights/best.pt --negatives $photos --depth box

# ---- real data: a BOP folder as the training source; validation and eval --weights give the same figures --------
"$YK6D" train imgsz=64 batch=2 epochs=1 epoch_images=2 data=bop:data/train_synt val_data=bop:data/train_synt bg_replace=0.5 \
  project=runs/train name=bop "${gen[@]}" >out 2>err
rc=$?
[[ $rc -eq 0 ]] && pass || fail "train on a BOP folder exited $rc: $(tail -3 err)"
grep -q "data: bop:data/train_synt 100% (3 images)" err && pass || fail "train header does not name the BOP source: $(head -3 err)"
"$YK6D" eval --weights runs/train/bop/weights/best.pt --data data --visib-min 0.1 --project runs/eval --name bop --json evalbop.json >out 2>err
rc=$?
[[ $rc -eq 0 ]] && pass || fail "eval of the BOP run exited $rc: $(tail -3 err)"
# results.csv columns 11-15: add_s_01d, proj2d_5px, cm5deg5, rot_err_med_deg, trans_err_med_mm
row=$(tail -n1 runs/train/bop/results.csv)
mean=$(tr -d ' \n' <evalbop.json | grep -o '"mean":{[^}]*}')
col=11
for k in add_s_01d proj2d_5px cm5deg5 rot_err_med_deg trans_err_med_mm; do
  v=$(cut -d, -f$col <<<"$row")
  e=$(grep -o "\"$k\":[^,}]*" <<<"$mean" | sed 's/^"[^"]*"://')
  in_range "$v" -1e12 1e12 && in_range "$e" -1e12 1e12 && awk -v a="$v" -v b="$e" 'BEGIN { d = a - b; if (d < 0) d = -d; s = (b < 0 ? -b : b); exit !(d <= 1e-4 * (s > 1 ? s : 1)) }' && pass ||
    fail "validation $k $v but eval --weights $e"
  col=$((col + 1))
done
# Fine-tuning from that run; another scale is an error naming the checkpoint.
"$YK6D" train imgsz=64 batch=2 epochs=1 epoch_images=2 data=bop:data/train_synt val_images=0 weights=runs/train/bop/weights/last.pt \
  project=runs/train name=ft "${gen[@]}" >out 2>err && pass || fail "fine-tuning exited non-zero: $(tail -3 err)"
grep -q "tensors copied" err && pass || fail "fine-tuning did not report the weights it took: $(head -3 err)"
expect_error "runs/train/bop/weights/last.pt" train model=yk6d11s data=bop:data/train_synt weights=runs/train/bop/weights/last.pt "${gen[@]}"
# Bad BOP input: one line naming the file, exit 2.
mkdir -p nocam nogt
cp -r data/models data/camera.json nocam/ && cp -r data/train_synt nocam/ && rm nocam/train_synt/000000/scene_camera.json
cp -r data/models data/camera.json nogt/ && cp -r data/train_synt nogt/ && rm nogt/train_synt/000000/scene_gt.json
expect_error "nocam/train_synt/000000/scene_camera.json" train data=bop:nocam/train_synt "${gen[@]}"
expect_error "nogt/train_synt/000000/scene_gt.json" train data=bop:nogt/train_synt "${gen[@]}"
expect_error "object 99" train data=bop:data/train_synt objects=99 "${gen[@]}"
printf '0 0\n4 4\n' >list.txt
expect_error "$TMP/list.txt" train data=bop:data/train_synt images="$TMP/list.txt" "${gen[@]}"
expect_error "$TMP/list.txt" train data=bop:data/train_synt val_data=bop:data/train_synt val_list="$TMP/list.txt" "${gen[@]}"
"$YK6D" check-labels nocam >out 2>err
rc=$?
[[ $rc -eq 1 ]] && grep -q "scene_camera.json: missing" out && pass || fail "check-labels on a split without scene_camera.json: exit $rc, $(grep -i fail out | head -2)"
# An image that cannot be decoded, a mask of another size: the run stops with exit 2, its last line naming the file.
expect_last_error() {
  local needle=$1
  shift
  "$YK6D" "$@" >"$TMP/out" 2>"$TMP/err"
  local rc=$? last
  last=$(tail -n1 "$TMP/err")
  if [[ $rc -ne 2 ]]; then fail "'yk6d $*' exited with $rc, expected 2 ($(tail -2 "$TMP/err"))"
  elif ! grep -qF -- "$needle" <<<"$last"; then fail "'yk6d $*' last line does not name '$needle': $last"
  elif grep -qiE "terminate|segmentation|abort" "$TMP/err"; then fail "'yk6d $*' crashed: $last"
  else pass; fi
}
cp -r data badimg && printf 'not a jpeg' >badimg/train_synt/000000/rgb/000001.jpg
expect_last_error "badimg/train_synt/000000/rgb/000001.jpg" train imgsz=64 batch=3 epochs=1 epoch_images=3 val_images=0 data=bop:badimg/train_synt "${gen[@]}"
"$YK6D" generate --out small --count 1 --seed 5 width=80 height=60 fx=71.5 fy=71.7 cx=40 cy=30 d_min=0.3 d_max=0.5 renderers=1 >/dev/null 2>&1 ||
  fail "generate (small)"
cp -r data badmask && cp small/train_synt/000000/mask_visib/000000_000000.png badmask/train_synt/000000/mask_visib/000002_000000.png
expect_last_error "badmask/train_synt/000000/mask_visib/000002_000000.png" train imgsz=64 batch=3 epochs=1 epoch_images=3 val_images=0 \
  data=bop:badmask/train_synt "${gen[@]}"

# ---- bad input -------------------------------------------------------------------------------------------------
expect_error nonsense train nonsense=1
expect_error imgsz train imgsz=100
expect_error Lion train optimizer=Lion
expect_error tpu train device=tpu
expect_error "memory_format" train memory_format=nhwc
expect_error "$TMP/none.pt" eval --weights "$TMP/none.pt" --data data
mkdir -p nomodels/train_synt && cp -r data/train_synt/000000 nomodels/train_synt/
expect_error "nomodels/models/models_info.json" eval --weights runs/train/tiny/weights/best.pt --data nomodels
printf 'not a checkpoint' >junk.pt
expect_error junk.pt eval --weights junk.pt --data data
expect_error "do not match" eval --weights runs/train/tiny/weights/best.pt --model yk6d11s --data data
expect_error "--camera" predict --weights runs/train/tiny/weights/best.pt --camera 1,2,3 --source data
expect_error "$TMP/nofolder" predict --weights runs/train/tiny/weights/best.pt --camera data/camera.json --source "$TMP/nofolder"
expect_error "best.pt" train --resume runs/train/tiny/weights/best.pt
printf 'scene_id,im_id,obj_id,score,R,t,time\n0,0,99,1,1 0 0 0 1 0 0 0 1,0 0 500,0.1\n' >obj99.csv
expect_error "object 99" eval --results obj99.csv --data data

# A NaN loss: exit 2, the last line is the error naming the iteration and the checkpoint, which exists.
YK6D_FAULT_NAN_LOSS_AT=0 "$YK6D" train imgsz=64 batch=2 epochs=1 epoch_images=2 val_images=1 project=runs/train name=nan "${gen[@]}" >out 2>err
rc=$?
last=$(tail -n1 err)
[[ $rc -eq 2 ]] && pass || fail "NaN loss: exit $rc, expected 2"
grep -q "non-finite loss at iteration 0" <<<"$last" && grep -qF "runs/train/nan/weights/last.pt" <<<"$last" && pass || fail "NaN loss error: $last"
[[ -s runs/train/nan/weights/last.pt ]] && pass || fail "NaN loss: no checkpoint"

# A full disk while a checkpoint is written (a 20 MB file-size limit, SIGXFSZ ignored so write() fails with
# EFBIG; init.pt, 12 MB, fits, last.pt does not): exit 2, the last line names last.pt and the failed write, and
# no temporary or lock is left behind. LibTorch's own file writer aborted the process here.
(
  trap "" XFSZ
  ulimit -f 20000
  "$YK6D" train imgsz=64 batch=2 epochs=1 epoch_images=2 val_images=1 project=runs/train name=full "${gen[@]}" >out 2>err
  echo $? >rc
)
rc=$(cat rc)
last=$(tail -n1 err)
[[ $rc -eq 2 ]] && pass || fail "full disk: exit $rc, expected 2: $(grep -v '^frame' err | tail -3)"
grep -qF "runs/train/full/weights/last.pt: write failed" <<<"$last" && pass || fail "full disk error: $last"
leftover=$(find runs/train/full -name '*.tmp.*' -o -name '.yk6d_train.lock')
[[ -z $leftover && -s runs/train/full/weights/init.pt ]] && pass || fail "full disk left: ${leftover:-no init.pt}"

if [[ $failures -ne 0 ]]; then echo "cli_train_test: $failures failed, $checks passed" >&2; exit 1; fi
echo "cli_train_test: all $checks checks passed"
