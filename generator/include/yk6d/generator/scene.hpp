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

// Random augmentation parameters of one image (paper, section Augmentations). The generator's images and
// BOP images read for training draw them the same way (drawAugment). BOP images apply them as augment.hpp does;
// a rendered scene folds the zoom into K and the in-plane turn into its poses and lights (SceneSampler::sample).
struct AugmentDraw {
  double hsv_gain[3] = {0, 1, 1};          // h shift (fraction of the circle, in [-hsv_h, hsv_h]), s and v gains
  double inplane_theta = 0;                // radians
  double blur_sigma = 0;                   // pixels, 0 = none
  std::uint64_t noise_seed = 0;
  double zoom = 1;                         // image scale about zoom_centre (1 = none)
  Eigen::Vector2d zoom_centre{0.5, 0.5};   // fractions of the image width and height (BOP images have their own size)
};
// Draws in a fixed order from `rng` (hsv h, s, v, in-plane angle, blur, noise seed; then, only with
// cfg.zoom > 0, zoom and its centre, so that configs without zoom draw as before).
AugmentDraw drawAugment(const GeneratorConfig& cfg, std::mt19937_64& rng);

// Which background photo and which part of it: photo index and crop (x0, y0, w, h as fractions).
struct BackgroundDraw {
  int photo = -1;                          // -1 = none
  Eigen::Vector4d crop{0, 0, 1, 1};
  std::uint64_t procedural = 0;            // != 0: a procedural texture from this seed instead of the photo
};
// A square-ish crop of at least background_crop_min of the photo's side, anywhere in it.
BackgroundDraw drawBackground(const GeneratorConfig& cfg, int n_photos, std::mt19937_64& rng);
// With cfg.background_procedural > 0 only (so that other configs draw as before; callers draw it last): whether
// the background is a procedural texture, and its seed.
void drawProcedural(const GeneratorConfig& cfg, BackgroundDraw& b, std::mt19937_64& rng);

struct SceneSpec {
  geometry::PinholeCamera camera;
  std::vector<PlacedObject> targets;
  std::vector<PlacedObject> distractors;
  std::vector<renderer::Light> lights;
  Eigen::Vector3f ambient = Eigen::Vector3f::Constant(0.25f);
  BackgroundDraw background;
  // Augmentation draws, taken here so the whole image depends on one generator.
  AugmentDraw augment;
};

class SceneSampler {
 public:
  // Diameters in metres, used to size distractors (distractor_size_min/max). Procedural distractors
  // (distractor_primitives) have object indices after the distractor models: n_distractors + k for pool entry k.
  // Decoys (cfg.decoys) come after those: n_distractors + n_primitives + k for decoy pool entry k of n_decoys.
  // cfg's depth range is resolved (resolveDepthRange: the generator's config(), never 0 = automatic).
  // target_front: per target, the turn applied before its sampled rotation (viewFront); empty = none.
  SceneSampler(const GeneratorConfig& cfg, int n_targets, int n_backgrounds, std::vector<double> distractor_diameters,
               std::vector<double> primitive_diameters = {}, int n_decoys = 0, std::vector<Eigen::Matrix3d> target_front = {});
  SceneSpec sample(std::uint64_t image_seed) const;

 private:
  Eigen::Matrix3d sampleRotation(std::mt19937_64& rng) const;
  GeneratorConfig cfg_;
  int n_targets_, n_distractors_, n_backgrounds_, n_decoys_;
  std::vector<double> distractor_diameters_, primitive_diameters_;
  std::vector<Eigen::Matrix3d> target_front_;
};

}  // namespace yk6d::generator
