# The stream of the pretrained start (scripts/pretrain.sh, docs/experiments.md): the fetched CC0 models that are
# not in the bundled pack, each scaled to a 20 cm diameter, from every view, in the demo's camera (320 x 240,
# LINEMOD's Kinect halved) at the demo's depths, over the bundled backgrounds only (the fetched photographs stay
# object-free photos nothing trained on). scripts/pretrain.sh sets assets (the fetch-assets cache) and objects.
# Keys as configs/generate.yaml.
width: 320
height: 240
fx: 286.2057
fy: 286.7852
cx: 162.3806                   # (325.2611 + 0.5) / 2 - 0.5: the half-pixel convention
cy: 120.7745
d_min: 0.25
d_max: 0.55
rotation: uniform              # furniture has no preferred view here: all of SO(3)
target_size: 0.2               # metres: a sofa and a cup alike, so depth is learnt from tabletop-sized objects
backgrounds: assets/backgrounds  # the bundled photos, not the cache's (those are the held-out negatives)
distractors_per_image: 2       # the bundled pack's distractors (configs/generate.yaml), never woodToy
renderers: 1
