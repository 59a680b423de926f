#include "yk6d/generator/scene.hpp"

#include <Eigen/Geometry>

#include "yk6d/geometry/inplane.hpp"
#include "yk6d/geometry/so3.hpp"

namespace yk6d::generator {

std::uint64_t imageSeed(std::uint64_t seed, std::int64_t index) {
  // splitmix64 over (seed, index): consecutive images get unrelated streams.
  std::uint64_t z = seed * 0x9E3779B97F4A7C15ull + static_cast<std::uint64_t>(index) + 0x632BE59BD9B4E019ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

SceneSampler::SceneSampler(const GeneratorConfig& cfg, int n_targets, int n_backgrounds, std::vector<double> distractor_diameters,
                           std::vector<double> primitive_diameters, int n_decoys, std::vector<Eigen::Matrix3d> target_front)
    : cfg_(cfg), n_targets_(n_targets), n_distractors_(static_cast<int>(distractor_diameters.size())),
      n_backgrounds_(n_backgrounds), n_decoys_(n_decoys), distractor_diameters_(std::move(distractor_diameters)),
      primitive_diameters_(std::move(primitive_diameters)), target_front_(std::move(target_front)) {}

namespace {
// Draws from [a, b); a == b gives a (still consuming one draw, so later draws do not shift).
double uniform(std::mt19937_64& rng, double a, double b) {
  const double x = std::uniform_real_distribution<double>(0.0, 1.0)(rng);
  return a + (b - a) * x;
}
int uniformInt(std::mt19937_64& rng, int a, int b) { return std::uniform_int_distribution<int>(a, b)(rng); }
}  // namespace

Eigen::Matrix3d SceneSampler::sampleRotation(std::mt19937_64& rng) const {
  if (cfg_.rotation == "view_sphere") {
    // Camera on a sphere around the object: azimuth uniform, elevation uniform in sin (area-uniform band),
    // looking at the origin, then rolled by the in-plane angle.
    const double az = uniform(rng, geometry::degToRad(cfg_.azimuth_min), geometry::degToRad(cfg_.azimuth_max));
    const double s0 = std::sin(geometry::degToRad(cfg_.elevation_min)), s1 = std::sin(geometry::degToRad(cfg_.elevation_max));
    const double el = std::asin(uniform(rng, s0, s1));
    // Direction from the object to the camera, in the model frame (y up as in most CAD files).
    const Eigen::Vector3d cam_dir(std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az));
    const Eigen::Vector3d z_cam = -cam_dir;  // camera looks at the origin
    const Eigen::Vector3d up = std::abs(z_cam.y()) > 0.999 ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitY();
    const Eigen::Vector3d x_cam = z_cam.cross(up).normalized();  // x = y x z with y ~ -up (OpenCV: y down)
    const Eigen::Vector3d y_cam = z_cam.cross(x_cam);
    Eigen::Matrix3d R_c2m;
    R_c2m << x_cam, y_cam, z_cam;
    const double roll = geometry::degToRad(uniform(rng, -cfg_.inplane_max, cfg_.inplane_max));
    return geometry::rotZ(roll) * R_c2m.transpose();
  }
  std::normal_distribution<double> n(0.0, 1.0);  // normalised Gaussian quaternion: Haar-uniform rotation
  const double w = n(rng), x = n(rng), y = n(rng), z = n(rng);  // named: argument order is unspecified in C++
  return Eigen::Quaterniond(w, x, y, z).normalized().toRotationMatrix();
}

SceneSpec SceneSampler::sample(std::uint64_t image_seed) const {
  std::mt19937_64 rng(image_seed);
  SceneSpec s;
  const int W = cfg_.width, H = cfg_.height;
  const double j = cfg_.k_jitter;
  // Every draw is its own statement: the order of function-argument evaluation differs between compilers,
  // and image i must be the same whichever built the binary.
  const double jfx = uniform(rng, 1 - j, 1 + j), jfy = uniform(rng, 1 - j, 1 + j);
  const double jcx = uniform(rng, -j, j), jcy = uniform(rng, -j, j);
  s.camera = geometry::PinholeCamera::fromIntrinsics(cfg_.fx * jfx, cfg_.fy * jfy, cfg_.cx + jcx * W, cfg_.cy + jcy * H, W, H);
  auto place = [&](int object, double d_min, double d_max, double margin) {
    PlacedObject o;
    o.object = object;
    o.pose.R_m2c = sampleRotation(rng);
    const double z = uniform(rng, d_min, d_max);
    const double u = uniform(rng, margin * W - 0.5, (1 - margin) * W - 0.5);
    const double v = uniform(rng, margin * H - 0.5, (1 - margin) * H - 0.5);
    o.pose.t_m2c = s.camera.backProject({u, v}, z);  // centre (keypoint 8) projects to (u, v)
    const double mj = cfg_.material_jitter;
    for (int c = 0; c < 3; ++c) o.material.diffuse_gain[c] = static_cast<float>(uniform(rng, 1 - mj, 1 + mj));
    o.material.specular_gain = static_cast<float>(uniform(rng, cfg_.specular_min, cfg_.specular_max));
    return o;
  };
  for (int i = 0; i < cfg_.targets_per_image; ++i) {
    s.targets.push_back(place(uniformInt(rng, 0, n_targets_ - 1), cfg_.d_min, cfg_.d_max, cfg_.margin));
    if (const int t = s.targets.back().object; t < static_cast<int>(target_front_.size()))
      s.targets.back().pose.R_m2c = s.targets.back().pose.R_m2c * target_front_[static_cast<size_t>(t)];
  }
  // A distractor resized to a random diameter: a 40 cm teddy bear 30 cm from the lens would hide everything.
  auto placeDistractor = [&](int object, double diameter) {
    PlacedObject o = place(object, cfg_.distractor_d_min, cfg_.distractor_d_max, cfg_.distractor_margin);
    const double size = uniform(rng, cfg_.distractor_size_min, cfg_.distractor_size_max);
    if (cfg_.distractor_size_max > 0 && diameter > 0) o.scale = size / diameter;
    s.distractors.push_back(o);
  };
  for (int i = 0; i < cfg_.distractors_per_image && n_distractors_ > 0; ++i) {
    const int k = uniformInt(rng, 0, n_distractors_ - 1);
    placeDistractor(k, distractor_diameters_[static_cast<size_t>(k)]);
  }
  const int n_lights = uniformInt(rng, cfg_.lights_min, cfg_.lights_max);
  for (int i = 0; i < n_lights; ++i) {
    renderer::Light l;
    // Around and in front of the camera (z > -0.3 d): lights behind the scene would only light back faces.
    Eigen::Vector3d dir;
    dir.x() = uniform(rng, -1, 1);
    dir.y() = uniform(rng, -1, 1);
    dir.z() = uniform(rng, -0.3, 1);
    if (dir.norm() < 1e-6) dir = Eigen::Vector3d::UnitZ();
    l.position_cam = dir.normalized() * uniform(rng, cfg_.light_distance_min, cfg_.light_distance_max);
    const double cj = cfg_.light_color_jitter;
    for (int c = 0; c < 3; ++c) l.color[c] = static_cast<float>(uniform(rng, 1 - cj, 1 + cj));
    l.intensity = static_cast<float>(uniform(rng, cfg_.light_intensity_min, cfg_.light_intensity_max));
    s.lights.push_back(l);
  }
  s.ambient = Eigen::Vector3f::Constant(static_cast<float>(uniform(rng, cfg_.ambient_min, cfg_.ambient_max)));
  s.background = drawBackground(cfg_, n_backgrounds_, rng);
  s.augment = drawAugment(cfg_, rng);
  if (s.augment.zoom != 1) {
    // A rendered scene zooms exactly: render through K' = A K (zoomImage's A) instead of resampling the image.
    s.camera.K = geometry::zoomAbout(s.augment.zoom, geometry::pixelAtFraction(s.augment.zoom_centre, cfg_.width, cfg_.height)) * s.camera.K;
    s.augment.zoom = 1;
  }
  // Last and only when asked, so that configs without negatives draw every image as before. The targets were
  // drawn all the same: the rest of the scene is the one the image would have had.
  if (cfg_.negatives > 0 && uniform(rng, 0, 1) < cfg_.negatives) s.targets.clear();
  drawProcedural(cfg_, s.background, rng);
  // Procedural distractors after every other draw, for the same reason.
  const int n_primitives = static_cast<int>(primitive_diameters_.size());
  for (int i = 0; i < cfg_.distractor_primitives && n_primitives > 0; ++i) {
    const int k = uniformInt(rng, 0, n_primitives - 1);
    placeDistractor(n_distractors_ + k, primitive_diameters_[static_cast<size_t>(k)]);
  }
  // Decoys: at a target's size and depth, so that only their skin tells them from one.
  for (int i = 0; i < cfg_.decoys && n_decoys_ > 0; ++i) {
    const int k = uniformInt(rng, 0, n_decoys_ - 1);
    s.distractors.push_back(place(n_distractors_ + n_primitives + k, cfg_.d_min, cfg_.d_max, cfg_.margin));
  }
  if (s.augment.inplane_theta != 0) {
    // Like the zoom, an in-plane turn is exact on a rendered scene: the image under H = K Rz K^-1 is the render
    // of the scene turned by Rz about the optical axis. So every object (the procedural ones too: this comes
    // last) and light turns, and the background stays whole: no grey corners where parts beyond the border
    // would come in unrendered. A BOP image's turn stays a warp.
    const double theta = s.augment.inplane_theta;
    for (auto* objects : {&s.targets, &s.distractors})
      for (auto& o : *objects) o.pose = geometry::rotatePoseInPlane(o.pose, theta);
    const Eigen::Matrix3d Rz = geometry::rotZ(theta);  // rotatePoseInPlane's turn
    for (auto& l : s.lights) {
      l.position_cam = Rz * l.position_cam;
      l.direction_cam = Rz * l.direction_cam;
    }
    s.augment.inplane_theta = 0;
  }
  return s;
}

void drawProcedural(const GeneratorConfig& cfg, BackgroundDraw& b, std::mt19937_64& rng) {
  if (!(cfg.background_procedural > 0)) return;
  const bool use = uniform(rng, 0, 1) < cfg.background_procedural;
  const std::uint64_t seed = rng() | 1;  // never 0 (0 = a photo)
  if (use) b.procedural = seed;
}

BackgroundDraw drawBackground(const GeneratorConfig& cfg, int n_photos, std::mt19937_64& rng) {
  BackgroundDraw b;
  if (n_photos <= 0) return b;
  b.photo = uniformInt(rng, 0, n_photos - 1);
  const double side = uniform(rng, cfg.background_crop_min, 1.0);
  b.crop = {uniform(rng, 0, 1 - side), uniform(rng, 0, 1 - side), side, side};
  return b;
}

AugmentDraw drawAugment(const GeneratorConfig& cfg, std::mt19937_64& rng) {
  AugmentDraw a;
  a.hsv_gain[0] = uniform(rng, -cfg.hsv_h, cfg.hsv_h);
  a.hsv_gain[1] = uniform(rng, 1 - cfg.hsv_s, 1 + cfg.hsv_s);
  a.hsv_gain[2] = uniform(rng, 1 - cfg.hsv_v, 1 + cfg.hsv_v);
  a.inplane_theta = geometry::degToRad(uniform(rng, -cfg.inplane_rotation, cfg.inplane_rotation));
  a.blur_sigma = uniform(rng, 0, 1) < cfg.blur_prob ? uniform(rng, 0.3, std::max(0.3, cfg.blur_sigma_max)) : 0.0;
  a.noise_seed = rng();
  if (cfg.zoom > 0) {
    const double l = std::log1p(cfg.zoom);
    a.zoom = std::exp(uniform(rng, -l, l));
    a.zoom_centre = {uniform(rng, 0, 1), uniform(rng, 0, 1)};
  }
  return a;
}

}  // namespace yk6d::generator
