# Demo training (scripts/demo.sh): yk6d11n on the stream of configs/demo/generate.yaml, sized to finish in about
# 15 minutes on 2 CPU cores. Keys as configs/train.yaml.
model: yk6d11n
generate: configs/demo/generate.yaml
imgsz: 320
batch: 16
epochs: 16
epoch_images: 960
val_images: 64
warmup_epochs: 0.5
time: 16
name: demo
