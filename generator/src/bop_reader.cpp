// BOP reader: any BOP dataset (ours, or LINEMOD, LM-O, T-LESS, ... as bop_toolkit distributes them) into
// metres. Only scene_gt.json is required per scene; scene_gt_info.json and scene_gt_kp.json are optional, the
// image may be rgb/*.png|jpg or gray/*, depth may be missing and im_ids need not be contiguous.
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <stdexcept>

#include "yk6d/core/json_file.hpp"
#include "yk6d/generator/bop.hpp"

namespace yk6d::generator::bop {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Image sizes beyond this are a typo, not a camera (and would overflow pixel counts).
constexpr int kMaxImageSide = 1 << 16;

// Thrown by the field readers below; the caller prefixes the file name (one-line errors, core/result.hpp).
struct BadField : std::runtime_error {
  using std::runtime_error::runtime_error;
};


const json& field(const json& obj, const char* key, const std::string& where) {
  if (!obj.is_object()) throw BadField(where + ": expected a JSON object");
  const auto it = obj.find(key);
  if (it == obj.end()) throw BadField(where + ": no '" + key + "'");
  return *it;
}

double number(const json& j, const std::string& what) {
  if (!j.is_number()) throw BadField(what + " is not a number");
  const double v = j.get<double>();
  if (!std::isfinite(v)) throw BadField(what + " is not finite");
  return v;
}

// Integral JSON number (Python writes 3, some tools 3.0).
int integer(const json& j, const std::string& what) {
  const double v = number(j, what);
  if (v != std::floor(v) || std::abs(v) > std::numeric_limits<int>::max())
    throw BadField(what + " is not an integer");
  return static_cast<int>(v);
}

std::vector<double> numbers(const json& j, std::size_t n, const std::string& what) {
  if (!j.is_array() || j.size() != n)
    throw BadField(what + " must be a list of " + std::to_string(n) + " numbers" +
                   (j.is_array() ? " (has " + std::to_string(j.size()) + ")" : ""));
  std::vector<double> out;
  for (std::size_t i = 0; i < n; ++i) out.push_back(number(j[i], what + "[" + std::to_string(i) + "]"));
  return out;
}

// Image, scene and object ids are the JSON keys: decimal digits only.
int idKey(const std::string& key, const char* what) {
  if (key.empty() || key.size() > 9 || key.find_first_not_of("0123456789") != std::string::npos)
    throw BadField(std::string("key '") + key + "' is not " + what);
  return std::stoi(key);
}

BoxXywh box(const json& j, const std::string& what) {
  const std::vector<double> b = numbers(j, 4, what);
  for (double v : b)
    if (v != std::floor(v) || std::abs(v) > std::numeric_limits<int>::max()) throw BadField(what + " must hold integers");
  return {static_cast<int>(b[0]), static_cast<int>(b[1]), static_cast<int>(b[2]), static_cast<int>(b[3])};
}

// Runs parse(json) on one file and turns a BadField into "<file>: <problem>".
template <typename F>
Result<bool> parseFile(const fs::path& p, F&& parse) {
  auto j = readJsonFile(p);
  if (!j) return Error{j.error()};
  try {
    if (!j->is_object()) throw BadField("expected a JSON object keyed by id");
    parse(*j);
  } catch (const BadField& e) {
    return makeError(p.string(), e.what());
  } catch (const json::exception& e) {  // a type mismatch the field readers did not anticipate
    return makeError(p.string(), e.what());
  }
  return true;
}

std::string imageWhere(int im_id) { return "image " + std::to_string(im_id); }
std::string instanceWhere(int im_id, std::size_t k) { return imageWhere(im_id) + ", instance " + std::to_string(k); }

// For files keyed like scene_gt.json (scene_gt_info.json, scene_gt_kp.json): calls fn for every entry of every
// known image, after checking that the image lists as many entries as scene_gt.json does.
template <typename Images, typename F>
void forEachInstance(const json& j, Images& images, F&& fn) {
  for (const auto& [key, list] : j.items()) {
    const int im_id = idKey(key, "an image id");
    const auto it = images.find(im_id);
    if (it == images.end()) continue;
    auto& inst = it->second.instances;
    if (!list.is_array() || list.size() != inst.size())
      throw BadField(imageWhere(im_id) + ": " + (list.is_array() ? std::to_string(list.size()) : "no list of") +
                     " entries, scene_gt.json has " + std::to_string(inst.size()));
    for (std::size_t k = 0; k < inst.size(); ++k) fn(im_id, k, list[k], inst[k]);
  }
}

// camera.json at the dataset root: image size, and K / depth_scale for datasets with one fixed camera.
struct DatasetCamera {
  int width = 0, height = 0;
  std::optional<Eigen::Matrix3d> K;
  std::optional<double> depth_scale;
};

Result<DatasetCamera> readDatasetCamera(const fs::path& p) {
  DatasetCamera c;
  std::error_code ec;
  if (!fs::exists(p, ec)) return c;
  auto r = parseFile(p, [&](const json& j) {
    if (j.contains("width") || j.contains("height")) {
      c.width = integer(field(j, "width", "camera"), "width");
      c.height = integer(field(j, "height", "camera"), "height");
      if (c.width <= 0 || c.height <= 0 || c.width > kMaxImageSide || c.height > kMaxImageSide)
        throw BadField("width and height must be positive (and at most " + std::to_string(kMaxImageSide) + ")");
    }
    if (j.contains("fx")) {
      Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
      K(0, 0) = number(field(j, "fx", "camera"), "fx");
      K(1, 1) = number(field(j, "fy", "camera"), "fy");
      K(0, 2) = number(field(j, "cx", "camera"), "cx");
      K(1, 2) = number(field(j, "cy", "camera"), "cy");
      c.K = K;
    }
    if (j.contains("depth_scale")) c.depth_scale = number(j["depth_scale"], "depth_scale");
  });
  if (!r) return Error{r.error()};
  return c;
}

// First existing file among DIR/{folders}/STEM{exts}; "" if none.
std::string findImage(const fs::path& scene_dir, const std::string& stem,
                      std::initializer_list<const char*> folders, std::initializer_list<const char*> exts) {
  std::error_code ec;
  for (const char* folder : folders)
    for (const char* ext : exts) {
      const fs::path p = scene_dir / folder / (stem + ext);
      if (fs::is_regular_file(p, ec)) return p.string();
    }
  return "";
}

std::string stripTrailingSlash(const std::string& dir) {
  fs::path p = fs::path(dir).lexically_normal();
  if (!p.has_filename() && p.has_parent_path() && p != p.root_path()) p = p.parent_path();
  return p.string();
}

}  // namespace

// ---------------------------------------------------------------------------------------------- models_info

Result<std::map<int, ModelInfo>> readModelsInfo(const std::string& models_info_json) {
  std::error_code ec;
  if (!fs::exists(models_info_json, ec)) return makeError(models_info_json, "no such file");
  std::map<int, ModelInfo> out;
  auto r = parseFile(models_info_json, [&](const json& j) {
    for (const auto& [key, e] : j.items()) {
      ModelInfo m;
      m.obj_id = idKey(key, "an object id");
      const std::string where = "object " + key;
      m.diameter = number(field(e, "diameter", where), where + ": diameter") * geometry::kMetresPerMillimetre;
      if (!(m.diameter > 0)) throw BadField(where + ": diameter must be positive");
      Eigen::Vector3d min_mm, size_mm;
      const char* mins[3] = {"min_x", "min_y", "min_z"};
      const char* sizes[3] = {"size_x", "size_y", "size_z"};
      for (int a = 0; a < 3; ++a) {
        min_mm[a] = number(field(e, mins[a], where), where + ": " + mins[a]);
        size_mm[a] = number(field(e, sizes[a], where), where + ": " + sizes[a]);
        if (size_mm[a] < 0) throw BadField(where + ": " + sizes[a] + " is negative");
      }
      m.box.min = min_mm * geometry::kMetresPerMillimetre;
      m.box.max = (min_mm + size_mm) * geometry::kMetresPerMillimetre;
      // Symmetries are in the model frame of the PLY (BOP models are centred on their box), t in mm.
      if (e.contains("symmetries_discrete")) {
        const json& list = e["symmetries_discrete"];
        if (!list.is_array()) throw BadField(where + ": symmetries_discrete is not a list");
        for (std::size_t k = 0; k < list.size(); ++k) {
          const std::vector<double> T = numbers(list[k], 16, where + ": symmetries_discrete[" + std::to_string(k) + "]");
          geometry::Pose S;
          for (int row = 0; row < 3; ++row)
            for (int col = 0; col < 3; ++col) S.R_m2c(row, col) = T[row * 4 + col];
          S.t_m2c = Eigen::Vector3d(T[3], T[7], T[11]) * geometry::kMetresPerMillimetre;
          m.symmetries.discrete.push_back(S);
        }
      }
      if (e.contains("symmetries_continuous")) {
        const json& list = e["symmetries_continuous"];
        if (!list.is_array()) throw BadField(where + ": symmetries_continuous is not a list");
        for (std::size_t k = 0; k < list.size(); ++k) {
          const std::string w = where + ": symmetries_continuous[" + std::to_string(k) + "]";
          const std::vector<double> axis = numbers(field(list[k], "axis", w), 3, w + ".axis");
          const std::vector<double> offset = numbers(field(list[k], "offset", w), 3, w + ".offset");
          geometry::ContinuousSymmetry c;
          c.axis = Eigen::Vector3d(axis[0], axis[1], axis[2]);
          if (!(c.axis.norm() > 0)) throw BadField(w + ".axis is zero");
          c.axis.normalize();
          c.offset = Eigen::Vector3d(offset[0], offset[1], offset[2]) * geometry::kMetresPerMillimetre;
          m.symmetries.continuous.push_back(c);
        }
      }
      out[m.obj_id] = m;
    }
  });
  if (!r) return Error{r.error()};
  if (out.empty()) return makeError(models_info_json, "lists no objects");
  return out;
}

// ---------------------------------------------------------------------------------------------- Reader

Result<Reader> Reader::open(const std::string& split_dir) {
  std::error_code ec;
  const std::string dir = stripTrailingSlash(split_dir);
  if (!fs::exists(dir, ec)) return makeError(dir, "no such folder");
  if (!fs::is_directory(dir, ec)) return makeError(dir, "not a folder (expected a BOP split folder)");
  Reader r;
  r.split_dir_ = dir;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (!entry.is_directory(ec) || name.empty() || name.size() > 9 ||
        name.find_first_not_of("0123456789") != std::string::npos)
      continue;
    r.scene_ids_.push_back(std::stoi(name));
  }
  if (ec) return makeError(dir, "cannot list: " + ec.message());
  if (r.scene_ids_.empty()) return makeError(dir, "no scene folders (expected SPLIT/000000/scene_gt.json, ...)");
  std::sort(r.scene_ids_.begin(), r.scene_ids_.end());
  return r;
}

std::string Reader::sceneDir(int scene_id) const { return (fs::path(split_dir_) / sceneDirName(scene_id)).string(); }

std::string Reader::modelsDir() const { return (fs::path(split_dir_).parent_path() / "models").string(); }

namespace {

// The argument as an error quotes it: at most 80 characters (Error makes it one line).
std::string quotedArg(const std::string& s) { return "--camera '" + clipped(s) + "'"; }

}  // namespace

Result<geometry::PinholeCamera> parseCameraSpec(const std::string& spec) {
  const std::string usage = "expected fx,fy,cx,cy,width,height or a camera.json file";
  std::error_code ec;
  if (fs::is_regular_file(spec, ec)) {
    auto dcam = readDatasetCamera(spec);
    if (!dcam) return Error{dcam.error()};
    if (!dcam->K || dcam->width == 0) return makeError(spec, "not a camera.json with fx, fy, cx, cy, width, height");
    geometry::PinholeCamera cam;
    cam.K = *dcam->K;
    cam.width = dcam->width;
    cam.height = dcam->height;
    if (!cam.valid()) return makeError(spec, "not a valid camera (fx, fy and the size must be positive and finite)");
    return cam;
  }
  std::vector<double> v;
  std::string cur;
  for (char c : spec + ",") {
    if (c != ',') {
      cur += c;
      continue;
    }
    char* end = nullptr;
    const double d = std::strtod(cur.c_str(), &end);
    if (cur.empty() || *end || !std::isfinite(d)) return makeError(quotedArg(spec), usage);
    v.push_back(d);
    cur.clear();
  }
  if (v.size() != 6) return makeError(quotedArg(spec), usage);
  for (int i : {4, 5})
    if (v[i] != std::floor(v[i]) || v[i] < 1 || v[i] > kMaxImageSide)
      return makeError(quotedArg(spec), "width and height must be whole numbers in 1.." + std::to_string(kMaxImageSide));
  const auto cam = geometry::PinholeCamera::fromIntrinsics(v[0], v[1], v[2], v[3], static_cast<int>(v[4]), static_cast<int>(v[5]));
  if (!cam.valid()) return makeError(quotedArg(spec), "not a valid camera (fx and fy must be positive)");
  return cam;
}

std::string cameraFallbackWarning(const std::string& split_dir, const std::vector<ImageGt>& images) {
  std::set<int> scenes;
  int n = 0;
  for (const auto& im : images)
    if (im.K_from_camera_json) {
      ++n;
      scenes.insert(im.scene_id);
    }
  if (n == 0) return "";
  return "warning: " + split_dir + ": " + std::to_string(n) + " of " + std::to_string(images.size()) + " images (in " +
         std::to_string(scenes.size()) + " scene(s)) have no scene_camera.json entry; their K is camera.json's";
}

namespace {

// scene_gt.json: which images exist, and their instances' poses (metres).
Result<std::map<int, ImageGt>> readSceneGt(const fs::path& dir, int scene_id) {
  std::error_code ec;
  // scene_gt.json decides which images exist. std::map keeps im_id order ("10" sorts before "9" as text).
  std::map<int, ImageGt> images;
  const fs::path gt_path = dir / "scene_gt.json";
  if (!fs::exists(gt_path, ec)) return makeError(gt_path.string(), "missing (every BOP scene has one)");
  auto ok = parseFile(gt_path, [&](const json& j) {
    for (const auto& [key, list] : j.items()) {
      ImageGt im;
      im.scene_id = scene_id;
      im.im_id = idKey(key, "an image id");
      if (!list.is_array()) throw BadField(imageWhere(im.im_id) + ": expected a list of instances");
      for (std::size_t k = 0; k < list.size(); ++k) {
        const std::string where = instanceWhere(im.im_id, k);
        GtInstance g;
        g.obj_id = integer(field(list[k], "obj_id", where), where + ": obj_id");
        const std::vector<double> R = numbers(field(list[k], "cam_R_m2c", where), 9, where + ": cam_R_m2c");
        const std::vector<double> t = numbers(field(list[k], "cam_t_m2c", where), 3, where + ": cam_t_m2c");
        for (int row = 0; row < 3; ++row)
          for (int col = 0; col < 3; ++col) g.pose.R_m2c(row, col) = R[row * 3 + col];  // row-major
        g.pose.t_m2c = Eigen::Vector3d(t[0], t[1], t[2]) * geometry::kMetresPerMillimetre;
        // Loose: BOP rotations carry 6-8 decimals, but a transposed or scaled matrix is not one.
        const double ortho = (g.pose.R_m2c.transpose() * g.pose.R_m2c - Eigen::Matrix3d::Identity()).norm();
        if (ortho > 1e-3 || g.pose.R_m2c.determinant() < 0)
          throw BadField(where + ": cam_R_m2c is not a rotation matrix");
        im.instances.push_back(g);
      }
      const int im_id = im.im_id;
      images[im_id] = std::move(im);
    }
  });
  if (!ok) return Error{ok.error()};
  return images;
}

// scene_camera.json's K and depth_scale, else camera.json's; has_camera marks the images the scene file gave.
Result<bool> readSceneCameras(const fs::path& dir, const DatasetCamera& dcam, std::map<int, ImageGt>& images, std::map<int, bool>& has_camera) {
  std::error_code ec;
  const fs::path cam_path = dir / "scene_camera.json";
  if (fs::exists(cam_path, ec)) {
    auto ok = parseFile(cam_path, [&](const json& j) {
      for (const auto& [key, e] : j.items()) {
        const int im_id = idKey(key, "an image id");
        const auto it = images.find(im_id);
        if (it == images.end()) continue;  // a camera without GT: nothing to read
        const std::vector<double> K = numbers(field(e, "cam_K", imageWhere(im_id)), 9, imageWhere(im_id) + ": cam_K");
        for (int row = 0; row < 3; ++row)
          for (int col = 0; col < 3; ++col) it->second.camera.K(row, col) = K[row * 3 + col];
        if (e.contains("depth_scale"))
          it->second.depth_scale = number(e["depth_scale"], imageWhere(im_id) + ": depth_scale");
        else if (dcam.depth_scale)
          it->second.depth_scale = *dcam.depth_scale;
        has_camera[im_id] = true;
      }
    });
    if (!ok) return Error{ok.error()};
  }
  for (auto& [im_id, im] : images) {
    if (has_camera.count(im_id)) continue;
    if (!dcam.K)
      return makeError(cam_path.string(), fs::exists(cam_path, ec) ? "no cam_K for image " + std::to_string(im_id)
                                                                     : "missing, and camera.json has no fx, fy, cx, cy");
    im.camera.K = *dcam.K;
    im.K_from_camera_json = true;
    if (dcam.depth_scale) im.depth_scale = *dcam.depth_scale;
  }
  return true;
}

// scene_gt_info.json (optional): boxes, pixel counts, visible fraction.
Result<bool> readSceneGtInfo(const fs::path& dir, std::map<int, ImageGt>& images) {
  std::error_code ec;
  const fs::path info_path = dir / "scene_gt_info.json";
  if (fs::exists(info_path, ec)) {
    auto ok = parseFile(info_path, [&](const json& j) {
      forEachInstance(j, images, [&](int im_id, std::size_t k, const json& e, GtInstance& g) {
        const std::string where = instanceWhere(im_id, k);
        if (!e.is_object()) throw BadField(where + ": expected a JSON object");
        // Every field optional: older BOP sets lack some (bbox_visib, px_count_valid).
        if (e.contains("bbox_obj")) g.bbox_obj = box(e["bbox_obj"], where + ": bbox_obj");
        if (e.contains("bbox_visib")) g.bbox_visib = box(e["bbox_visib"], where + ": bbox_visib");
        if (e.contains("px_count_all")) g.px_count_all = integer(e["px_count_all"], where + ": px_count_all");
        if (e.contains("px_count_valid")) g.px_count_valid = integer(e["px_count_valid"], where + ": px_count_valid");
        if (e.contains("px_count_visib")) g.px_count_visib = integer(e["px_count_visib"], where + ": px_count_visib");
        if (e.contains("visib_fract")) g.visib_fract = number(e["visib_fract"], where + ": visib_fract");
      });
    });
    if (!ok) return Error{ok.error()};
  }
  return true;
}

// scene_gt_kp.json (optional, yk6d's): the 9 keypoints and their visibility.
Result<bool> readSceneKeypoints(const fs::path& dir, std::map<int, ImageGt>& images) {
  std::error_code ec;
  const fs::path kp_path = dir / "scene_gt_kp.json";
  if (fs::exists(kp_path, ec)) {
    auto ok = parseFile(kp_path, [&](const json& j) {
      forEachInstance(j, images, [&](int im_id, std::size_t k, const json& e, GtInstance& g) {
        const std::string where = instanceWhere(im_id, k);
        const int obj_id = integer(field(e, "obj_id", where), where + ": obj_id");
        if (obj_id != g.obj_id)
          throw BadField(where + ": obj_id " + std::to_string(obj_id) + " but scene_gt.json has " +
                         std::to_string(g.obj_id));
        const json& kp = field(e, "kp", where);
        if (!kp.is_array() || kp.size() != geometry::kNumKeypoints)
          throw BadField(where + ": kp must list " + std::to_string(geometry::kNumKeypoints) + " keypoints");
        std::array<Keypoint, geometry::kNumKeypoints> kps;
        for (int i = 0; i < geometry::kNumKeypoints; ++i) {
          const std::string w = where + ": kp[" + std::to_string(i) + "]";
          const std::vector<double> uvv = numbers(kp[i], 3, w);
          if (uvv[2] != 0 && uvv[2] != 1 && uvv[2] != 2) throw BadField(w + ": visibility must be 0, 1 or 2");
          kps[i].uv = Eigen::Vector2d(uvv[0], uvv[1]);
          kps[i].visibility = static_cast<KeypointVisibility>(static_cast<int>(uvv[2]));
        }
        g.keypoints = kps;
      });
    });
    if (!ok) return Error{ok.error()};
  }
  return true;
}

// Each image's rgb/gray and depth files, and the scene's image size: the first image's, else camera.json's,
// else a mask's (BOP scenes have one camera).
Result<bool> findSceneImages(const fs::path& dir, const DatasetCamera& dcam, std::map<int, ImageGt>& images, int& width, int& height) {
  // Image files; the size comes from the first image of the scene (BOP scenes have one camera), else
  // camera.json, else a mask.
  for (auto& [im_id, im] : images) {
    const std::string stem = imageStem(im_id);
    im.rgb_path = findImage(dir, stem, {"rgb", "gray"}, {".png", ".jpg", ".jpeg", ".tif", ".tiff"});
    im.depth_path = findImage(dir, stem, {"depth"}, {".png", ".tif", ".tiff"});
    if (width == 0 && !im.rgb_path.empty()) {
      const cv::Mat img = cv::imread(im.rgb_path, cv::IMREAD_UNCHANGED);
      if (img.empty()) return makeError(im.rgb_path, "cannot decode image");
      width = img.cols;
      height = img.rows;
    }
  }
  if (width == 0 && dcam.width > 0) {
    width = dcam.width;
    height = dcam.height;
  }
  if (width == 0 && !images.empty()) {
    const auto& first = images.begin()->second;
    if (!first.instances.empty()) {
      const fs::path mask = dir / "mask" / maskName(first.im_id, 0);
      const cv::Mat m = cv::imread(mask.string(), cv::IMREAD_GRAYSCALE);
      if (!m.empty()) {
        width = m.cols;
        height = m.rows;
      }
    }
  }
  if (width == 0)
    return makeError(dir.string(), "image size unknown: no rgb/ or gray/ images, no camera.json width/height");
  return true;
}

}  // namespace

Result<std::vector<ImageGt>> Reader::scene(int scene_id) const {
  std::error_code ec;
  const fs::path dir = sceneDir(scene_id);
  if (!fs::is_directory(dir, ec)) return makeError(dir.string(), "no such scene folder");

  auto dataset_camera = readDatasetCamera(fs::path(split_dir_).parent_path() / "camera.json");
  if (!dataset_camera) return Error{dataset_camera.error()};
  const DatasetCamera& dcam = *dataset_camera;

  auto gt = readSceneGt(dir, scene_id);
  if (!gt) return Error{gt.error()};
  std::map<int, ImageGt> images = std::move(gt).take();
  const fs::path cam_path = dir / "scene_camera.json";
  std::map<int, bool> has_camera;
  if (auto r = readSceneCameras(dir, dcam, images, has_camera); !r) return Error{r.error()};
  if (auto r = readSceneGtInfo(dir, images); !r) return Error{r.error()};
  if (auto r = readSceneKeypoints(dir, images); !r) return Error{r.error()};
  int width = 0, height = 0;
  if (auto r = findSceneImages(dir, dcam, images, width, height); !r) return Error{r.error()};

  std::vector<ImageGt> out;
  out.reserve(images.size());
  for (auto& [im_id, im] : images) {
    im.camera.width = width;
    im.camera.height = height;
    if (!im.camera.valid())
      return makeError((has_camera.count(im_id) ? cam_path : fs::path(split_dir_).parent_path() / "camera.json").string(),
                       imageWhere(im_id) + ": cam_K is not a pinhole K [fx s cx; 0 fy cy; 0 0 1] with fx, fy > 0");
    if (!(im.depth_scale > 0)) return makeError(cam_path.string(), imageWhere(im_id) + ": depth_scale must be positive");
    out.push_back(std::move(im));
  }
  return out;
}

}  // namespace yk6d::generator::bop
