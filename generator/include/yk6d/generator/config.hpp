// Generator configuration: configs/generate.yaml documents every key (its defaults are compiled in), a user
// YAML file overrides some, and key=value arguments override those.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"

namespace yk6d::generator {

struct GeneratorConfig {
  // objects
  std::string assets;
  std::vector<std::string> objects{"woodToy"};
  std::vector<int> obj_ids;
  std::vector<std::string> distractors{"tetrapak", "iphone", "kalender", "teddyBear", "kitchenaid", "mamadeira", "desklamp"};
  int targets_per_image = 1;  // 0 = automatic from the image share one instance covers (resolveTargetsPerImage)
  double target_size = 0.0;  // > 0: every target model scaled to this diameter (metres); 0 keeps real sizes
  int distractors_per_image = 2;
  double negatives = 0.0;  // fraction of images drawn without targets (distractors and background only)
  // camera
  int width = 640, height = 480;
  double fx = 572.4114, fy = 573.57043, cx = 325.2611, cy = 242.04899;
  double k_jitter = 0.0;
  // poses
  double d_min = 0, d_max = 0;  // target depth t_z (m); 0 = automatic from the targets' size and the camera (resolveDepthRange)
  std::string views = "custom";  // upright | handheld | any: a preset of the five keys below (applyViews); custom: those keys
  std::string rotation = "uniform";
  // view_sphere: the model axis that faces the sphere's front (its +z, azimuth 0): auto (handheld: the 3D box's
  // thinnest axis, a board's face; otherwise +z), or +x, -x, +y, -y, +z, -z
  std::string view_axis = "auto";
  double elevation_min = -90, elevation_max = 90, inplane_max = 180;
  double azimuth_min = -180, azimuth_max = 180;  // view_sphere: camera azimuth about the model's y axis (0 = +z side)
  double margin = 0.05;
  double distractor_d_min = 0.3, distractor_d_max = 1.5, distractor_margin = -0.1;
  double distractor_size_min = 0.05, distractor_size_max = 0.25;
  int distractor_max_triangles = 6000;
  int distractor_primitives = 0;  // procedural distractors per image (boxes, cylinders, cones, ellipsoids)
  std::string distractor_assets;  // asset folder (models/models.json) whose models, but the targets, join the
                                  // distractor pool in training images ("" = none)
  int primitive_pool = 32;        // distinct procedural distractors (shape, proportions, texture) drawn from
  int decoys = 0;                 // per image: a target's shape in another skin (photo crop or procedural
                                  // texture; 8 per target), placed like a target, unlabelled: shape alone is not the object
  // lights and materials
  int lights_min = 1, lights_max = 4;
  double light_distance_min = 0.5, light_distance_max = 2.0;
  double light_intensity_min = 0.3, light_intensity_max = 1.0, light_color_jitter = 0.15;
  double ambient_min = 0.1, ambient_max = 0.4;
  double material_jitter = 0.15, specular_min = 0.3, specular_max = 1.5;
  // background
  std::string backgrounds;
  int background_cache = 256;
  double background_crop_min = 0.5;
  double background_procedural = 0.0;  // fraction of images over a procedural texture instead of a photo
  // augmentations
  double hsv_h = 0.015, hsv_s = 0.7, hsv_v = 0.4;
  double inplane_rotation = 0.0;
  double zoom = 0.0;  // image scaled by z in [1/(1+zoom), 1+zoom] about a random point; K follows, the pose stays
  double blur_prob = 0.1, blur_sigma_max = 1.2;
  double noise_std = 2.0;
  // labels and output
  double visib_tolerance = 0.01;
  std::string split = "train_synt";
  int images_per_scene = 1000;
  int jpeg_quality = 95;
  double depth_scale = 0.1;
  int threads = 0;
  int renderers = 2;
  int nice = 0;  // the render, label and loader threads' Linux nice (core/thread_nice.hpp)
  std::string device = "auto";

  // Range and consistency checks; errors name the key.
  Result<bool> validate() const;
  // Writes the `views` preset into rotation, elevation_*, azimuth_* and inplane_max (loadConfig calls it; a
  // preset decides them, custom leaves them). The ranges are in configs/generate.yaml.
  Result<bool> applyViews();
};

// The rotation that turns the model so that its front axis (cfg.view_axis, resolved for this box) lies on +z:
// the view sphere is sampled about +z, and R_m2c = R_sphere * front. The identity for +z.
Eigen::Matrix3d viewFront(const GeneratorConfig& cfg, const Eigen::Vector3d& box_size);

// The automatic target depth range (d_min or d_max left at 0): the projected diameter f D / t_z spans
// kAutoSpanMax of the shorter image side at d_min (the largest target) and kAutoSpanMin at d_max (the smallest);
// when that leaves under a kAutoRangeMin range (targets of very different sizes), both follow the diameters'
// geometric mean. 25-60% is the demo's hand-tuned woodToy range (27-59%, a dev object): at 15% a 21 cm board was
// 29 px wide at the network's input and too small to read its roll (docs/experiments.md).
inline constexpr double kAutoSpanMin = 0.25, kAutoSpanMax = 0.6, kAutoRangeMin = 1.5;
// Fills the d_min / d_max left at 0 from the targets' diameters (m) and cfg's camera; given values stay. An
// error when the result is not d_min < d_max (a given d_min beyond the automatic d_max, say).
Result<bool> resolveDepthRange(GeneratorConfig& cfg, const std::vector<double>& target_diameters);

// The automatic target count (targets_per_image 0): as many instances as fit kAutoCover of the image, 1 to
// kAutoTargetsMax, where one instance covers its 3D box's largest face seen face on at the geometric mean of
// d_min and d_max (the largest target's). 0.35 gives the demo's hand-tuned 5 woodToys; a 26 cm board held at
// 0.22-0.48 m gets 1.
inline constexpr double kAutoCover = 0.35;
inline constexpr int kAutoTargetsMax = 5;
// Fills targets_per_image when it is 0, from the targets' 3D box sizes (m) and cfg's camera and (resolved) depth
// range; a given count stays. Returns the covered share one instance takes (for the log).
double resolveTargetsPerImage(GeneratorConfig& cfg, const std::vector<Eigen::Vector3d>& target_box_sizes);

// The compiled-in configs/generate.yaml.
const char* defaultConfigYaml();

// defaults <- file (if not empty) <- overrides ("key=value"), with one engine (core/config_fields.hpp). Unknown
// keys and bad values are errors that name the file and the key; an override's error names origins[i] (where
// it was written: a training YAML's gen: list, say), or "command line".
Result<GeneratorConfig> loadConfig(const std::string& file, const std::vector<std::string>& overrides = {},
                                   const std::vector<std::string>& origins = {});

// The settings a dataset folder was generated with: its yk6d_generate.yaml, less the run's count and seed.
Result<GeneratorConfig> loadDatasetConfig(const std::string& dataset_dir);

// The effective configuration as YAML (written next to datasets and runs).
std::string toYaml(const GeneratorConfig& c);

}  // namespace yk6d::generator
