#include "yk6d/eval/verify.hpp"

#include <cmath>
#include <filesystem>
#include <string>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/config.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/geometry/box.hpp"
#include "yk6d/renderer/renderer.hpp"

namespace yk6d::eval {

struct PoseVerifier::Impl {
  renderer::Renderer renderer;
  std::map<int, renderer::MeshHandle> meshes;
};

PoseVerifier::PoseVerifier(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
PoseVerifier::PoseVerifier(PoseVerifier&&) noexcept = default;
PoseVerifier& PoseVerifier::operator=(PoseVerifier&&) noexcept = default;
PoseVerifier::~PoseVerifier() = default;

Result<PoseVerifier> PoseVerifier::create(const std::map<int, model::Model>& models) {
  auto r = renderer::RendererBuilder().maxFramesInFlight(2).build();
  if (!r) return Error{"verify: " + r.error()};
  auto impl = std::unique_ptr<Impl>(new Impl{std::move(r).take(), {}});
  for (const auto& [obj_id, m] : models) {
    auto h = impl->renderer.addMesh(m.mesh);
    if (!h) return Error{"verify: object " + std::to_string(obj_id) + " (" + m.path + "): " + h.error()};
    impl->meshes[obj_id] = h.value();
  }
  return PoseVerifier(std::move(impl));
}

bool PoseVerifier::knows(int obj_id) const { return impl_->meshes.count(obj_id) != 0; }

Result<std::vector<double>> PoseVerifier::scores(const cv::Mat& bgr, const geometry::PinholeCamera& camera, int obj_id,
                                                 const std::vector<geometry::Pose>& candidates) {
  const auto mesh = impl_->meshes.find(obj_id);
  if (mesh == impl_->meshes.end()) return Error{"verify: object " + std::to_string(obj_id) + " has no model"};
  if (bgr.cols != camera.width || bgr.rows != camera.height)
    return Error{"verify: the photo is " + std::to_string(bgr.cols) + " x " + std::to_string(bgr.rows) + ", its camera " +
                 std::to_string(camera.width) + " x " + std::to_string(camera.height)};
  std::vector<renderer::Frame> frames(candidates.size());
  for (size_t k = 0; k < candidates.size(); ++k) {
    renderer::Frame& f = frames[k];
    f.camera = camera;
    f.read_depth = false;
    f.ambient = Eigen::Vector3f::Constant(0.5f);
    renderer::Light lamp;  // at the camera: every face the camera sees is lit
    lamp.intensity = 0.6f;
    f.lights = {lamp};
    renderer::Instance inst;
    inst.mesh = mesh->second;
    inst.pose = candidates[k];
    inst.exact_depth = false;
    f.instances = {inst};
  }
  auto out = impl_->renderer.render(frames);
  if (!out) return Error{"verify: " + out.error()};
  cv::Mat photo_grey;
  cv::cvtColor(bgr, photo_grey, cv::COLOR_BGR2GRAY);
  std::vector<double> result;
  for (const auto& fr : out.value()) {
    // Pearson correlation of the two grey images over the drawn silhouette.
    double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
    long n = 0;
    for (int v = 0; v < fr.height; ++v)
      for (int u = 0; u < fr.width; ++u) {
        if (fr.idAt(u, v) == 0) continue;
        const std::uint8_t* px = &fr.rgba[(static_cast<size_t>(v) * fr.width + u) * 4];
        const double a = 0.299 * px[0] + 0.587 * px[1] + 0.114 * px[2];
        const double b = photo_grey.at<std::uint8_t>(v, u);
        sa += a, sb += b, saa += a * a, sbb += b * b, sab += a * b;
        ++n;
      }
    if (n < 50) {
      result.push_back(-1.0);
      continue;
    }
    const double N = static_cast<double>(n);
    const double cov = sab - sa * sb / N, va = saa - sa * sa / N, vb = sbb - sb * sb / N;
    result.push_back(va > 1e-9 && vb > 1e-9 ? cov / std::sqrt(va * vb) : 0.0);
  }
  return result;
}

Result<std::map<int, model::Model>> datasetModels(const std::string& dataset_dir) {
  namespace fs = std::filesystem;
  std::map<int, model::Model> models;
  std::error_code ec;
  if (fs::exists(fs::path(dataset_dir) / "yk6d_generate.yaml", ec)) {
    auto cfg = generator::loadDatasetConfig(dataset_dir);
    if (!cfg) return Error{cfg.error()};
    auto gen = generator::Generator::create(cfg.value(), /*seed=*/0);  // only its models are used
    if (!gen) return Error{dataset_dir + "/yk6d_generate.yaml: " + gen.error()};
    for (size_t i = 0; i < gen->targets().size(); ++i) models.emplace(gen->objIds()[i], gen->targets()[i]);
    return models;
  }
  const std::string models_dir = (fs::path(dataset_dir) / "models").string();
  auto infos = generator::bop::readModelsInfo(models_dir + "/models_info.json");
  if (!infos) return Error{infos.error()};
  for (const auto& entry : infos.value()) {
    auto m = loadBopModel(models_dir, entry.first);
    if (!m) return Error{m.error()};
    models.emplace(entry.first, std::move(m).value());
  }
  return models;
}

Result<int> verifyPlanarTwins(const std::string& split_dir, const std::map<int, model::Model>& models, std::vector<PoseEstimate>& estimates) {
  std::map<int, int> thin_axis;  // obj_id -> its thin axis
  for (const auto& [obj_id, m] : models)
    if (const int axis = geometry::thinBoxAxis(m.box); axis >= 0) thin_axis[obj_id] = axis;
  if (thin_axis.empty()) return 0;
  std::map<std::pair<int, int>, std::vector<size_t>> by_image;  // (scene, im) -> its estimates of flat objects
  for (size_t i = 0; i < estimates.size(); ++i)
    if (thin_axis.count(estimates[i].obj_id)) by_image[{estimates[i].scene_id, estimates[i].im_id}].push_back(i);
  if (by_image.empty()) return 0;
  auto reader = generator::bop::Reader::open(split_dir);
  if (!reader) return Error{reader.error()};
  std::map<int, model::Model> flat;
  for (const auto& [obj_id, axis] : thin_axis) flat.emplace(obj_id, models.at(obj_id));
  auto verifier = PoseVerifier::create(flat);
  if (!verifier) return Error{verifier.error()};
  int replaced = 0;
  for (int scene_id : reader->sceneIds()) {
    auto images = reader->scene(scene_id);
    if (!images) return Error{images.error()};
    for (const auto& img : images.value()) {
      const auto it = by_image.find({img.scene_id, img.im_id});
      if (it == by_image.end()) continue;
      const cv::Mat bgr = cv::imread(img.rgb_path, cv::IMREAD_COLOR);
      if (bgr.empty()) return makeError(img.rgb_path, "cannot read the image");
      for (size_t i : it->second) {
        PoseEstimate& e = estimates[i];
        const geometry::Pose twin{geometry::planarTwin(e.pose.R_m2c, e.pose.t_m2c, thin_axis.at(e.obj_id)), e.pose.t_m2c};
        auto s = verifier->scores(bgr, img.camera, e.obj_id, {e.pose, twin});
        if (!s) return Error{img.rgb_path + ": " + s.error()};
        if (s.value()[1] > s.value()[0]) {
          e.pose = twin;
          ++replaced;
        }
      }
    }
  }
  return replaced;
}

}  // namespace yk6d::eval
