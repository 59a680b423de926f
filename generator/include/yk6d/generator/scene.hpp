// Scene sampling: everything random about one image, drawn from its own seeded generator so that image i is
// the same whatever the thread count, shard or resume point.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include "yk6d/generator/config.hpp"
#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/pose.hpp"
#include "yk6d/renderer/frame.hpp"

namespace yk6d::generator {

// Seed of image `index` in a dataset generated with `seed` (splitmix64 of both).
std::uint64_t imageSeed(std::uint64_t seed, std::int64_t index);

struct PlacedObject {
  int object = 0;          // index into the target list (targets) or the distractor list (distractors)
  geometry::Pose pose;     // model -> camera, metres
  double scale = 1.0;
  renderer::MaterialTweak material;
};

struct SceneSpec {
  geometry::PinholeCamera camera;
  std::vector<PlacedObject> targets;
  std::vector<PlacedObject> distractors;
  std::vector<renderer::Light> lights;
  Eigen::Vector3f ambient = Eigen::Vector3f::Constant(0.25f);
  int background = -1;                     // index into the background list, -1 = none
  Eigen::Vector4d background_crop{0, 0, 1, 1};  // x0, y0, w, h as fractions of the photo
  // Augmentation draws, taken here so the whole image depends on one generator.
  double hsv_gain[3] = {1, 1, 1};          // h, s, v gains (h as an additive shift in [-hsv_h, hsv_h])
  double inplane_theta = 0;                // radians
  double blur_sigma = 0;                   // pixels, 0 = none
  std::uint64_t noise_seed = 0;
};

class SceneSampler {
 public:
  // Diameters in metres, used to size distractors (distractor_size_min/max).
  SceneSampler(const GeneratorConfig& cfg, int n_targets, int n_backgrounds, std::vector<double> distractor_diameters);
  SceneSpec sample(std::uint64_t image_seed) const;

 private:
  Eigen::Matrix3d sampleRotation(std::mt19937_64& rng) const;
  GeneratorConfig cfg_;
  int n_targets_, n_distractors_, n_backgrounds_;
  std::vector<double> distractor_diameters_;
};

}  // namespace yk6d::generator
