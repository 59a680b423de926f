#include "yk6d/generator/config.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>

#include "generate_yaml.hpp"  // generated from configs/generate.yaml
#include "yk6d/core/config_fields.hpp"

namespace yk6d::generator {

namespace {

// Key order = configs/generate.yaml's (toYaml writes them so).
config::FieldTable fields(GeneratorConfig& c) {
  return {
      {"assets", config::bind(c.assets)}, {"objects", config::bind(c.objects)}, {"obj_ids", config::bind(c.obj_ids)},
      {"distractors", config::bind(c.distractors)}, {"targets_per_image", config::bind(c.targets_per_image)},
      {"target_size", config::bind(c.target_size)}, {"distractors_per_image", config::bind(c.distractors_per_image)},
      {"negatives", config::bind(c.negatives)}, {"width", config::bind(c.width)}, {"height", config::bind(c.height)},
      {"fx", config::bind(c.fx)}, {"fy", config::bind(c.fy)}, {"cx", config::bind(c.cx)}, {"cy", config::bind(c.cy)},
      {"k_jitter", config::bind(c.k_jitter)}, {"d_min", config::bind(c.d_min)}, {"d_max", config::bind(c.d_max)},
      {"views", config::bind(c.views)}, {"rotation", config::bind(c.rotation)},
      {"view_axis", config::bind(c.view_axis)}, {"elevation_min", config::bind(c.elevation_min)},
      {"elevation_max", config::bind(c.elevation_max)}, {"inplane_max", config::bind(c.inplane_max)},
      {"azimuth_min", config::bind(c.azimuth_min)}, {"azimuth_max", config::bind(c.azimuth_max)},
      {"margin", config::bind(c.margin)}, {"distractor_d_min", config::bind(c.distractor_d_min)},
      {"distractor_d_max", config::bind(c.distractor_d_max)},
      {"distractor_margin", config::bind(c.distractor_margin)},
      {"distractor_size_min", config::bind(c.distractor_size_min)},
      {"distractor_size_max", config::bind(c.distractor_size_max)},
      {"distractor_max_triangles", config::bind(c.distractor_max_triangles)},
      {"distractor_primitives", config::bind(c.distractor_primitives)},
      {"primitive_pool", config::bind(c.primitive_pool)}, {"decoys", config::bind(c.decoys)},
      {"distractor_assets", config::bind(c.distractor_assets)}, {"lights_min", config::bind(c.lights_min)},
      {"lights_max", config::bind(c.lights_max)}, {"light_distance_min", config::bind(c.light_distance_min)},
      {"light_distance_max", config::bind(c.light_distance_max)},
      {"light_intensity_min", config::bind(c.light_intensity_min)},
      {"light_intensity_max", config::bind(c.light_intensity_max)},
      {"light_color_jitter", config::bind(c.light_color_jitter)}, {"ambient_min", config::bind(c.ambient_min)},
      {"ambient_max", config::bind(c.ambient_max)}, {"material_jitter", config::bind(c.material_jitter)},
      {"specular_min", config::bind(c.specular_min)}, {"specular_max", config::bind(c.specular_max)},
      {"backgrounds", config::bind(c.backgrounds)}, {"background_cache", config::bind(c.background_cache)},
      {"background_crop_min", config::bind(c.background_crop_min)},
      {"background_procedural", config::bind(c.background_procedural)}, {"hsv_h", config::bind(c.hsv_h)},
      {"hsv_s", config::bind(c.hsv_s)}, {"hsv_v", config::bind(c.hsv_v)},
      {"inplane_rotation", config::bind(c.inplane_rotation)}, {"zoom", config::bind(c.zoom)},
      {"blur_prob", config::bind(c.blur_prob)}, {"blur_sigma_max", config::bind(c.blur_sigma_max)},
      {"noise_std", config::bind(c.noise_std)}, {"visib_tolerance", config::bind(c.visib_tolerance)},
      {"split", config::bind(c.split)}, {"images_per_scene", config::bind(c.images_per_scene)},
      {"jpeg_quality", config::bind(c.jpeg_quality)}, {"depth_scale", config::bind(c.depth_scale)},
      {"threads", config::bind(c.threads)}, {"renderers", config::bind(c.renderers)}, {"nice", config::bind(c.nice)},
      {"device", config::bind(c.device)},
  };
}

}  // namespace

const char* defaultConfigYaml() { return kGenerateYaml; }

Result<bool> GeneratorConfig::validate() const {
  auto bad = [](const std::string& key, const std::string& why) -> Result<bool> { return makeError("config", key + ": " + why); };
  if (objects.empty()) return bad("objects", "at least one target object is needed");
  if (!obj_ids.empty() && obj_ids.size() != objects.size()) return bad("obj_ids", "needs one id per object");
  for (int id : obj_ids)
    if (id <= 0) return bad("obj_ids", "BOP object ids are positive");
  if (targets_per_image < 0) return bad("targets_per_image", "must be >= 1, or 0: automatic");
  if (!(target_size >= 0 && target_size <= 100)) return bad("target_size", "must be in [0, 100] metres (0 keeps the models' real sizes)");
  if (distractors_per_image < 0) return bad("distractors_per_image", "must be >= 0");
  if (!(negatives >= 0 && negatives <= 1)) return bad("negatives", "must be in [0, 1] (a fraction of the images)");
  if (distractors_per_image > 0 && distractors.empty() && distractor_assets.empty())
    return bad("distractors", "empty but distractors_per_image > 0 (and no distractor_assets)");
  if (width <= 0 || height <= 0 || width > 8192 || height > 8192) return bad("width/height", "must be in 1..8192");
  if (!(fx > 0 && fy > 0)) return bad("fx/fy", "must be positive");
  if (!(k_jitter >= 0 && k_jitter < 0.5)) return bad("k_jitter", "must be in [0, 0.5)");
  if (!(d_min == 0 || d_min > 0.02)) return bad("d_min", "must be > 0.02 m (the near plane is 0.01 m), or 0: automatic");
  if (!(d_max >= 0)) return bad("d_max", "must be > d_min, or 0: automatic");
  if (d_min > 0 && d_max > 0 && !(d_min < d_max)) return bad("d_min", "must be < d_max");
  if (!(distractor_d_min > 0.02 && distractor_d_min < distractor_d_max)) return bad("distractor_d_min", "need 0.02 < distractor_d_min < distractor_d_max");
  if (rotation != "uniform" && rotation != "view_sphere") return bad("rotation", "must be uniform or view_sphere");
  if (view_axis != "auto" && !(view_axis.size() == 2 && (view_axis[0] == '+' || view_axis[0] == '-') && std::string("xyz").find(view_axis[1]) != std::string::npos))
    return bad("view_axis", "must be auto, +x, -x, +y, -y, +z or -z");
  if (!(elevation_min >= -90 && elevation_max <= 90 && elevation_min <= elevation_max)) return bad("elevation_min", "need -90 <= elevation_min <= elevation_max <= 90");
  if (!(azimuth_min >= -180 && azimuth_max <= 180 && azimuth_min <= azimuth_max)) return bad("azimuth_min", "need -180 <= azimuth_min <= azimuth_max <= 180");
  if (!(margin >= 0 && margin < 0.5)) return bad("margin", "must be in [0, 0.5)");
  if (!(distractor_margin > -0.5 && distractor_margin < 0.5)) return bad("distractor_margin", "must be in (-0.5, 0.5)");
  if (!(distractor_size_min >= 0 && distractor_size_min <= distractor_size_max)) return bad("distractor_size_min", "need 0 <= min <= max (max 0 keeps real sizes)");
  if (distractor_max_triangles < 0) return bad("distractor_max_triangles", "must be >= 0 (0 = no limit)");
  if (distractor_primitives < 0 || distractor_primitives > 64) return bad("distractor_primitives", "must be in 0..64");
  if (primitive_pool < 1 || primitive_pool > 1024) return bad("primitive_pool", "must be in 1..1024");
  if (decoys < 0 || decoys > 16) return bad("decoys", "must be in 0..16");
  if (lights_min < 0 || lights_max > 8 || lights_min > lights_max) return bad("lights_min", "need 0 <= lights_min <= lights_max <= 8");
  if (!(light_distance_min > 0 && light_distance_min <= light_distance_max)) return bad("light_distance_min", "need 0 < min <= max");
  if (!(light_intensity_min >= 0 && light_intensity_min <= light_intensity_max)) return bad("light_intensity_min", "need 0 <= min <= max");
  if (!(ambient_min >= 0 && ambient_min <= ambient_max)) return bad("ambient_min", "need 0 <= min <= max");
  if (!(specular_min >= 0 && specular_min <= specular_max)) return bad("specular_min", "need 0 <= min <= max");
  if (background_cache < 1) return bad("background_cache", "must be >= 1");
  if (!(background_crop_min > 0 && background_crop_min <= 1)) return bad("background_crop_min", "must be in (0, 1]");
  if (!(background_procedural >= 0 && background_procedural <= 1))
    return bad("background_procedural", "must be in [0, 1] (a fraction of the images)");
  if (!(hsv_h >= 0 && hsv_s >= 0 && hsv_v >= 0 && hsv_h <= 1 && hsv_s <= 1 && hsv_v <= 1)) return bad("hsv_h/hsv_s/hsv_v", "must be in [0, 1]");
  if (!(inplane_rotation >= 0 && inplane_rotation <= 180)) return bad("inplane_rotation", "must be in [0, 180]");
  if (!(zoom >= 0 && zoom <= 3)) return bad("zoom", "must be in [0, 3]");
  if (!(blur_prob >= 0 && blur_prob <= 1)) return bad("blur_prob", "must be in [0, 1]");
  if (!(noise_std >= 0)) return bad("noise_std", "must be >= 0");
  if (!(visib_tolerance >= 0)) return bad("visib_tolerance", "must be >= 0");
  if (images_per_scene < 1 || images_per_scene > 1000) return bad("images_per_scene", "must be in 1..1000 (BOP)");
  if (jpeg_quality < 0 || jpeg_quality > 100) return bad("jpeg_quality", "must be in 0..100 (0 = PNG)");
  if (!(depth_scale > 0)) return bad("depth_scale", "must be positive");
  if (renderers < 1 || renderers > 8) return bad("renderers", "must be in 1..8");
  if (nice < 0 || nice > 19) return bad("nice", "must be in 0..19");
  if (split.empty() || split.find('/') != std::string::npos) return bad("split", "must be a plain folder name");
  return true;
}

Eigen::Matrix3d viewFront(const GeneratorConfig& cfg, const Eigen::Vector3d& box_size) {
  Eigen::Vector3d front = Eigen::Vector3d::UnitZ();
  if (cfg.view_axis == "auto") {
    if (cfg.views == "handheld") {  // a board is held face on: its face's normal is the box's thinnest axis
      int thin = 0;
      box_size.minCoeff(&thin);
      front = Eigen::Vector3d::Unit(thin);
    }
  } else if (cfg.view_axis.size() == 2) {
    front = Eigen::Vector3d::Unit(cfg.view_axis[1] - 'x') * (cfg.view_axis[0] == '-' ? -1.0 : 1.0);
  }
  return Eigen::Quaterniond::FromTwoVectors(front, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

double resolveTargetsPerImage(GeneratorConfig& cfg, const std::vector<Eigen::Vector3d>& target_box_sizes) {
  const double f = 0.5 * (cfg.fx + cfg.fy), z = std::sqrt(cfg.d_min * cfg.d_max);
  double cover = 0;
  for (const Eigen::Vector3d& size : target_box_sizes) {
    Eigen::Vector3d s = size;
    std::sort(s.data(), s.data() + 3);
    cover = std::max(cover, s[1] * s[2] * (f / z) * (f / z) / (static_cast<double>(cfg.width) * cfg.height));
  }
  if (cfg.targets_per_image == 0)
    cfg.targets_per_image = cover > 0 ? std::clamp(static_cast<int>(kAutoCover / cover), 1, kAutoTargetsMax) : 1;
  return cover;
}

Result<bool> resolveDepthRange(GeneratorConfig& cfg, const std::vector<double>& target_diameters) {
  if (cfg.d_min > 0 && cfg.d_max > 0) return true;
  double d_small = 1e30, d_large = 0;
  for (double d : target_diameters)
    if (d > 0) {
      d_small = std::min(d_small, d);
      d_large = std::max(d_large, d);
    }
  if (d_large <= 0) return makeError("config", "d_min/d_max: automatic, but no target has a diameter (set both)");
  const double f = 0.5 * (cfg.fx + cfg.fy), side = std::min(cfg.width, cfg.height);
  // Targets of very different sizes leave little room between the largest's near bound and the smallest's far
  // one: below kAutoRangeMin, both bounds follow the geometric mean of the extremes (the full kAutoSpanMax /
  // kAutoSpanMin range, the ends spanning somewhat more or less).
  if (d_small * kAutoSpanMax / (d_large * kAutoSpanMin) < kAutoRangeMin) d_small = d_large = std::sqrt(d_small * d_large);
  const double given_min = cfg.d_min, given_max = cfg.d_max;
  if (cfg.d_min == 0) cfg.d_min = std::max(0.05, f * d_large / (kAutoSpanMax * side));
  if (cfg.d_max == 0) cfg.d_max = f * d_small / (kAutoSpanMin * side);
  if (!(cfg.d_min < cfg.d_max)) {
    std::ostringstream os;
    os << "d_min " << cfg.d_min << " m is not below d_max " << cfg.d_max << " m (" << (given_min > 0 ? "d_min given" : "d_min automatic") << ", "
       << (given_max > 0 ? "d_max given" : "d_max automatic") << "): set both";
    return makeError("config", os.str());
  }
  return true;
}

Result<bool> GeneratorConfig::applyViews() {
  // Each preset as (rotation, elevation_min, elevation_max, azimuth_min, azimuth_max, inplane_max), degrees.
  struct Preset {
    const char* name;
    const char* rotation;
    double el_min, el_max, az_min, az_max, inplane;
  };
  static constexpr Preset kPresets[] = {
      {"upright", "view_sphere", 10, 80, -180, 180, 30},    // on a table: seen from above its x-z plane, rolled a little
      {"handheld", "view_sphere", -90, 90, -90, 90, 180},   // the half-sphere in front of its view_axis (auto: its largest face), any roll
      {"any", "uniform", -90, 90, -180, 180, 180},          // Haar-uniform on SO(3)
  };
  if (views == "custom") return true;
  for (const auto& p : kPresets) {
    if (views != p.name) continue;
    rotation = p.rotation;
    elevation_min = p.el_min;
    elevation_max = p.el_max;
    azimuth_min = p.az_min;
    azimuth_max = p.az_max;
    inplane_max = p.inplane;
    return true;
  }
  return makeError("config", "views: unknown preset '" + clipped(views) + "' (upright, handheld, any or custom)");
}

Result<GeneratorConfig> loadConfig(const std::string& file, const std::vector<std::string>& overrides, const std::vector<std::string>& origins) {
  GeneratorConfig c;
  auto table = fields(c);
  if (auto r = config::mergeYaml(table, defaultConfigYaml(), "configs/generate.yaml (built in)", "configs/generate.yaml"); !r) return Error{r.error()};
  if (!file.empty()) {
    std::ifstream in(file);
    if (!in) return makeError(file, "cannot open config file");
    std::stringstream text;
    text << in.rdbuf();
    if (auto r = config::mergeYaml(table, text.str(), file, "configs/generate.yaml"); !r) return Error{r.error()};
  }
  for (size_t i = 0; i < overrides.size(); ++i) {
    const std::string where = i < origins.size() ? origins[i] : "command line";
    if (auto r = config::applyOverride(table, overrides[i], where, "configs/generate.yaml"); !r) return Error{r.error()};
  }
  auto v = c.applyViews();
  if (v) v = c.validate();
  if (!v) return file.empty() ? Error{v.error()} : makeError(file, v.error());
  return c;
}

Result<GeneratorConfig> loadDatasetConfig(const std::string& dataset_dir) {
  const std::string file = (std::filesystem::path(dataset_dir) / "yk6d_generate.yaml").string();
  std::ifstream in(file);
  if (!in) return makeError(file, "cannot open (not a folder yk6d generate wrote)");
  YAML::Node doc;
  try {
    doc = YAML::Load(in);
  } catch (const YAML::Exception& e) {
    return makeError(file, std::string("not YAML (") + e.what() + ")");
  }
  if (!doc.IsMap()) return makeError(file, "not a map of settings");
  doc.remove("count");  // the run's own, written above the generator's keys
  doc.remove("seed");
  GeneratorConfig c;
  auto table = fields(c);
  if (auto r = config::mergeYaml(table, defaultConfigYaml(), "configs/generate.yaml (built in)", "configs/generate.yaml"); !r) return Error{r.error()};
  if (auto r = config::mergeYaml(table, YAML::Dump(doc), file, "configs/generate.yaml"); !r) return Error{r.error()};
  auto v = c.applyViews();
  if (v) v = c.validate();
  if (!v) return makeError(file, v.error());
  return c;
}

std::string toYaml(const GeneratorConfig& c0) {
  GeneratorConfig c = c0;
  return config::emitYaml(fields(c));
}

}  // namespace yk6d::generator
