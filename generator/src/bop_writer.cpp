// BOP writer. Crash safety: every file goes to a temporary name first and is renamed into place, and an image
// counts as written only when its label record (written last) exists. A scene's JSON files are assembled from
// the records once all its images are there; scene_gt.json goes last and marks the scene closed.
#include <nlohmann/json.hpp>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <thread>
#include <unistd.h>

#include "yk6d/core/atomic_file.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/geometry/conventions.hpp"

namespace yk6d::generator::bop {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

namespace {

constexpr const char* kRecordDir = ".yk6d_records";  // per-image label records of a scene still open
constexpr double kMm = geometry::kMillimetresPerMetre;


Result<bool> writeImageAtomic(const fs::path& path, const cv::Mat& img, const std::vector<int>& params) {
  std::vector<uchar> buf;
  try {
    if (!cv::imencode(path.extension().string(), img, buf, params)) return makeError(path.string(), "image encoding failed");
  } catch (const cv::Exception& e) {
    return makeError(path.string(), std::string("image encoding failed (") + e.what() + ")");
  }
  return writeFileAtomic(path, buf.data(), buf.size());
}

Result<bool> makeDirs(const fs::path& p) {
  std::error_code ec;
  fs::create_directories(p, ec);
  if (ec) return makeError(p.string(), "cannot create folder (" + ec.message() + ")");
  return true;
}

ojson boxJson(const BoxXywh& b) { return ojson::array({b.x, b.y, b.w, b.h}); }

ojson matJson(const Eigen::Matrix3d& M, double scale = 1.0) {
  ojson a = ojson::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a.push_back(M(r, c) * scale);
  return a;
}

}  // namespace

Result<bool> writePlyMillimetres(const std::string& path, const model::Mesh& mesh) {
  std::ostringstream os;
  os << "ply\nformat binary_little_endian 1.0\ncomment yk6d: millimetres, origin at the 3D box centre\n"
     << "element vertex " << mesh.positions.size() << "\n"
     << "property float x\nproperty float y\nproperty float z\n"
     << "property float nx\nproperty float ny\nproperty float nz\n"
     << "property uchar red\nproperty uchar green\nproperty uchar blue\n"
     << "element face " << mesh.indices.size() / 3 << "\nproperty list uchar int vertex_indices\nend_header\n";
  std::string bytes = os.str();
  // Per-vertex colour: material diffuse x vertex colour (textures are not baked).
  std::vector<Eigen::Vector3f> color(mesh.positions.size(), Eigen::Vector3f::Constant(0.8f));
  for (const auto& sm : mesh.submeshes) {
    const Eigen::Vector3f kd = sm.material >= 0 && sm.material < static_cast<int>(mesh.materials.size())
                                   ? mesh.materials[sm.material].diffuse : Eigen::Vector3f::Constant(0.8f);
    for (std::uint32_t i = sm.first_index; i < sm.first_index + sm.index_count && i < mesh.indices.size(); ++i)
      color[mesh.indices[i]] = kd;
  }
  auto put = [&bytes](const void* p, size_t n) { bytes.append(static_cast<const char*>(p), n); };
  static_assert(sizeof(float) == 4, "PLY float is 32-bit");
  for (size_t i = 0; i < mesh.positions.size(); ++i) {
    const Eigen::Vector3f p = mesh.positions[i] * static_cast<float>(kMm);
    const Eigen::Vector3f n = i < mesh.normals.size() ? mesh.normals[i] : Eigen::Vector3f(0, 0, 1);
    put(p.data(), 12);
    put(n.data(), 12);
    Eigen::Vector3f c = color[i];
    if (i < mesh.colors.size()) c = c.cwiseProduct(mesh.colors[i].head<3>());
    for (int k = 0; k < 3; ++k) {
      const auto b = static_cast<unsigned char>(std::lround(std::clamp(c[k], 0.0f, 1.0f) * 255.0f));
      put(&b, 1);
    }
  }
  for (size_t t = 0; t + 2 < mesh.indices.size(); t += 3) {
    const unsigned char three = 3;
    put(&three, 1);
    for (int k = 0; k < 3; ++k) {
      const auto idx = static_cast<std::int32_t>(mesh.indices[t + k]);
      put(&idx, 4);
    }
  }
  return writeFileAtomic(path, bytes.data(), bytes.size());
}

Result<Writer> Writer::create(const std::string& dataset_dir, const WriterOptions& opts,
                              const std::vector<std::pair<int, const model::Model*>>& models,
                              const geometry::PinholeCamera& cam) {
  if (opts.images_per_scene < 1 || opts.images_per_scene > kMaxImagesPerScene)
    return makeError(dataset_dir, "images_per_scene must be in 1..1000");
  Writer w;
  w.dataset_dir_ = dataset_dir;
  w.split_dir_ = (fs::path(dataset_dir) / opts.split).string();
  w.opts_ = opts;
  for (const auto& d : {fs::path(dataset_dir) / "models", fs::path(w.split_dir_)}) {
    auto r = makeDirs(d);
    if (!r) return Error{r.error()};
  }
  ojson camera = {{"cx", cam.cx()}, {"cy", cam.cy()}, {"depth_scale", opts.depth_scale}, {"fx", cam.fx()},
                  {"fy", cam.fy()}, {"height", cam.height}, {"width", cam.width}};
  if (auto r = writeTextAtomic(fs::path(dataset_dir) / "camera.json", camera.dump(2) + "\n"); !r) return Error{r.error()};
  ojson info = ojson::object();
  for (const auto& [obj_id, m] : models) {
    char name[32];
    std::snprintf(name, sizeof name, "obj_%06d.ply", obj_id);
    if (auto r = writePlyMillimetres((fs::path(dataset_dir) / "models" / name).string(), m->mesh); !r) return Error{r.error()};
    ojson e = {{"diameter", m->diameter * kMm},
               {"min_x", m->box.min.x() * kMm}, {"min_y", m->box.min.y() * kMm}, {"min_z", m->box.min.z() * kMm},
               {"size_x", m->box.size().x() * kMm}, {"size_y", m->box.size().y() * kMm}, {"size_z", m->box.size().z() * kMm}};
    if (!m->symmetries.discrete.empty()) {
      ojson list = ojson::array();
      for (const auto& S : m->symmetries.discrete) {
        ojson flat = ojson::array();
        const Eigen::Matrix4d T = S.matrix();
        for (int r = 0; r < 4; ++r)
          for (int c = 0; c < 4; ++c) flat.push_back(c == 3 && r < 3 ? T(r, c) * kMm : T(r, c));
        list.push_back(flat);
      }
      e["symmetries_discrete"] = list;
    }
    if (!m->symmetries.continuous.empty()) {
      ojson list = ojson::array();
      for (const auto& c : m->symmetries.continuous)
        list.push_back({{"axis", {c.axis.x(), c.axis.y(), c.axis.z()}},
                        {"offset", {c.offset.x() * kMm, c.offset.y() * kMm, c.offset.z() * kMm}}});
      e["symmetries_continuous"] = list;
    }
    info[std::to_string(obj_id)] = e;
  }
  if (auto r = writeTextAtomic(fs::path(dataset_dir) / "models" / "models_info.json", info.dump(2) + "\n"); !r)
    return Error{r.error()};
  return w;
}

bool Writer::sceneClosed(int scene_id) const {
  std::error_code ec;
  return fs::exists(fs::path(split_dir_) / sceneDirName(scene_id) / "scene_gt.json", ec);
}

bool Writer::done(int scene_id, int im_id) const {
  std::error_code ec;
  const fs::path scene = fs::path(split_dir_) / sceneDirName(scene_id);
  return fs::exists(scene / "scene_gt.json", ec) || fs::exists(scene / kRecordDir / (imageStem(im_id) + ".json"), ec);
}

Result<bool> Writer::write(const Sample& s) const {
  const fs::path scene = fs::path(split_dir_) / sceneDirName(s.scene_id);
  for (const char* sub : {"rgb", "depth", "mask", "mask_visib", kRecordDir}) {
    auto r = makeDirs(scene / sub);
    if (!r) return r;
  }
  const std::string stem = imageStem(s.im_id);
  const bool jpeg = opts_.jpeg_quality > 0;
  const std::vector<int> rgb_params = jpeg ? std::vector<int>{cv::IMWRITE_JPEG_QUALITY, opts_.jpeg_quality}
                                           : std::vector<int>{cv::IMWRITE_PNG_COMPRESSION, 3};
  if (auto r = writeImageAtomic(scene / "rgb" / (stem + (jpeg ? ".jpg" : ".png")), s.rgb, rgb_params); !r) return r;
  if (!s.depth.empty()) {  // a photo (yk6d annotate) has none
    cv::Mat depth_u16;
    s.depth.convertTo(depth_u16, CV_16U, kMm / opts_.depth_scale);  // rounds and saturates at 65535
    if (auto r = writeImageAtomic(scene / "depth" / (stem + ".png"), depth_u16, {cv::IMWRITE_PNG_COMPRESSION, 1}); !r) return r;
  }
  const std::vector<int> mask_params = {cv::IMWRITE_PNG_COMPRESSION, 1, cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_RLE};
  ojson gt = ojson::array(), info = ojson::array(), kp = ojson::array();
  for (size_t g = 0; g < s.instances.size(); ++g) {
    const InstanceLabel& l = s.instances[g];
    const std::string mname = maskName(s.im_id, static_cast<int>(g));
    if (auto r = writeImageAtomic(scene / "mask" / mname, l.mask, mask_params); !r) return r;
    if (auto r = writeImageAtomic(scene / "mask_visib" / mname, l.mask_visib, mask_params); !r) return r;
    const Eigen::Vector3d t_mm = l.pose.t_m2c * kMm;
    gt.push_back({{"cam_R_m2c", matJson(l.pose.R_m2c)}, {"cam_t_m2c", {t_mm.x(), t_mm.y(), t_mm.z()}}, {"obj_id", l.obj_id}});
    info.push_back({{"bbox_obj", boxJson(l.bbox_obj)}, {"bbox_visib", boxJson(l.bbox_visib)}, {"px_count_all", l.px_count_all},
                    {"px_count_valid", l.px_count_valid}, {"px_count_visib", l.px_count_visib}, {"visib_fract", l.visib_fract}});
    ojson pts = ojson::array();
    for (const auto& k : l.keypoints) pts.push_back({k.uv.x(), k.uv.y(), static_cast<int>(k.visibility)});
    kp.push_back({{"obj_id", l.obj_id}, {"kp", pts}});
  }
  ojson record = {{"camera", {{"cam_K", matJson(s.camera.K)}, {"depth_scale", opts_.depth_scale}}},
                  {"gt", gt}, {"gt_info", info}, {"gt_kp", kp}};
  // Last: its existence is what marks the image as complete.
  return writeTextAtomic(scene / kRecordDir / (stem + ".json"), record.dump() + "\n");
}

Result<bool> Writer::closeScene(int scene_id, int n_images) const {
  const fs::path scene = fs::path(split_dir_) / sceneDirName(scene_id);
  if (sceneClosed(scene_id)) return true;
  ojson cam = ojson::object(), gt = ojson::object(), info = ojson::object(), kp = ojson::object();
  for (int im = 0; im < n_images; ++im) {
    const fs::path rec = scene / kRecordDir / (imageStem(im) + ".json");
    std::ifstream in(rec);
    if (!in) return makeError(rec.string(), "missing: image " + std::to_string(im) + " of scene " + std::to_string(scene_id) + " was not written");
    ojson r;
    try {
      r = ojson::parse(in);
    } catch (const std::exception& e) {
      return makeError(rec.string(), std::string("corrupt label record (") + e.what() + ")");
    }
    const std::string key = std::to_string(im);
    cam[key] = r["camera"];
    gt[key] = r["gt"];
    info[key] = r["gt_info"];
    kp[key] = r["gt_kp"];
  }
  // scene_gt.json last: it marks the scene closed (Writer::sceneClosed).
  for (const auto& [name, j] : {std::pair<const char*, const ojson*>{"scene_camera.json", &cam}, {"scene_gt_info.json", &info},
                                {"scene_gt_kp.json", &kp}, {"scene_gt.json", &gt}}) {
    if (auto r = writeTextAtomic(scene / name, j->dump(2) + "\n"); !r) return r;
  }
  std::error_code ec;
  fs::remove_all(scene / kRecordDir, ec);
  return true;
}

}  // namespace yk6d::generator::bop
