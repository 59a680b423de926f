# yk6d generate: synthetic BOP dataset / training stream. Every key can be overridden on the command line as
# key=value (lists as a,b,c). Lengths in metres, angles in degrees, image sizes in pixels.

# --- objects
assets: ""                     # asset folder with models/models.json ("" = the bundled assets/)
objects: [woodToy]             # target objects: asset names or mesh paths (a path may end in :mm, :cm or :m)
obj_ids: []                    # BOP obj_id of each target object (default 1, 2, ... in the order above)
distractors: [tetrapak, iphone, kalender, teddyBear, kitchenaid, mamadeira, desklamp]  # pool drawn from; [] for none
targets_per_image: 1           # target instances per image (drawn from objects, uniformly); 0 = automatic: as many as fit 35% of the image (1..5), one covering its 3D box's largest face at the mean depth
target_size: 0.0               # > 0: every target model scaled to this diameter (m), as for a start trained on many objects; 0 = real size
distractors_per_image: 2       # distractor instances per image
negatives: 0.0                 # fraction of images without any target (distractors and background only): the network learns absence

# --- camera (defaults: LINEMOD's Kinect)
width: 640                     # image width
height: 480                    # image height
fx: 572.4114                   # focal length x (pixels)
fy: 573.57043                  # focal length y (pixels)
cx: 325.2611                   # principal point x (pixels, pixel centres at integers)
cy: 242.04899                  # principal point y
k_jitter: 0.0                  # per image: fx, fy scaled by 1 +- k_jitter; cx, cy moved by +- k_jitter x size

# --- poses
d_min: 0                       # nearest target depth t_z (also sigma = 0); 0 = automatic: the largest target spans 60% of the shorter image side
d_max: 0                       # farthest target depth t_z (sigma = 1); 0 = automatic: the smallest target spans 25% of it (targets of very different sizes: both bounds from their geometric mean)
views: custom                  # how the object is seen, a preset of the five keys below: upright (on a table: view_sphere, elevation 10..80, azimuth -180..180, inplane 30), handheld (the half-sphere in front of the model's largest face, see view_axis: view_sphere, elevation -90..90, azimuth -90..90, inplane 180), any (uniform); custom: the keys as set
rotation: uniform              # uniform: Haar-uniform on SO(3); view_sphere: camera on a sphere + in-plane angle
view_axis: auto                # view_sphere: the model axis at the sphere's front (azimuth 0, elevation 0): auto (handheld: the 3D box's thinnest axis, a board's face; else +z), +x, -x, +y, -y, +z, -z
elevation_min: -90             # view_sphere: lowest camera elevation above the model's x-z plane
elevation_max: 90              # view_sphere: highest camera elevation
inplane_max: 180               # view_sphere: in-plane angle drawn from +- this
azimuth_min: -180              # view_sphere: camera azimuth about the model's y axis (0 = on its +z side)
azimuth_max: 180               #   narrow it for objects that arrive facing one way (and for near-symmetric ones)
margin: 0.05                   # target centres stay inside the image by this fraction of its width/height
distractor_d_min: 0.3          # distractor depth range (may be nearer than targets: occluders)
distractor_d_max: 1.5
distractor_margin: -0.1        # negative: distractors may sit partly outside the image
distractor_size_min: 0.05      # distractors are scaled to a diameter drawn from [min, max] metres
distractor_size_max: 0.25      # 0 = keep their real size
distractor_max_triangles: 6000 # larger distractor meshes are simplified to about this many (0 = never)
distractor_primitives: 0       # procedural distractors per image: boxes, cylinders, cones, ellipsoids in random proportions, textured with background crops or procedural textures, sized and placed as distractors
primitive_pool: 32             # how many distinct procedural distractors (made once per seed) those are drawn from
decoys: 0                      # per image: a target's shape re-skinned with a background crop or procedural texture (8 skins per target, made once per seed), placed like a target but unlabelled (shape alone is not the object)
distractor_assets: ""          # asset folder (models/models.json, e.g. scripts/fetch-assets' cache) whose every model but the targets joins the distractor pool; training images only (validation and calibration keep `distractors`)

# --- lights and materials
lights_min: 1                  # point lights per image, at least
lights_max: 4                  # at most (<= 8)
light_distance_min: 0.5        # light distance from the camera
light_distance_max: 2.0
light_intensity_min: 0.3
light_intensity_max: 1.0
light_color_jitter: 0.15       # rgb of each light: 1 +- this
ambient_min: 0.1               # ambient light level
ambient_max: 0.4
material_jitter: 0.15          # per instance: diffuse gain 1 +- this (per channel)
specular_min: 0.3              # per instance: specular gain range
specular_max: 1.5

# --- background
backgrounds: ""                # folder of images, searched recursively ("" = the bundled assets/backgrounds)
background_cache: 256          # decoded background images kept in memory
background_crop_min: 0.5       # random crop: side at least this fraction of the largest crop of the image's aspect
background_procedural: 0.0     # fraction of images over a procedural texture (colour fields, grain, stripes, shapes) instead of a photo: more kinds of not-the-object than the photo folder holds

# --- augmentations (the paper's, on the composited image)
hsv_h: 0.015                   # hue gain (fraction of the hue circle), as Ultralytics
hsv_s: 0.7                     # saturation gain
hsv_v: 0.4                     # value gain
inplane_rotation: 0.0          # image turned by theta in +- this about the principal axis (H = K Rz K^-1): a rendered scene turns its objects and lights (exact, background upright), a BOP image is warped
zoom: 0.0                      # image scaled by z in [1/(1+zoom), 1+zoom] (log-uniform) about a random point: K' = A K, the pose is unchanged
blur_prob: 0.1                 # probability of a Gaussian blur
blur_sigma_max: 1.2            # blur sigma (pixels) drawn from (0, this]
noise_std: 2.0                 # Gaussian pixel noise (0..255 scale); 0 = off

# --- labels and output
visib_tolerance: 0.01          # keypoint occluded when the surface at its pixel is nearer by more than this
split: train_synt              # BOP split folder name
images_per_scene: 1000         # images per scene folder (BOP: at most 1000); shards split by scene
jpeg_quality: 95               # rgb/ JPEG quality; 0 = PNG
depth_scale: 0.1               # depth PNG unit in mm (0.1 mm steps, up to 6.5 m)
threads: 0                     # CPU worker threads (0 = number of cores)
renderers: 2                   # Vulkan renderers fed in parallel (lavapipe runs each one's geometry on one thread)
nice: 0                        # Linux nice of the render, label and loader threads (0..19): > 0 lets a training's own threads go first
device: auto                   # Vulkan device: auto (a GPU if any, else lavapipe), cpu, gpu, or part of its name
