# Demo scenes (scripts/demo.sh): woodToy seen from the upper front quarter-sphere at 0.25-0.55 m, in 320 x 240
# images (LINEMOD's Kinect intrinsics halved). woodToy is nearly symmetric under a half turn about its vertical
# axis (front and back differ only in small details), so the azimuth stays within +-90 deg: the object faces the
# camera, as parts on a conveyor do. Keys as configs/generate.yaml.
width: 320
height: 240
fx: 286.2057
fy: 286.7852
cx: 162.3806                   # (325.2611 + 0.5) / 2 - 0.5: the half-pixel convention
cy: 120.7745
d_min: 0.25
d_max: 0.55
rotation: view_sphere
elevation_min: 10
elevation_max: 80
inplane_max: 30
azimuth_min: -90
azimuth_max: 90
distractors_per_image: 2
renderers: 1
