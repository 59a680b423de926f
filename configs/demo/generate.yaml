# Demo scenes (scripts/demo.sh): woodToy seen from the upper hemisphere, as LINEMOD's turntable views, at
# 0.3-0.7 m, in 320 x 240 images (LINEMOD's Kinect intrinsics halved). Keys as configs/generate.yaml.
width: 320
height: 240
fx: 286.2057
fy: 286.7852
cx: 162.3806                   # (325.2611 + 0.5) / 2 - 0.5: the half-pixel convention
cy: 120.7745
d_min: 0.3
d_max: 0.7
rotation: view_sphere
elevation_min: 10
elevation_max: 80
inplane_max: 30
distractors_per_image: 2
renderers: 1
