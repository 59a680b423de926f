# Yolo-Key-6D on YOLO11: backbone + PAN neck as Ultralytics' yolo11.yaml, with the 6D head on P3-P5.
# Name a scale by file name: yk6d11n.yaml uses scale n (also: yk6d train model=yk6d11s).

nc: 1            # classes (objects); the trainer sets it from the data's object list
kpt: true        # keypoint head (9 x (x, y, visibility)); false = the paper's no-keypoint ablation
reg_max: 16      # DFL bins per box side
rot_ch: 0        # rotation branch's hidden channels (0 = max(P3 channels / 4, 9): 16 for scale n)
depth_ch: 0      # depth (sigma) branch's hidden channels (0 = max(P3 channels / 4, 1): 16 for scale n)
scales:          # [depth, width, max_channels]
  n: [0.50, 0.25, 1024]
  s: [0.50, 0.50, 1024]
  m: [0.50, 1.00, 512]

# [from, repeats, module, args]
backbone:
  - [-1, 1, Conv, [64, 3, 2]]            # 0-P1/2
  - [-1, 1, Conv, [128, 3, 2]]           # 1-P2/4
  - [-1, 2, C3k2, [256, False, 0.25]]
  - [-1, 1, Conv, [256, 3, 2]]           # 3-P3/8
  - [-1, 2, C3k2, [512, False, 0.25]]
  - [-1, 1, Conv, [512, 3, 2]]           # 5-P4/16
  - [-1, 2, C3k2, [512, True]]
  - [-1, 1, Conv, [1024, 3, 2]]          # 7-P5/32
  - [-1, 2, C3k2, [1024, True]]
  - [-1, 1, SPPF, [1024, 5]]             # 9
  - [-1, 2, C2PSA, [1024]]               # 10

head:
  - [-1, 1, nn.Upsample, [None, 2, "nearest"]]
  - [[-1, 6], 1, Concat, [1]]            # cat backbone P4
  - [-1, 2, C3k2, [512, False]]          # 13
  - [-1, 1, nn.Upsample, [None, 2, "nearest"]]
  - [[-1, 4], 1, Concat, [1]]            # cat backbone P3
  - [-1, 2, C3k2, [256, False]]          # 16 (P3/8-small)
  - [-1, 1, Conv, [256, 3, 2]]
  - [[-1, 13], 1, Concat, [1]]           # cat head P4
  - [-1, 2, C3k2, [512, False]]          # 19 (P4/16-medium)
  - [-1, 1, Conv, [512, 3, 2]]
  - [[-1, 10], 1, Concat, [1]]           # cat head P5
  - [-1, 2, C3k2, [1024, True]]          # 22 (P5/32-large)
  - [[16, 19, 22], 1, Pose6D, [nc]]      # box + class, rotation 9D, depth sigma, keypoints
