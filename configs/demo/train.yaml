# Demo training (scripts/demo.sh): yk6d11n on the stream of configs/demo/generate.yaml, sized to finish in about
# 15 minutes on 2 CPU cores (time: 16 stops it after the epoch that passes 16 minutes). Keys as configs/train.yaml.
model: yk6d11n
generate: configs/demo/generate.yaml
imgsz: 256
batch: 16
epochs: 20
epoch_images: 960
val_images: 64
warmup_epochs: 0.5
lr0: 0.003
rot: 2.0
depth: 20.0
time: 16
name: demo
