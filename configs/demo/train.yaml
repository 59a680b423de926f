# Demo training (scripts/demo.sh): yk6d11n on the stream of configs/demo/generate.yaml, sized to finish in about
# 16 minutes on 2 CPU cores (time: 16 stops it after the epoch that passes 16 minutes on a slower machine).
# Six changes from the paper's recipe, each measured in docs/experiments.md (issues 10, 40 and 41): five target
# instances per image, the rotation head in the ray frame, a 4x wider rotation branch, each stream render used
# twice, batch 8, and sigma normalised by the focal length (depth_norm: focal). Keys as configs/train.yaml.
model: yk6d11n
generate: configs/demo/generate.yaml
imgsz: 256
batch: 8                       # twice the optimiser steps of 16 for 0.82x its images/s (one-thread OpenBLAS, a short OpenMP spin): validation ADD(-S) 0.487 against 0.459
epochs: 30                     # 16 minutes: 20, 22 (channels-last, passive OpenMP wait), 25 (rect letterbox), 23 (five targets), 33 (flat parameters, stream_reuse 2), 30 (batch 8)
stream_reuse: 2                # each render trains twice, freshly augmented: 1.145x the images/s (docs/experiments.md, issue 41)
epoch_images: 960
val_images: 64
warmup_epochs: 0.5
lr0: 0.003
rot: 2.0
depth: 20.0
time: 16
rot_frame: ray                 # rotation relative to the ray through the object (allocentric); camera = the paper's
depth_norm: focal              # sigma reads the look, t_z x f_ref / f_eff: the same numbers on the training camera, right on another (docs/experiments.md)
rot_ch: 64                     # rotation branch 4x the automatic width: 12.4 deg median against 15.6 (docs/experiments.md)
gen: [targets_per_image=0]     # automatic (configs/generate.yaml): five woodToys per stream image, 5x the pose supervision per forward pass
name: demo
