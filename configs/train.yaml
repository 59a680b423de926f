# yk6d train: Yolo-Key-6D training. Every key can be overridden on the command line as key=value; generator
# keys as gen.KEY=value (see configs/generate.yaml). Lengths in metres, angles in degrees.

# --- data and model
model: yk6d11n                 # model config: bundled name (configs/models; scale letter after yk6d11) or YAML path
data: stream                   # sources: stream and/or bop:SPLIT_DIR, each with an optional @WEIGHT, comma-separated (or a YAML list of {source, weight, objects, images}); equal shares by default
generate: ""                   # generator config YAML for the stream and for the augmentation keys ("" = configs/generate.yaml)
objects: []                    # classes as BOP obj_ids (e.g. [5]: a per-object model); [] = every object of the sources
names: {}                      # obj_id: display name (overlays, reports); default obj_XXXXXX or the model's name
symmetric: []                  # obj_ids that must have symmetries in models_info.json (a check for recipes)
images: ""                     # BOP sources: file of "scene_id im_id" lines to train on ("" = every image showing an object)
bg_replace: 0.0                # BOP sources: probability of replacing the pixels outside the objects' visible masks with a photo from gen.backgrounds
bop_negatives: false           # BOP sources: also train on their images that show none of the learnt objects (negatives); only for splits that annotate every object they show (LINEMOD's test does not)
d_min: 0                       # depth range of sigma, metres (0 and 0: from the sources: the stream's gen.d_min/d_max, a BOP split's GT depths)
d_max: 0
rot_frame: camera              # rotation head's frame: camera (the paper's R_m2c) or ray (relative to the ray through the object's centre, allocentric)
depth_norm: none               # sigma encodes t_z (none, the paper's) or t_z x f_ref / f_eff (focal: independent of focal length and imgsz)
f_ref: 0                       # depth_norm focal: reference focal length in input pixels (0 = the first source's at imgsz)
planar_twin: false             # flat objects (box's thin side < 0.1 x its longest): the rotation loss takes the nearer of the pose's two planar twins, decoding picks one by the keypoints (docs/suite.md)
train_images: 0                # stream: 0 = endless fresh images; N > 0 = cycle over the first N (a fixed set)
stream_reuse: 1                # stream: each render trains this many times, each under a fresh augmentation draw (1 = every image a new render; docs/experiments.md, issue 41)
val_images: 64                 # held-out stream images generated once at start (no augmentation, no procedural backgrounds or distractors), scored each epoch (when data has the stream and val_data is "")
val_set: heldout               # heldout (fresh images, another seed) or train (the fixed set: does the run fit it?)
val_data: ""                   # bop:SPLIT_DIR: validate on a BOP split instead of stream images
val_list: ""                   # with val_data: file of "scene_id im_id" lines to validate on ("" = every image showing an object)
imgsz: 640                     # network input side, pixels (multiple of 32); images are letterboxed
rect: true                     # pad each side only to a multiple of 32 (320 x 240 at 256 trains as 256 x 192, a quarter less compute) instead of to imgsz x imgsz; predict does the same
visib_min: 0.1                 # instances less visible than this are neither targets nor scored
calib_visib: 0.5               # score calibration (predict's default conf): keep 99% of the detections of instances at least this visible (and visib_min)
calib_images: 1000             # stream: at the end, best.pt's threshold is recalibrated on this many held-out images with one target each (0 = keep validation's); 200 left its 99% score anywhere in 0.002-0.62 across seeds (docs/experiments.md)
kpt: true                      # keypoint head (false = the paper's ablation without it)
rot_ch: -1                     # rotation branch's hidden channels (-1 = the model YAML's rot_ch; 0 = automatic, 16 for yk6d11n)
depth_ch: -1                   # depth (sigma) branch's hidden channels (-1 = the model YAML's depth_ch; 0 = automatic, 16 for yk6d11n)
weights: ""                    # start from this checkpoint's weights (fine-tuning); classes matched by obj_id
weights_strict: true           # false: layers whose shape differs (another scale or class set) start afresh instead of failing
weights_classes: true          # false: every class row (and the class branch) starts afresh and the class sets need not match: a start trained on other objects (scripts/pretrain.sh)

# --- schedule
epochs: 30                     # epochs
epoch_images: 2000             # images per epoch
batch: 16                      # images per batch
time: 0                        # minutes; > 0 stops after the epoch that passes this (checkpoint kept)
optimizer: AdamW               # AdamW or SGD
lr0: 0.002                     # initial learning rate
lrf: 0.01                      # final learning rate = lr0 x lrf
cos_lr: true                   # cosine decay (false: linear)
momentum: 0.937                # SGD momentum / Adam beta1
weight_decay: 0.0005           # on convolution weights (not on biases and norms)
warmup_epochs: 1.0             # linear learning-rate warm-up (epochs, may be fractional)
grad_clip: 10.0                # max gradient norm
ema: true                      # exponential moving average of the weights (validated and saved as best)
flat_params: true              # parameters, gradients, optimiser moments and the EMA as views into flat buffers: a few vectorised operations per step, not one per tensor; false = torch::optim per tensor (same arithmetic)
ema_decay: 0.9999              # EMA decay, ramped as decay (1 - exp(-updates / ema_tau))
ema_tau: 2000
seed: 0                        # seeds torch and the generator

# --- loss weights (lambda) and options
box: 7.5                       # CIoU
cls: 0.5                       # class BCE
dfl: 1.5                       # distribution focal loss
rot: 1.0                       # geodesic rotation loss (radians)
rot_raw: 0.0                   # squared distance of the rotation head's raw 3x3 to the target rotation (holds its scale, so the SVD's gradient does not fade); 0 = off, the paper's
depth: 5.0                     # depth (sigma) loss
depth_loss: smooth_l1          # smooth_l1 (the paper's: SmoothL1, beta 1, on sigma) or bce (BCE on sigma's logit: no sigmoid damping near d_min and d_max)
kp: 1.0                        # visibility-weighted keypoint loss
kobj: 1.0                      # keypoint visibility BCE
sym_min: true                  # rotation loss: minimum over the object's symmetries
sym_targets: canonical         # symmetric objects: canonical (R and keypoint targets from the view-fixed equivalent pose, docs/symmetry.md) or raw (the GT pose as rendered)
sym_hints: false               # also treat an asset's near-symmetries (models.json symmetry_hint, e.g. woodToy's half turn) as symmetries in training; scoring stays strict
kp_mask: inside                # keypoints in the loss: inside (in the image) or visible (not occluded)
topk: 10                       # task-aligned assignment: positives per object
cls_loss: bce                  # class loss: bce (Ultralytics) or qfl (GFL's quality focal loss: BCE x |target - score|^2, easy anchors weigh less)
cls_target: iou                # class target of each object's best anchor: iou (Ultralytics: the score grades the box too) or one (a presence score)
tal_alpha: 0.5                 # alignment = score^alpha x IoU^beta
tal_beta: 6.0

# --- validation and prediction
conf: 0.25                     # minimum score of the detections drawn in val_pred.jpg (scores take the best detection, however unsure)
iou: 0.7                       # NMS IoU
max_det: 100                   # detections per image
overlays: 8                    # validation images drawn with 3D boxes each epoch

# --- run
project: runs/train            # runs go to PROJECT/NAME
name: exp                      # run name (exp, exp2, ... when taken, unless exist_ok)
exist_ok: false
device: auto                   # auto (CUDA if this LibTorch has it and a GPU is visible), cpu, cuda or cuda:N
memory_format: auto            # weights' and activations' layout: auto (channels-last on the CPU: oneDNN's NHWC kernels, ~15% more images/s; contiguous on a GPU), contiguous or channels-last
threads: 0                     # LibTorch threads (0 = number of cores)
workers: 1                     # generator CPU workers for the stream
dist_timeout: 600              # seconds; data-parallel (WORLD_SIZE > 1): rendezvous and each collective, so a silent rank ends the run
dist_bucket_mb: 0              # data-parallel: 0 = one gradient all-reduce after backward (faster with ranks sharing one machine's cores), in place on the flat gradient buffers with flat_params; N = N-MiB buckets, each summed while backward goes on (for ranks on separate machines)
freeze_bn: false               # BatchNorm on its running statistics while training (small batches; the exact data-parallel test)
gen: []                        # generator keys for the stream, as a list of KEY=value (configs/generate.yaml); on the command line gen.KEY=value
