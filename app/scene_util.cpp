#include "scene_util.hpp"

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "yk6d/model/assets.hpp"

namespace yk6d::app {

namespace fs = std::filesystem;

renderer::TextureHandle uploadBackgroundFile(renderer::Renderer& r, const std::string& path) {
  cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
  if (bgr.empty()) throw Failure(path + ": cannot read image");
  cv::Mat rgba;
  cv::cvtColor(bgr, rgba, cv::COLOR_BGR2RGBA);
  auto h = r.addBackground(rgba.cols, rgba.rows, rgba.data);
  if (!h) throw Failure(path + ": " + h.error());
  return h.value();
}

std::string defaultBackgroundPath() {
  const fs::path dir = fs::path(model::AssetRegistry::defaultRoot()) / "backgrounds";
  std::vector<std::string> files;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.path().extension() == ".jpg" || e.path().extension() == ".png") files.push_back(e.path().string());
  if (files.empty()) throw Failure(dir.string() + ": no background images");
  std::sort(files.begin(), files.end());
  return files.front();
}

geometry::PinholeCamera defaultCamera(int width, int height) {
  const double f = 0.5 * width / std::tan(30.0 * 3.14159265358979 / 180.0);
  return geometry::PinholeCamera::fromIntrinsics(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height);
}

std::vector<renderer::Light> defaultLights(int count) {
  std::vector<renderer::Light> lights;
  const Eigen::Vector3d pos[4] = {{0.6, -0.8, 0.0}, {-0.8, -0.2, 0.3}, {0.0, 0.9, 0.2}, {0.2, -0.3, -0.5}};
  const float intensity[4] = {0.9f, 0.45f, 0.3f, 0.3f};
  for (int i = 0; i < count && i < 4; ++i) {
    renderer::Light l;
    l.position_cam = pos[i];
    l.intensity = intensity[i];
    lights.push_back(l);
  }
  return lights;
}

}  // namespace yk6d::app
