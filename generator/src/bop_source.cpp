#include "yk6d/generator/bop_source.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <set>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "yk6d/core/json_file.hpp"
#include "yk6d/generator/augment.hpp"
#include "yk6d/generator/scene.hpp"
#include "yk6d/geometry/keypoints.hpp"

namespace yk6d::generator {

namespace fs = std::filesystem;

Result<std::vector<std::pair<int, int>>> readImageList(const std::string& path) {
  std::ifstream in(path);
  if (!in) return makeError(path, "cannot open image list");
  std::vector<std::pair<int, int>> out;
  if (fs::path(path).extension() == ".json") {  // BOP's test_targets_bop19.json: [{im_id, inst_count, obj_id, scene_id}, ...]
    auto j = readJsonFile(path);
    if (!j) return Error{j.error()};
    if (!j->is_array()) return makeError(path, "expected a JSON list of {scene_id, im_id, ...} (test_targets_bop19.json)");
    std::set<std::pair<int, int>> seen;
    for (size_t k = 0; k < j->size(); ++k) {
      const auto& e = (*j)[k];
      if (!e.is_object() || !e.contains("scene_id") || !e.contains("im_id") || !e["scene_id"].is_number_integer() || !e["im_id"].is_number_integer())
        return makeError(path, "entry " + std::to_string(k) + ": needs integer scene_id and im_id");
      const std::pair<int, int> key{e["scene_id"].get<int>(), e["im_id"].get<int>()};
      if (seen.insert(key).second) out.push_back(key);  // one entry per object: the image once
    }
    if (out.empty()) return makeError(path, "lists no images");
    return out;
  }
  std::string line;
  for (int line_no = 1; std::getline(in, line); ++line_no) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line = line.substr(0, hash);
    std::istringstream ss(line);
    long long scene = -1, im = -1;
    std::string rest;
    if (!(ss >> scene)) {
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      return makeError(path + ":" + std::to_string(line_no), "expected 'scene_id im_id'");
    }
    if (!(ss >> im) || (ss >> rest) || scene < 0 || im < 0 || scene > std::numeric_limits<int>::max() || im > std::numeric_limits<int>::max())
      return makeError(path + ":" + std::to_string(line_no), "expected 'scene_id im_id' (two non-negative integers)");
    out.emplace_back(static_cast<int>(scene), static_cast<int>(im));
  }
  if (out.empty()) return makeError(path, "lists no images");
  return out;
}

Result<BopSource> BopSource::open(const std::string& split_dir, const BopSourceOptions& opts) {
  auto reader = bop::Reader::open(split_dir);
  if (!reader) return Error{reader.error()};
  BopSource s;
  s.split_dir_ = reader->splitDir();
  s.opts_ = opts;
  const fs::path root = fs::path(s.split_dir_).parent_path();
  std::error_code ec;
  for (const char* dir : {"models", "models_eval"}) {
    if (fs::exists(root / dir / "models_info.json", ec)) {
      s.models_dir_ = (root / dir).string();
      break;
    }
  }
  if (s.models_dir_.empty()) return makeError((root / "models" / "models_info.json").string(), "missing (and no models_eval/models_info.json)");
  const std::string info_path = (fs::path(s.models_dir_) / "models_info.json").string();
  auto infos = bop::readModelsInfo(info_path);
  if (!infos) return Error{infos.error()};
  auto hasModel = [&](int obj_id) { return infos->count(obj_id) && fs::is_regular_file(s.modelPath(obj_id), ec); };
  if (opts.objects.empty()) {
    for (const auto& [id, info] : infos.value())
      if (hasModel(id)) s.obj_ids_.push_back(id);
    if (s.obj_ids_.empty()) return makeError(s.models_dir_, "no obj_XXXXXX.ply for any object of models_info.json");
  } else {
    for (int id : opts.objects) {
      if (!infos->count(id)) return makeError(info_path, "no object " + std::to_string(id) + " (objects=" + std::to_string(id) + " has no model)");
      if (!hasModel(id)) return makeError(s.modelPath(id), "missing: object " + std::to_string(id) + " has no model");
      if (std::find(s.obj_ids_.begin(), s.obj_ids_.end(), id) == s.obj_ids_.end()) s.obj_ids_.push_back(id);
    }
  }
  for (int id : s.obj_ids_) s.models_[id] = infos->at(id);
  const std::set<int> wanted(s.obj_ids_.begin(), s.obj_ids_.end());
  const auto showsAny = [&](const bop::ImageGt& im) {
    return std::any_of(im.instances.begin(), im.instances.end(), [&](const bop::GtInstance& g) { return wanted.count(g.obj_id) > 0; });
  };

  std::map<std::pair<int, int>, size_t> by_key;
  std::vector<bop::ImageGt> all;
  for (int scene_id : reader->sceneIds()) {
    auto images = reader->scene(scene_id);
    if (!images) return Error{images.error()};
    const fs::path cam = fs::path(reader->sceneDir(scene_id)) / "scene_camera.json";
    if (!fs::exists(cam, ec)) return makeError(cam.string(), "missing (every BOP scene has one: K of each image)");
    for (auto& im : images.value()) {
      by_key[{im.scene_id, im.im_id}] = all.size();
      all.push_back(std::move(im));
    }
  }
  if (!opts.images.empty()) {
    auto list = readImageList(opts.images);
    if (!list) return Error{list.error()};
    for (const auto& [scene, im] : list.value()) {
      auto it = by_key.find({scene, im});
      if (it == by_key.end())
        return makeError(opts.images, "scene " + std::to_string(scene) + " image " + std::to_string(im) + " is not in " + s.split_dir_);
      s.images_.push_back(all[it->second]);
    }
  } else {
    for (auto& im : all)
      if (opts.negatives || showsAny(im)) s.images_.push_back(std::move(im));
  }
  if (std::none_of(s.images_.begin(), s.images_.end(), showsAny))
    return makeError(s.split_dir_, "no image shows any of the selected objects");
  s.z_min_ = std::numeric_limits<double>::infinity();
  s.z_max_ = -s.z_min_;
  for (const auto& im : s.images_) {
    if (im.rgb_path.empty())
      return makeError(reader->sceneDir(im.scene_id), "image " + std::to_string(im.im_id) + " has no file in rgb/ or gray/");
    for (const auto& g : im.instances)
      if (wanted.count(g.obj_id)) {
        s.z_min_ = std::min(s.z_min_, g.pose.t_m2c.z());
        s.z_max_ = std::max(s.z_max_, g.pose.t_m2c.z());
      }
  }
  if (!std::isfinite(s.z_min_)) s.z_min_ = s.z_max_ = 0;
  return s;
}

std::string BopSource::modelPath(int obj_id) const {
  char name[32];
  std::snprintf(name, sizeof name, "obj_%06d.ply", obj_id);
  return (fs::path(models_dir_) / name).string();
}

namespace {

Result<cv::Mat> readMask(const fs::path& p, const cv::Size& size) {
  cv::Mat m;
  try {
    m = cv::imread(p.string(), cv::IMREAD_GRAYSCALE);
  } catch (const cv::Exception&) {
    m.release();
  }
  if (m.empty()) return makeError(p.string(), "cannot decode mask");
  if (m.size() != size)
    return makeError(p.string(), "mask is " + std::to_string(m.cols) + "x" + std::to_string(m.rows) + ", the image is " + std::to_string(size.width) +
                                     "x" + std::to_string(size.height));
  cv::Mat bin;
  cv::threshold(m, bin, 127, 255, cv::THRESH_BINARY);
  return bin;
}

}  // namespace

Result<Sample> BopSource::load(size_t i) const {
  const bop::ImageGt& im = images_.at(i);
  const fs::path scene_dir = fs::path(split_dir_) / bop::sceneDirName(im.scene_id);
  Sample s;
  s.index = static_cast<std::int64_t>(i);
  s.scene_id = im.scene_id;
  s.im_id = im.im_id;
  s.camera = im.camera;
  try {
    s.rgb = cv::imread(im.rgb_path, cv::IMREAD_COLOR);
  } catch (const cv::Exception&) {
    s.rgb.release();
  }
  if (s.rgb.empty()) return makeError(im.rgb_path, "cannot decode image");
  if (s.rgb.cols != im.camera.width || s.rgb.rows != im.camera.height)
    return makeError(im.rgb_path, "image is " + std::to_string(s.rgb.cols) + "x" + std::to_string(s.rgb.rows) + ", the scene's images are " +
                                      std::to_string(im.camera.width) + "x" + std::to_string(im.camera.height));
  const cv::Size size = s.rgb.size();
  bool has_depth = false;
  if (!im.depth_path.empty()) {
    cv::Mat d;
    try {
      d = cv::imread(im.depth_path, cv::IMREAD_ANYDEPTH);
    } catch (const cv::Exception&) {
      d.release();
    }
    if (d.empty()) return makeError(im.depth_path, "cannot decode depth image");
    if (d.size() != size) return makeError(im.depth_path, "depth image is not the size of the colour image");
    d.convertTo(s.depth, CV_32F, im.depth_scale * geometry::kMetresPerMillimetre);  // depth_mm = value * depth_scale
    has_depth = true;
  }  // else s.depth stays empty: no depth
  for (size_t k = 0; k < im.instances.size(); ++k) {
    const bop::GtInstance& g = im.instances[k];
    InstanceLabel l;
    l.obj_id = g.obj_id;
    l.pose = g.pose;
    const std::string name = bop::maskName(im.im_id, static_cast<int>(k));
    auto visib = readMask(scene_dir / "mask_visib" / name, size);
    if (!visib) return Error{visib.error()};
    l.mask_visib = std::move(visib).value();
    std::error_code ec;
    const fs::path amodal_path = scene_dir / "mask" / name;
    const bool has_amodal = fs::exists(amodal_path, ec);
    if (has_amodal) {
      auto m = readMask(amodal_path, size);
      if (!m) return Error{m.error()};
      l.mask = std::move(m).value();
    } else {
      l.mask = l.mask_visib.clone();
    }
    // The silhouette beyond the border is only in scene_gt_info.json (bop_toolkit counts it in px_count_all).
    // It exists where the mask touches the border, or where bbox_obj leaves the image with the mask inside
    // (a model of disconnected parts).
    const bool box_leaves = g.bbox_obj && g.bbox_obj->w > 0 &&
                            (g.bbox_obj->x < 0 || g.bbox_obj->y < 0 || g.bbox_obj->x + g.bbox_obj->w > size.width ||
                             g.bbox_obj->y + g.bbox_obj->h > size.height);
    if (has_amodal && g.px_count_all && (touchesBorder(l.mask) || box_leaves))
      l.truncation = {*g.px_count_all - cv::countNonZero(l.mask), g.bbox_obj.value_or(BoxXywh{})};
    updateMaskStatistics(l);
    if (!has_amodal && g.visib_fract) l.visib_fract = *g.visib_fract;  // the amodal extent is only in scene_gt_info.json
    if (has_depth) l.px_count_valid = cv::countNonZero(l.mask & (s.depth > 0));
    s.instances.push_back(std::move(l));
  }
  // Keypoints, once every mask is known (the mask rule looks at the other instances).
  for (size_t k = 0; k < im.instances.size(); ++k) {
    const bop::GtInstance& g = im.instances[k];
    InstanceLabel& l = s.instances[k];
    const auto mit = models_.find(g.obj_id);
    geometry::Box3 box;
    if (mit != models_.end()) box = mit->second.box;
    else box.min = box.max = Eigen::Vector3d::Zero();  // an object not learnt: its keypoints are never used
    const auto kps_cam = geometry::keypointsInCamera(geometry::modelKeypoints(box), g.pose);
    for (int q = 0; q < geometry::kNumKeypoints; ++q) {
      Keypoint& kp = l.keypoints[static_cast<size_t>(q)];
      kp.z = kps_cam[static_cast<size_t>(q)].z();
      if (g.keypoints) {
        kp.uv = (*g.keypoints)[static_cast<size_t>(q)].uv;
        kp.visibility = (*g.keypoints)[static_cast<size_t>(q)].visibility;
        continue;
      }
      if (kp.z <= 0) {
        kp.visibility = KeypointVisibility::Outside;
        continue;
      }
      kp.uv = s.camera.project(kps_cam[static_cast<size_t>(q)]);
      if (has_depth) {
        kp.visibility = keypointVisibility(kp.uv, kp.z, s.depth, opts_.visib_tolerance);
        continue;
      }
      const int u = static_cast<int>(std::floor(kp.uv.x() + 0.5)), v = static_cast<int>(std::floor(kp.uv.y() + 0.5));
      if (u < 0 || v < 0 || u >= size.width || v >= size.height) {
        kp.visibility = KeypointVisibility::Outside;
        continue;
      }
      bool hidden = l.mask.at<uchar>(v, u) && !l.mask_visib.at<uchar>(v, u);
      for (size_t o = 0; o < s.instances.size() && !hidden; ++o) hidden = o != k && s.instances[o].mask_visib.at<uchar>(v, u);
      kp.visibility = hidden ? KeypointVisibility::Occluded : KeypointVisibility::Visible;
    }
  }
  return s;
}

Result<Sample> BopSource::loadAugmented(size_t i, std::uint64_t image_seed, const GeneratorConfig& aug, double bg_replace,
                                        BackgroundPhotos* photos) const {
  auto r = load(i);
  if (!r) return r;
  Sample s = std::move(r).value();
  std::mt19937_64 rng(image_seed);
  // Fixed draw order: replace?, photo, augmentation; each drawn whether used or not, so settings do not shift others.
  const bool replace = std::uniform_real_distribution<double>(0.0, 1.0)(rng) < bg_replace;
  BackgroundDraw bg = drawBackground(aug, photos ? static_cast<int>(photos->files().size()) : 0, rng);
  const AugmentDraw a = drawAugment(aug, rng);
  drawProcedural(aug, bg, rng);
  if (replace && bg.procedural != 0) replaceBackground(s, proceduralBackground(bg.procedural, s.rgb.cols, s.rgb.rows));
  else if (replace && photos) replaceBackground(s, photos->frame(bg, s.rgb.cols, s.rgb.rows));
  applyAugment(s, a, aug);
  return s;
}

}  // namespace yk6d::generator
