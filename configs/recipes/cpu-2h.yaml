# cpu-2h: the demo's object and views (configs/demo/generate.yaml, woodToy) trained for 2 hours on 2 CPU cores.
# The demo's recipe (configs/demo/train.yaml) with the BCE depth loss and a 4x wider depth branch, run 4.5x longer: 90 epochs x 960 stream images, 47-64 s each on
# 2 cores with validation, depending on the machine (docs/experiments.md, issue 10), so 70-96 minutes.
# time: 118 stops it after the epoch that passes 118 minutes on a slower machine. Keys as configs/train.yaml.
model: yk6d11n
generate: configs/demo/generate.yaml
imgsz: 256
batch: 16
epochs: 90
epoch_images: 960
val_images: 64
warmup_epochs: 0.5
lr0: 0.003
rot: 2.0
depth: 20.0
depth_loss: bce                # BCE on sigma's logit: ADD(-S) 0.695 against 0.670 with the paper's SmoothL1 (docs/experiments.md)
time: 118
rot_frame: ray                 # rotation relative to the ray through the object (allocentric)
depth_norm: focal              # as the demo: depth that holds on another camera
rot_ch: 64                     # rotation branch 4x the automatic width: 12.4 deg median against 15.6 (docs/experiments.md)
depth_ch: 64                   # depth branch 4x the automatic width: ADD(-S) 0.760 against 0.695 (docs/experiments.md)
gen: [targets_per_image=3]     # three woodToys per stream image
name: cpu-2h
