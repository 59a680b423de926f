// check-labels (check_labels.hpp): render every GT instance with its GT pose and K, compare with the files.
#include "yk6d/generator/check_labels.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>

#include "yk6d/core/stats.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/geometry/keypoints.hpp"
#include "yk6d/model/model.hpp"
#include "yk6d/renderer/renderer.hpp"

namespace yk6d::generator {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr int kMaxExamples = 20;
// Depth PNGs are quantised (0.1 mm in ours, 1 mm in most BOP sets): a keypoint flag is only wrong when the
// depth says so by more than this beyond the occlusion tolerance.
constexpr double kKeypointDepthMargin_m = 0.001;
// All |cam_t_m2c| below this (metres after the mm -> m conversion) means the file was written in metres.
constexpr double kMetresSuspicion_m = 0.010;

struct ObjectAcc {
  ObjectCheck c;
  double iou_mask_sum = 0, iou_visib_sum = 0;
};

struct LoadedModel {
  bop::ModelInfo info;
  renderer::MeshHandle mesh = 0;  // on the image-sized renderer
  // For bop_toolkit's 3x canvas: the mesh, uploaded there only when one of its instances reaches the border.
  model::Mesh geometry;
  std::optional<renderer::MeshHandle> wide_mesh;
};

// Two renderers: one for image-sized frames, one for truncated instances alone on bop_toolkit's canvas
// (3 x 3 images, the image in the middle; one frame in flight, so that its large targets exist once). The
// second is built on first need: most datasets have nothing at the border.
struct Renderers {
  std::string device;  // empty: the builder's default
  std::optional<renderer::Renderer> image, wide;
};

// The renderer in slot, built on first need (frames_in_flight 0: the builder's default).
Result<renderer::Renderer*> buildRenderer(std::optional<renderer::Renderer>& slot, const std::string& device,
                                          int frames_in_flight) {
  if (!slot) {
    renderer::RendererBuilder builder;
    if (!device.empty()) builder.device(device);
    if (frames_in_flight > 0) builder.maxFramesInFlight(frames_in_flight);
    auto r = builder.build();
    if (!r) return Error{r.error()};
    slot.emplace(std::move(r).value());
  }
  return &*slot;
}

// Model lm's mesh on the 3x-canvas renderer, both made on first need.
Result<renderer::MeshHandle> wideMesh(Renderers& ren, LoadedModel& lm) {
  if (lm.wide_mesh) return *lm.wide_mesh;
  auto wide = buildRenderer(ren.wide, ren.device, /*frames_in_flight=*/1);
  if (!wide) return Error{wide.error()};
  auto h = (*wide)->addMesh(lm.geometry);
  if (!h) return Error{h.error()};
  lm.wide_mesh = *h;
  return *h;
}

struct SceneImages {
  std::string split;
  std::string dir;
  std::vector<bop::ImageGt> images;
};

using ImageRef = std::pair<std::size_t, std::size_t>;  // (scene, image) in the scene list

// Failures of one instance, each a short reason ("mask IoU 0.912").
using Reasons = std::vector<std::string>;

// The largest of the values seen so far, unknown until the first.
template <typename T>
void keepMax(std::optional<T>& m, T v) {
  m = m ? std::max(*m, v) : v;
}

bool hasSceneFolder(const fs::path& dir) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (e.is_directory(ec) && !name.empty() && name.find_first_not_of("0123456789") == std::string::npos &&
        fs::exists(e.path() / "scene_gt.json", ec))
      return true;
  }
  return false;
}

// Stored mask as CV_8U 0/255 (BOP masks are 0/255; some tools write 0/1). Empty if missing or undecodable.
cv::Mat readMask(const fs::path& p) {
  const cv::Mat m = cv::imread(p.string(), cv::IMREAD_GRAYSCALE);
  if (m.empty()) return m;
  return m > 0;
}

double iou(const cv::Mat& a, const cv::Mat& b) {
  const int uni = cv::countNonZero(a | b);
  return uni > 0 ? static_cast<double>(cv::countNonZero(a & b)) / uni : 1.0;
}

// The stored box against the mask's own, both as bop_toolkit writes them (w = x_max - x_min), so a correct box
// matches exactly and the tolerance is real slack.
bool boxesMatch(const BoxXywh& stored, const BoxXywh& r, int tol) {
  if (r.empty()) return stored.empty();
  return std::abs(stored.x - r.x) <= tol && std::abs(stored.y - r.y) <= tol && std::abs(stored.w - r.w) <= tol &&
         std::abs(stored.h - r.h) <= tol;
}

bool boxMatches(const BoxXywh& stored, const cv::Mat& mask, int tol) { return boxesMatch(stored, maskBox(mask), tol); }

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

// Keypoint visibility flag against the depth image around its pixel (3x3, so that silhouette edges do not
// count): wrong only when every neighbour contradicts it by more than the quantisation margin.
bool occlusionFlagContradicted(const Keypoint& kp, double z, const cv::Mat& depth_m, double tol) {
  const int u0 = static_cast<int>(std::floor(kp.uv.x() + 0.5)), v0 = static_cast<int>(std::floor(kp.uv.y() + 0.5));
  bool all_occluded = true, all_clear = true, any = false;
  for (int v = v0 - 1; v <= v0 + 1; ++v)
    for (int u = u0 - 1; u <= u0 + 1; ++u) {
      if (u < 0 || v < 0 || u >= depth_m.cols || v >= depth_m.rows) continue;
      any = true;
      const float d = depth_m.at<float>(v, u);
      if (!(d > 0 && d < z - tol - kKeypointDepthMargin_m)) all_occluded = false;
      if (!(d <= 0 || d > z - tol + kKeypointDepthMargin_m)) all_clear = false;
    }
  if (!any) return false;
  if (kp.visibility == KeypointVisibility::Visible) return all_occluded;
  if (kp.visibility == KeypointVisibility::Occluded) return all_clear;
  return false;
}

// ------------------------------------------------------------------------------------------- steps

// The split folders: as given, else every folder with scene folders (test, train_pbr, ...).
Result<std::vector<std::string>> findSplits(const fs::path& root, const std::vector<std::string>& given) {
  if (!given.empty()) return given;
  std::error_code ec;
  std::vector<std::string> splits;
  for (const auto& e : fs::directory_iterator(root, ec))
    if (e.is_directory(ec) && hasSceneFolder(e.path())) splits.push_back(e.path().filename().string());
  std::sort(splits.begin(), splits.end());
  if (splits.empty()) return makeError(root.string(), "no split folder with scenes (SPLIT/000000/scene_gt.json)");
  return splits;
}

// Every scene's GT. An object without a models_info.json entry is an error; a scene without its own
// scene_camera.json is a problem (the reader falls back on camera.json's K, the trainer refuses it).
// A folder yk6d generate wrote records its count and images_per_scene (yk6d_generate.yaml): a merge that lacks a
// shard, or a run that was stopped, has fewer scenes or images than that, and its labels alone look fine.
void checkCompleteness(const fs::path& root, const std::vector<std::string>& splits, const std::vector<SceneImages>& scenes,
                       CheckLabelsReport& rep) {
  const fs::path settings = root / "yk6d_generate.yaml";
  std::error_code ec;
  if (!fs::exists(settings, ec)) return;
  long long count = 0, per_scene = 0;
  std::string split;
  try {
    const YAML::Node n = YAML::LoadFile(settings.string());
    count = n["count"].as<long long>();
    per_scene = n["images_per_scene"].as<long long>();
    split = n["split"].as<std::string>();
  } catch (const YAML::Exception& e) {
    rep.problems.push_back(settings.string() + ": unreadable count, images_per_scene or split (" + e.what() + ")");
    return;
  }
  if (count < 1 || per_scene < 1) {
    rep.problems.push_back(settings.string() + ": count and images_per_scene must be positive");
    return;
  }
  if (std::find(splits.begin(), splits.end(), split) == splits.end()) return;  // that split was not asked for
  std::map<int, long long> found;  // scene_id -> images
  for (const auto& sc : scenes)
    if (sc.split == split && !sc.images.empty()) found[sc.images.front().scene_id] = static_cast<long long>(sc.images.size());
  const long long n_scenes = (count + per_scene - 1) / per_scene;
  std::vector<std::string> wrong;
  long long present = 0;
  for (long long k = 0; k < n_scenes; ++k) {
    const long long expected = std::min(per_scene, count - k * per_scene);
    const auto it = found.find(static_cast<int>(k));
    const long long have = it == found.end() ? 0 : it->second;
    present += std::min(have, expected);
    if (have != expected)
      wrong.push_back(bop::sceneDirName(static_cast<int>(k)) + (have ? " (" + std::to_string(have) + " of " + std::to_string(expected) + ")" : ""));
  }
  if (wrong.empty()) return;
  std::string list;
  for (std::size_t i = 0; i < wrong.size() && i < 5; ++i) list += (i ? ", " : "") + wrong[i];
  if (wrong.size() > 5) list += ", ... (" + std::to_string(wrong.size()) + " scenes)";
  rep.problems.push_back(settings.string() + ": count " + std::to_string(count) + " but " + split + "/ holds " +
                         std::to_string(present) + " of those images; incomplete or missing scenes: " + list +
                         " (a shard not copied in, or a run not finished: rerun yk6d generate with the same settings)");
}

Result<std::vector<SceneImages>> readScenes(const fs::path& root, const std::vector<std::string>& splits,
                                            const std::map<int, bop::ModelInfo>& infos, const std::string& infos_path,
                                            CheckLabelsReport& rep) {
  std::error_code ec;
  std::vector<SceneImages> scenes;
  for (const std::string& split : splits) {
    auto reader = bop::Reader::open((root / split).string());
    if (!reader) return Error{reader.error()};
    for (int scene_id : reader->sceneIds()) {
      auto images = reader->scene(scene_id);
      if (!images) return Error{images.error()};
      for (const auto& im : *images)
        for (const auto& g : im.instances)
          if (!infos.count(g.obj_id))
            return makeError(infos_path, "no object " + std::to_string(g.obj_id) + " (used in " + reader->sceneDir(scene_id) +
                                             "/scene_gt.json)");
      rep.images_total += static_cast<int>(images->size());
      const fs::path cam = fs::path(reader->sceneDir(scene_id)) / "scene_camera.json";
      if (!fs::exists(cam, ec)) rep.problems.push_back(cam.string() + ": missing (every BOP scene has one: K of each image)");
      scenes.push_back({split, reader->sceneDir(scene_id), std::move(images).value()});
    }
  }
  return scenes;
}

// Units of the translations: BOP wants mm, and objects nearer than 1 cm to the lens do not occur in practice.
Reasons checkTranslationUnits(const std::vector<SceneImages>& scenes, double& median_mm) {
  std::vector<double> t_norms_m;
  for (const auto& sc : scenes)
    for (const auto& im : sc.images)
      for (const auto& g : im.instances) t_norms_m.push_back(g.pose.t_m2c.norm());
  median_mm = median(t_norms_m) * geometry::kMillimetresPerMetre;
  if (t_norms_m.empty()) return {};
  const double largest_m = *std::max_element(t_norms_m.begin(), t_norms_m.end());
  if (largest_m >= kMetresSuspicion_m) return {};
  return {"cam_t_m2c: every translation is below 10 (largest " + fmt("%.4g", largest_m * 1e3) +
          "): the poses look like metres, BOP wants millimetres"};
}

// All images, or max_images of them spread evenly.
std::vector<ImageRef> pickImages(const std::vector<SceneImages>& scenes, int max_images) {
  std::vector<ImageRef> todo;
  for (std::size_t s = 0; s < scenes.size(); ++s)
    for (std::size_t i = 0; i < scenes[s].images.size(); ++i) todo.emplace_back(s, i);
  if (max_images <= 0 || static_cast<std::size_t>(max_images) >= todo.size()) return todo;
  std::vector<ImageRef> picked;
  for (int k = 0; k < max_images; ++k) picked.push_back(todo[k * todo.size() / max_images]);
  return picked;
}

// models_info.json against the PLY: a unit slip shows as a factor 1000 (or 10) in the diameter.
Reasons checkModelInfo(int obj_id, const bop::ModelInfo& info, const model::Model& ply, const std::string& ply_name,
                       const CheckLabelsOptions& opts) {
  Reasons why;
  const double d_info = info.diameter, d_ply = ply.diameter;
  const std::string obj = "object " + std::to_string(obj_id);
  if (d_info < 1e-3)
    why.push_back("models_info.json: " + obj + " diameter " + fmt("%.4g", d_info * 1e3) + ": looks like metres, BOP wants millimetres");
  if (std::abs(d_info - d_ply) > opts.max_model_rel_error * d_ply) {
    why.push_back("models_info.json: " + obj + " diameter " + fmt("%.4g", d_info * 1e3) + " mm but " + ply_name +
                  " (read as mm) gives " + fmt("%.4g", d_ply * 1e3) + " mm (ratio " + fmt("%.4g", d_info / d_ply) + ")");
  } else {
    const double box_err = std::max((info.box.min - ply.box.min).cwiseAbs().maxCoeff(), (info.box.max - ply.box.max).cwiseAbs().maxCoeff());
    if (box_err > opts.max_model_rel_error * d_ply)
      why.push_back("models_info.json: " + obj + " min_*/size_* differ from " + ply_name + "'s box by " + fmt("%.3g", box_err * 1e3) + " mm");
  }
  return why;
}

// The models the chosen images use, on the renderer (built on first need), each checked against its
// models_info.json entry. Read as the poses refer to them: the PLY's own frame in mm (no re-centring), like
// bop_toolkit.
Result<std::map<int, LoadedModel>> loadModels(const fs::path& models_dir, const std::map<int, bop::ModelInfo>& infos,
                                              const std::vector<SceneImages>& scenes, const std::vector<ImageRef>& todo,
                                              const CheckLabelsOptions& opts, Renderers& ren, std::vector<std::string>& problems) {
  std::map<int, LoadedModel> models;
  for (const auto& [s, i] : todo)
    for (const auto& g : scenes[s].images[i].instances) {
      if (models.count(g.obj_id)) continue;
      auto image = buildRenderer(ren.image, ren.device, /*frames_in_flight=*/0);
      if (!image) return Error{image.error()};
      char name[32];
      std::snprintf(name, sizeof name, "obj_%06d.ply", g.obj_id);
      model::LoadOptions lo;
      lo.unit = model::Unit::Millimetre;
      lo.recentre = false;
      lo.load_textures = false;
      auto m = model::loadModel((models_dir / name).string(), lo);
      if (!m) return Error{m.error()};
      LoadedModel lm;
      lm.info = infos.at(g.obj_id);
      auto h = (*image)->addMesh(m->mesh);
      if (!h) return Error{h.error()};
      lm.mesh = *h;
      for (auto& why : checkModelInfo(g.obj_id, lm.info, *m, name, opts)) problems.push_back(std::move(why));
      lm.geometry = std::move(m->mesh);
      models[g.obj_id] = std::move(lm);
    }
  return models;
}

// Clip planes that hold the instances gs: near half-way to the nearest surface (at most 5 cm), far at twice the
// farthest (at least 1 m).
void fitClipPlanes(renderer::Frame& f, const std::vector<bop::GtInstance>& gs, const std::map<int, LoadedModel>& models) {
  double far_m = 1.0, nearest_m = 1e9;
  for (const auto& g : gs) {
    const double d = models.at(g.obj_id).info.diameter;  // m
    far_m = std::max(far_m, 2.0 * (g.pose.t_m2c.z() + d));
    nearest_m = std::min(nearest_m, g.pose.t_m2c.z() - d / 2);
  }
  f.near_m = std::clamp(0.5 * nearest_m, 0.001, 0.05);
  f.far_m = far_m;
}

// Each instance alone (amodal), then, with several, all together with ids k + 1 (visible): n or n + 1 results.
Result<std::vector<renderer::FrameResult>> renderImage(renderer::Renderer& ren, const bop::ImageGt& im,
                                                       const std::map<int, LoadedModel>& models) {
  std::vector<renderer::FrameResult> results;
  const int n = static_cast<int>(im.instances.size());
  if (n == 0) return results;
  std::vector<renderer::Frame> frames;
  renderer::Frame all;
  all.camera = im.camera;
  fitClipPlanes(all, im.instances, models);
  for (int k = 0; k < n; ++k) {
    renderer::Instance inst;
    inst.mesh = models.at(im.instances[k].obj_id).mesh;
    inst.pose = im.instances[k].pose;
    inst.id = static_cast<std::uint16_t>(k + 1);
    all.instances.push_back(inst);
    renderer::Frame alone = all;
    alone.instances = {inst};
    alone.instances[0].id = 1;
    frames.push_back(std::move(alone));
  }
  if (n > 1) frames.push_back(std::move(all));
  auto ok = ren.render(frames, results);
  if (!ok) return Error{ok.error()};
  return results;
}

// Whether the projected 3D box (a superset of the silhouette) leaves the image or straddles the camera plane.
// The in-image mask touching the border is not enough: a model of disconnected parts (a shower head and its
// hose) can reach beyond the border with a mask that stays inside.
bool boxLeavesImage(const geometry::Box3& box, const geometry::Pose& pose, const geometry::PinholeCamera& cam) {
  for (int i = 0; i < geometry::kNumCorners; ++i) {
    const Eigen::Vector3d p = pose.apply(box.corner(i));
    if (p.z() <= 1e-6) return true;
    if (!cam.inImage(cam.project(p))) return true;
  }
  return false;
}

// The silhouette beyond the border of each instance whose render alone (renderImage's first n results) touches
// it, or whose 3D box leaves the image, as bop_toolkit's calc_gt_info finds it: the instance alone on a canvas
// of 3 x 3 images, the image in the middle. Independent of the generator, which renders the eight tiles around
// the image one by one.
Result<std::vector<Truncation>> renderTruncation(Renderers& ren, const bop::ImageGt& im, std::map<int, LoadedModel>& models,
                                                 const std::vector<renderer::FrameResult>& alone) {
  const int n = static_cast<int>(im.instances.size()), W = im.camera.width, H = im.camera.height;
  std::vector<Truncation> out(static_cast<size_t>(n));
  std::vector<renderer::Frame> frames;
  std::vector<int> which;
  for (int k = 0; k < n; ++k) {
    const cv::Mat ids(H, W, CV_16U, const_cast<std::uint16_t*>(alone[static_cast<size_t>(k)].ids.data()));
    const bop::GtInstance& g = im.instances[static_cast<size_t>(k)];
    if (!touchesBorder(ids != 0) && !boxLeavesImage(models.at(g.obj_id).info.box, g.pose, im.camera)) continue;
    renderer::Frame f;
    f.camera = im.camera;
    f.camera.K(0, 2) += W;
    f.camera.K(1, 2) += H;
    f.camera.width = 3 * W;
    f.camera.height = 3 * H;
    fitClipPlanes(f, {g}, models);
    f.read_color = f.read_depth = false;
    renderer::Instance inst;
    auto mesh = wideMesh(ren, models.at(g.obj_id));
    if (!mesh) return Error{mesh.error()};
    inst.mesh = *mesh;
    inst.pose = g.pose;
    inst.id = 1;
    f.instances = {inst};
    frames.push_back(std::move(f));
    which.push_back(k);
  }
  if (frames.empty()) return out;
  std::vector<renderer::FrameResult> results;
  auto ok = ren.wide->render(frames, results);
  if (!ok) return Error{ok.error()};
  for (size_t j = 0; j < which.size(); ++j) {
    const cv::Mat big = cv::Mat(3 * H, 3 * W, CV_16U, results[j].ids.data()) != 0;
    Truncation& t = out[static_cast<size_t>(which[j])];
    t.px_outside = cv::countNonZero(big) - cv::countNonZero(big(cv::Rect(W, H, W, H)));
    t.bbox_full = maskBox(big);
    t.bbox_full.x -= W, t.bbox_full.y -= H;
  }
  return out;
}

// The image's depth in metres (0 = no measurement); empty when the dataset has none or its size is wrong (a
// problem, reported once: usually every image of a dataset is affected).
Result<cv::Mat> readDepth(const bop::ImageGt& im, int& bad_size_images, std::vector<std::string>& problems) {
  cv::Mat depth_m;
  if (im.depth_path.empty()) return depth_m;
  const cv::Mat raw = cv::imread(im.depth_path, cv::IMREAD_ANYDEPTH);
  if (raw.empty()) return makeError(im.depth_path, "cannot decode depth image");
  const int W = im.camera.width, H = im.camera.height;
  if (raw.cols != W || raw.rows != H) {
    if (bad_size_images++ == 0)
      problems.push_back(im.depth_path + ": " + std::to_string(raw.cols) + "x" + std::to_string(raw.rows) +
                         " but the image is " + std::to_string(W) + "x" + std::to_string(H));
    return depth_m;
  }
  raw.convertTo(depth_m, CV_32F, im.depth_scale * geometry::kMetresPerMillimetre);
  return depth_m;
}

// What the render says about one instance: its amodal and visible silhouettes, the visible pixels the depth
// image cannot call (not scored), and the depth image / rendered depth ratio over its visible pixels.
struct RenderedInstance {
  cv::Mat amodal, visible, unsure;
  std::optional<double> depth_ratio;
};

RenderedInstance renderedInstance(const std::vector<renderer::FrameResult>& results, int n, int k, const cv::Mat& depth_m,
                                  int W, int H, const CheckLabelsOptions& opts) {
  const renderer::FrameResult& alone = results[static_cast<size_t>(k)];
  const renderer::FrameResult& together = results[static_cast<size_t>(n > 1 ? n : 0)];
  const cv::Mat ids_alone(H, W, CV_16U, const_cast<std::uint16_t*>(alone.ids.data()));
  const cv::Mat ids_all(H, W, CV_16U, const_cast<std::uint16_t*>(together.ids.data()));
  const cv::Mat depth_alone(H, W, CV_32F, const_cast<float*>(alone.depth.data()));
  RenderedInstance r;
  r.amodal = ids_alone != 0;
  r.visible = ids_all == (k + 1);
  if (depth_m.empty()) return r;
  // Scale check on what only GT objects would hide; then clutter the labels do not know about. Nearer than the
  // model by more than visib_depth_tolerance_m is occluded (bop_toolkit's rule for sensor depth); by less than
  // visib_depth_certain_m is the model itself (rendered depth, quantised); in between is a real occluder close
  // to the surface or sensor noise, and the two rules disagree there.
  const cv::Mat sample = r.visible & (depth_m > 0);
  std::vector<double> ratios;
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
      if (sample.at<std::uint8_t>(v, u)) ratios.push_back(depth_m.at<float>(v, u) / depth_alone.at<float>(v, u));
  if (!ratios.empty()) r.depth_ratio = median(std::move(ratios));
  const cv::Mat occluded_below = depth_alone - opts.visib_depth_tolerance_m;
  const cv::Mat visible_above = depth_alone - opts.visib_depth_certain_m;
  const cv::Mat occluded = sample & (depth_m < occluded_below);
  r.unsure = sample & (depth_m < visible_above) & ~occluded;
  r.visible.setTo(0, occluded);
  return r;
}

// Which of a scene's files exist: what the scene's instances can be checked against.
struct SceneFiles {
  bool mask = false, mask_visib = false;
};

// The stored masks of one instance (empty when missing, unreadable or of the wrong size).
struct StoredMasks {
  cv::Mat mask, mask_visib;
};

// mask/ and mask_visib/ against the render, by IoU over the pixels both can call.
Reasons checkMasks(const fs::path& scene_dir, const std::string& stem, const SceneFiles& files, const RenderedInstance& rendered,
                   int W, int H, const CheckLabelsOptions& opts, ObjectAcc& a, StoredMasks& stored) {
  Reasons why;
  auto compare = [&](const char* folder, const cv::Mat& render, const cv::Mat& dont_care, cv::Mat& file_mask, int& scored,
                     double& sum, std::optional<double>& mn) {
    const fs::path p = scene_dir / folder / stem;
    file_mask = readMask(p);
    if (file_mask.empty()) {
      why.push_back(p.string() + " missing or unreadable");
      return;
    }
    if (file_mask.cols != W || file_mask.rows != H) {
      why.push_back(p.string() + " is " + std::to_string(file_mask.cols) + "x" + std::to_string(file_mask.rows));
      file_mask = cv::Mat();
      return;
    }
    cv::Mat a_scored = file_mask.clone(), b_scored = render.clone();
    if (!dont_care.empty()) {
      a_scored.setTo(0, dont_care);
      b_scored.setTo(0, dont_care);
    }
    if (std::max(cv::countNonZero(a_scored), cv::countNonZero(b_scored)) < opts.min_mask_px) return;
    const double q = iou(a_scored, b_scored);
    ++scored;
    sum += q;
    mn = mn ? std::min(*mn, q) : q;
    if (q < opts.min_iou) why.push_back(std::string(folder) + " IoU " + fmt("%.3f", q));
  };
  if (files.mask) compare("mask", rendered.amodal, cv::Mat(), stored.mask, a.c.mask_scored, a.iou_mask_sum, a.c.iou_mask_min);
  if (files.mask_visib)
    compare("mask_visib", rendered.visible, rendered.unsure, stored.mask_visib, a.c.visib_scored, a.iou_visib_sum, a.c.iou_visib_min);
  return why;
}

// scene_gt_info.json (pixel counts, visib_fract, boxes) against the stored masks, and for the silhouette
// beyond the border against the render on bop_toolkit's canvas.
Reasons checkInfo(const bop::GtInstance& g, const StoredMasks& stored, const Truncation& outside, const cv::Mat& depth_m,
                  const CheckLabelsOptions& opts, ObjectCheck& c) {
  Reasons why;
  auto count_check = [&](const char* name, const std::optional<int>& stored_count, int counted, int slack = 0,
                         const char* counted_in = "the mask") {
    if (!stored_count) return;
    const int err = std::abs(*stored_count - counted);
    keepMax(c.px_count_max_error, std::max(0, err - slack));
    if (err > opts.max_px_count_error + slack)
      why.push_back(std::string(name) + " " + std::to_string(*stored_count) + " but " + counted_in + " has " + std::to_string(counted));
  };
  if (!stored.mask.empty()) {
    // The part beyond the border comes from another render (and after an augmentation, from warping the
    // generator's): 1% of the silhouette, or a pixel of its box, may differ at its edges.
    const int n_all = cv::countNonZero(stored.mask) + outside.px_outside;
    count_check("px_count_all", g.px_count_all, n_all, outside.px_outside > 0 ? n_all / 100 : 0,
                outside.px_outside > 0 ? "the silhouette (mask/ and beyond the border)" : "the mask");
    if (!depth_m.empty()) count_check("px_count_valid", g.px_count_valid, cv::countNonZero(stored.mask & (depth_m > 0)));
    const int n_vis = stored.mask_visib.empty() ? -1 : cv::countNonZero(stored.mask_visib);
    // bop_toolkit's box is of the whole silhouette, and -1s when nothing is visible.
    if (g.bbox_obj && !(n_vis == 0 && g.bbox_obj->empty())) {
      const bool ok = outside.px_outside > 0 ? boxesMatch(*g.bbox_obj, outside.bbox_full, opts.max_bbox_error_px + 1)
                                             : boxMatches(*g.bbox_obj, stored.mask, opts.max_bbox_error_px);
      if (!ok) why.push_back(outside.px_outside > 0 ? "bbox_obj does not bound the silhouette (beyond the border too)"
                                                    : "bbox_obj does not bound mask/");
    }
    if (n_vis >= 0) {
      count_check("px_count_visib", g.px_count_visib, n_vis);
      if (g.visib_fract) {
        const double err = std::abs(*g.visib_fract - (n_all > 0 ? static_cast<double>(n_vis) / n_all : 0.0));
        keepMax(c.visib_fract_max_error, err);
        if (err > opts.max_visib_fract_error) why.push_back("visib_fract off by " + fmt("%.3f", err));
      }
    }
  }
  if (!stored.mask_visib.empty() && g.bbox_visib && !boxMatches(*g.bbox_visib, stored.mask_visib, opts.max_bbox_error_px))
    why.push_back("bbox_visib does not bound mask_visib/");
  return why;
}

// scene_gt_kp.json: the 3D box corners + origin re-projected from the GT pose, and the visibility flags
// against the image bounds and (with depth) the depth image.
Reasons checkKeypoints(const bop::GtInstance& g, const geometry::Box3& box, const geometry::PinholeCamera& cam, const cv::Mat& depth_m,
                       const CheckLabelsOptions& opts, ObjectCheck& c) {
  if (!g.keypoints) return {};
  const geometry::Keypoints3 kps_model = geometry::modelKeypoints(box);
  double max_err = 0;
  int bad_flags = 0;
  for (int j = 0; j < geometry::kNumKeypoints; ++j) {
    const Keypoint& kp = (*g.keypoints)[j];
    const Eigen::Vector3d p_cam = g.pose.apply(kps_model[j]);
    if (p_cam.z() <= 0) {  // behind the camera: no pixel, must be flagged outside
      if (kp.visibility != KeypointVisibility::Outside) ++bad_flags;
      continue;
    }
    max_err = std::max(max_err, (cam.project(p_cam) - kp.uv).norm());
    const bool inside = cam.inImage(kp.uv);
    if (inside != (kp.visibility != KeypointVisibility::Outside)) ++bad_flags;
    else if (inside && !depth_m.empty() && occlusionFlagContradicted(kp, p_cam.z(), depth_m, opts.keypoint_occlusion_tolerance_m))
      ++bad_flags;
  }
  keepMax(c.keypoint_max_error_px, max_err);
  Reasons why;
  if (max_err > opts.max_keypoint_error_px) why.push_back("keypoints off by " + fmt("%.3g", max_err) + " px");
  if (bad_flags > 0) why.push_back(std::to_string(bad_flags) + " keypoint visibility flags wrong");
  return why;
}

void append(Reasons& to, Reasons from) {
  for (auto& r : from) to.push_back(std::move(r));
}

// What a scene lacks, counted once per scene from its first image; and what is therefore not checked.
void countMissing(const fs::path& scene_dir, const bop::ImageGt& first, SceneFiles& files, std::map<std::string, int>& missing) {
  std::error_code ec;
  files.mask = fs::is_directory(scene_dir / "mask", ec);
  files.mask_visib = fs::is_directory(scene_dir / "mask_visib", ec);
  if (!files.mask) ++missing["mask/"];
  if (!files.mask_visib) ++missing["mask_visib/"];
  if (!first.instances.empty() && !first.instances[0].keypoints) ++missing["scene_gt_kp.json"];
  if (!first.instances.empty() && !first.instances[0].px_count_all && !first.instances[0].visib_fract) ++missing["scene_gt_info.json"];
  if (first.depth_path.empty()) ++missing["depth/"];
}

std::vector<std::string> missingNotes(const std::map<std::string, int>& missing) {
  static const std::map<std::string, std::string> consequence = {
      {"mask/", "amodal masks not checked"},
      {"mask_visib/", "visible masks not checked"},
      {"scene_gt_info.json", "px_count_*, visib_fract and bboxes not checked"},
      {"scene_gt_kp.json", "keypoints not checked"},
      {"depth/", "occluders without labels not allowed for, depth scale not checked"}};
  std::vector<std::string> notes;
  for (const auto& [what, count] : missing)
    notes.push_back("no " + what + " in " + std::to_string(count) + " scene(s): " + consequence.at(what));
  return notes;
}

}  // namespace

Result<CheckLabelsReport> checkLabels(const std::string& dataset_dir, const CheckLabelsOptions& opts) {
  std::error_code ec;
  CheckLabelsReport rep;
  rep.dataset_dir = dataset_dir;
  const fs::path root(dataset_dir);
  if (!fs::is_directory(root, ec)) return makeError(dataset_dir, "no such folder (expected a BOP dataset root)");
  const fs::path models_dir = root / "models";
  const std::string infos_path = (models_dir / "models_info.json").string();
  auto infos = bop::readModelsInfo(infos_path);
  if (!infos) return Error{infos.error()};
  auto splits = findSplits(root, opts.splits);
  if (!splits) return Error{splits.error()};
  rep.splits = *splits;
  auto scenes = readScenes(root, rep.splits, *infos, infos_path, rep);
  if (!scenes) return Error{scenes.error()};
  checkCompleteness(root, rep.splits, *scenes, rep);
  append(rep.problems, checkTranslationUnits(*scenes, rep.median_translation_mm));
  const std::vector<ImageRef> todo = pickImages(*scenes, opts.max_images);
  Renderers ren;
  ren.device = opts.device;
  auto models = loadModels(models_dir, *infos, *scenes, todo, opts, ren, rep.problems);
  if (!models) return Error{models.error()};

  if (opts.progress) opts.progress(0, static_cast<int>(todo.size()));
  std::map<int, ObjectAcc> acc;
  std::map<std::string, int> missing;  // "what is missing" -> scenes
  std::vector<double> depth_ratios;
  bool any_geometry_check = false;
  int bad_depth_images = 0, done = 0;
  std::size_t last_scene = static_cast<std::size_t>(-1);
  SceneFiles files;
  for (const auto& [s, i] : todo) {
    const SceneImages& sc = (*scenes)[s];
    const bop::ImageGt& im = sc.images[i];
    const fs::path scene_dir(sc.dir);
    if (s != last_scene) countMissing(scene_dir, im, files, missing);
    last_scene = s;
    const int W = im.camera.width, H = im.camera.height;
    auto results = renderImage(*ren.image, im, *models);
    if (!results) return Error{results.error()};
    auto truncation = renderTruncation(ren, im, *models, *results);
    if (!truncation) return Error{truncation.error()};
    auto depth_m = readDepth(im, bad_depth_images, rep.problems);
    if (!depth_m) return Error{depth_m.error()};

    for (int k = 0; k < static_cast<int>(im.instances.size()); ++k) {
      const bop::GtInstance& g = im.instances[static_cast<size_t>(k)];
      ObjectAcc& a = acc[g.obj_id];
      a.c.obj_id = g.obj_id;
      ++a.c.instances;
      ++rep.instances;
      Reasons why;
      if (g.pose.t_m2c.z() <= 0) why.push_back("behind the camera (t_z " + fmt("%.4g", g.pose.t_m2c.z() * 1e3) + " mm)");
      const RenderedInstance rendered = renderedInstance(*results, static_cast<int>(im.instances.size()), k, *depth_m, W, H, opts);
      if (rendered.depth_ratio) depth_ratios.push_back(*rendered.depth_ratio);
      StoredMasks stored;
      append(why, checkMasks(scene_dir, bop::maskName(im.im_id, k), files, rendered, W, H, opts, a, stored));
      append(why, checkInfo(g, stored, (*truncation)[static_cast<size_t>(k)], *depth_m, opts, a.c));
      append(why, checkKeypoints(g, models->at(g.obj_id).info.box, im.camera, *depth_m, opts, a.c));
      any_geometry_check |= !stored.mask.empty() || !stored.mask_visib.empty() || g.keypoints.has_value();
      if (why.empty()) continue;
      ++a.c.failures;
      ++rep.failed_instances;
      if (static_cast<int>(rep.examples.size()) < kMaxExamples) {
        std::string line = sc.split + "/" + bop::sceneDirName(im.scene_id) + " image " + std::to_string(im.im_id) + " gt " +
                           std::to_string(k) + " (obj " + std::to_string(g.obj_id) + "):";
        for (std::size_t w = 0; w < why.size(); ++w) line += (w ? "; " : " ") + why[w];
        rep.examples.push_back(line);
      }
    }
    ++rep.images;
    if (opts.progress) opts.progress(++done, static_cast<int>(todo.size()));
  }

  rep.notes = missingNotes(missing);
  if (!depth_ratios.empty()) {
    rep.depth_ratio = median(depth_ratios);
    if (std::abs(*rep.depth_ratio - 1.0) > opts.max_depth_scale_error)
      rep.problems.push_back("depth: depth image x depth_scale is " + fmt("%.4g", *rep.depth_ratio) +
                             " x the rendered depth (median over visible pixels): depth_scale or units wrong");
  }
  if (rep.instances == 0) rep.problems.push_back("no GT instances to check");
  else if (!any_geometry_check) rep.problems.push_back("no mask/, mask_visib/ or scene_gt_kp.json: poses cannot be checked");

  for (auto& [obj_id, a] : acc) {
    if (a.c.mask_scored) a.c.iou_mask_mean = a.iou_mask_sum / a.c.mask_scored;
    if (a.c.visib_scored) a.c.iou_visib_mean = a.iou_visib_sum / a.c.visib_scored;
    rep.objects.push_back(a.c);
  }
  const double pass_fraction = rep.instances ? 1.0 - static_cast<double>(rep.failed_instances) / rep.instances : 0.0;
  rep.passed = rep.problems.empty() && pass_fraction >= opts.min_pass_fraction;
  return rep;
}

// ---------------------------------------------------------------------------------------------- output

namespace {

template <typename T>
std::string cell(const std::optional<T>& v, const char* f) { return v ? fmt(f, static_cast<double>(*v)) : std::string("-"); }

}  // namespace

std::string formatReport(const CheckLabelsReport& rep, const CheckLabelsOptions& opts) {
  std::string out;
  char line[512];
  std::string splits;
  for (const auto& s : rep.splits) splits += (splits.empty() ? "" : ", ") + s;
  std::snprintf(line, sizeof line, "check-labels %s (%s): %d of %d images, %d instances\n", rep.dataset_dir.c_str(),
                splits.c_str(), rep.images, rep.images_total, rep.instances);
  out += line;
  std::snprintf(line, sizeof line, "%6s %9s %18s %18s %11s %10s %9s\n", "obj_id", "instances", "IoU mask mean/min",
                "IoU visib mean/min", "visib_fract", "kp err px", "failures");
  out += line;
  for (const auto& o : rep.objects) {
    const std::string m = cell(o.iou_mask_mean, "%.4f") + "/" + cell(o.iou_mask_min, "%.4f");
    const std::string v = cell(o.iou_visib_mean, "%.4f") + "/" + cell(o.iou_visib_min, "%.4f");
    std::snprintf(line, sizeof line, "%6d %9d %18s %18s %11s %10s %9d\n", o.obj_id, o.instances, m.c_str(), v.c_str(),
                  cell(o.visib_fract_max_error, "%.4f").c_str(), cell(o.keypoint_max_error_px, "%.4f").c_str(), o.failures);
    out += line;
  }
  std::snprintf(line, sizeof line, "units: median |cam_t_m2c| %.1f mm; depth/rendered %s\n", rep.median_translation_mm,
                cell(rep.depth_ratio, "%.4f").c_str());
  out += line;
  for (const auto& n : rep.notes) out += "note: " + n + "\n";
  for (const auto& p : rep.problems) out += "FAIL: " + p + "\n";
  for (const auto& e : rep.examples) out += "  " + e + "\n";
  if (rep.failed_instances > static_cast<int>(rep.examples.size()))
    out += "  ... " + std::to_string(rep.failed_instances - static_cast<int>(rep.examples.size())) + " more\n";
  std::snprintf(line, sizeof line,
                "%s: %d of %d instances failed (allowed %.1f%%; mask IoU >= %.3f, keypoints <= %.3g px)\n",
                rep.passed ? "PASS" : "FAIL", rep.failed_instances, rep.instances, 100.0 * (1.0 - opts.min_pass_fraction),
                opts.min_iou, opts.max_keypoint_error_px);
  out += line;
  return out;
}

std::string reportJson(const CheckLabelsReport& rep, const CheckLabelsOptions& opts) {
  auto opt = [](const auto& v) { return v ? json(*v) : json(nullptr); };
  json j;
  j["dataset"] = rep.dataset_dir;
  j["splits"] = rep.splits;
  j["passed"] = rep.passed;
  j["images"] = rep.images;
  j["images_total"] = rep.images_total;
  j["instances"] = rep.instances;
  j["failed_instances"] = rep.failed_instances;
  j["median_translation_mm"] = rep.median_translation_mm;
  j["depth_ratio"] = opt(rep.depth_ratio);
  j["thresholds"] = {{"min_iou", opts.min_iou},
                     {"min_pass_fraction", opts.min_pass_fraction},
                     {"min_mask_px", opts.min_mask_px},
                     {"max_px_count_error", opts.max_px_count_error},
                     {"max_visib_fract_error", opts.max_visib_fract_error},
                     {"max_bbox_error_px", opts.max_bbox_error_px},
                     {"max_keypoint_error_px", opts.max_keypoint_error_px},
                     {"visib_depth_tolerance_m", opts.visib_depth_tolerance_m},
                     {"visib_depth_certain_m", opts.visib_depth_certain_m},
                     {"keypoint_occlusion_tolerance_m", opts.keypoint_occlusion_tolerance_m},
                     {"max_model_rel_error", opts.max_model_rel_error},
                     {"max_depth_scale_error", opts.max_depth_scale_error}};
  j["objects"] = json::array();
  for (const auto& o : rep.objects)
    j["objects"].push_back({{"obj_id", o.obj_id},
                            {"instances", o.instances},
                            {"mask_scored", o.mask_scored},
                            {"iou_mask_mean", opt(o.iou_mask_mean)},
                            {"iou_mask_min", opt(o.iou_mask_min)},
                            {"visib_scored", o.visib_scored},
                            {"iou_visib_mean", opt(o.iou_visib_mean)},
                            {"iou_visib_min", opt(o.iou_visib_min)},
                            {"visib_fract_max_error", opt(o.visib_fract_max_error)},
                            {"px_count_max_error", opt(o.px_count_max_error)},
                            {"keypoint_max_error_px", opt(o.keypoint_max_error_px)},
                            {"failures", o.failures}});
  j["problems"] = rep.problems;
  j["examples"] = rep.examples;
  j["notes"] = rep.notes;
  return j.dump(2);
}

}  // namespace yk6d::generator
