# The pretrained start (issue 10 item 9): yk6d11n trained once on a stream of the 159 fetched CC0 models outside
# the bundled pack (configs/recipes/pretrain_generate.yaml), as a start for per-object runs
# (weights=runs/pretrain/yk6d11n-stream.pt weights_classes=false). Made by scripts/pretrain.sh, which fills in
# the objects and exports the last EMA weights; 50 epochs took 73 minutes on 2 cores. On the demo recipe at 20 epochs
# it bought nothing, so the demo does not use it (docs/experiments.md, "A pretrained start"). The demo's network
# and branch widths (a start must have the same shapes); no calibration. Keys as configs/train.yaml.
model: yk6d11n
generate: configs/recipes/pretrain_generate.yaml
imgsz: 256
batch: 16
epochs: 50
epoch_images: 960
val_images: 64
calib_images: 0
warmup_epochs: 0.5
lr0: 0.003
rot: 2.0
depth: 20.0
rot_frame: ray                 # as the demo: the rotation branch transfers only in the same frame
depth_norm: focal              # as the demo: fine-tuning takes the checkpoint's coding
rot_ch: 64                     # as the demo: the same shapes
gen: [targets_per_image=3]     # three objects per image, drawn from all of them
name: pretrain
