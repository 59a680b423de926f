#include "yk6d/generator/backgrounds.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <list>
#include <map>
#include <mutex>
#include <set>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "yk6d/model/assets.hpp"

namespace yk6d::generator {

namespace fs = std::filesystem;

std::string backgroundsFolder(const GeneratorConfig& cfg) {
  if (!cfg.backgrounds.empty()) return cfg.backgrounds;
  const std::string root = cfg.assets.empty() ? model::AssetRegistry::defaultRoot() : cfg.assets;
  return (fs::path(root) / "backgrounds").string();
}

Result<std::vector<std::string>> listImages(const std::string& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) return makeError(folder, "folder does not exist");
  static const std::set<std::string> exts = {".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp"};
  std::vector<std::string> files;
  for (auto it = fs::recursive_directory_iterator(folder, fs::directory_options::skip_permission_denied, ec);
       it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (ec) break;
    if (!it->is_regular_file(ec)) continue;
    std::string ext = it->path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
    if (exts.count(ext)) files.push_back(it->path().string());
  }
  if (files.empty()) return makeError(folder, "folder has no images (jpg, png, bmp, tif, webp)");
  std::sort(files.begin(), files.end());
  return files;
}

struct BackgroundPhotos::Impl {
  std::vector<std::string> files;
  size_t capacity = 256;
  std::mutex mu;
  std::map<int, std::pair<cv::Mat, std::list<int>::iterator>> cache;
  std::list<int> lru;
  std::set<int> bad;
  std::atomic<std::int64_t> unreadable{0};

  cv::Mat get(int index) {
    std::lock_guard<std::mutex> lock(mu);
    for (size_t tries = 0; tries < files.size(); ++tries) {
      const int i = static_cast<int>((static_cast<size_t>(index) + tries) % files.size());
      if (bad.count(i)) continue;
      auto it = cache.find(i);
      if (it != cache.end()) {
        lru.splice(lru.begin(), lru, it->second.second);
        return it->second.first;
      }
      cv::Mat img;
      try {
        img = cv::imread(files[static_cast<size_t>(i)], cv::IMREAD_COLOR);
      } catch (const cv::Exception&) {  // e.g. beyond OpenCV's pixel limit: treat as unreadable
        img.release();
      }
      if (img.empty()) {
        std::fprintf(stderr, "warning: %s: cannot decode background image, skipped\n", files[static_cast<size_t>(i)].c_str());
        bad.insert(i);
        ++unreadable;
        continue;
      }
      lru.push_front(i);
      cache[i] = {img, lru.begin()};
      if (cache.size() > capacity) {
        cache.erase(lru.back());
        lru.pop_back();
      }
      return img;
    }
    throw Failure("backgrounds: none of the " + std::to_string(files.size()) + " images can be decoded");
  }
};

BackgroundPhotos::BackgroundPhotos(std::vector<std::string> files, size_t capacity) : impl_(std::make_unique<Impl>()) {
  impl_->files = std::move(files);
  impl_->capacity = std::max<size_t>(1, capacity);
}
BackgroundPhotos::BackgroundPhotos(BackgroundPhotos&&) noexcept = default;
BackgroundPhotos& BackgroundPhotos::operator=(BackgroundPhotos&&) noexcept = default;
BackgroundPhotos::~BackgroundPhotos() = default;

Result<BackgroundPhotos> BackgroundPhotos::open(const std::string& folder, size_t capacity) {
  auto files = listImages(folder);
  if (!files) return Error{files.error()};
  return BackgroundPhotos(std::move(files).value(), capacity);
}

const std::vector<std::string>& BackgroundPhotos::files() const { return impl_->files; }
std::int64_t BackgroundPhotos::unreadable() const { return impl_->unreadable.load(); }

cv::Mat BackgroundPhotos::frame(const BackgroundDraw& d, int width, int height) {
  const cv::Mat photo = impl_->get(std::max(0, d.photo));
  const double aspect = static_cast<double>(width) / height;
  double cw = photo.cols, ch = photo.rows;
  if (cw / ch > aspect) cw = ch * aspect; else ch = cw / aspect;
  cw *= d.crop[2];
  ch *= d.crop[3];
  cv::Rect roi(static_cast<int>(d.crop[0] * photo.cols), static_cast<int>(d.crop[1] * photo.rows), std::max(1, static_cast<int>(cw)),
               std::max(1, static_cast<int>(ch)));
  roi &= cv::Rect(0, 0, photo.cols, photo.rows);
  cv::Mat resized;
  const bool shrink = roi.width > width;
  cv::resize(photo(roi), resized, cv::Size(width, height), 0, 0, shrink ? cv::INTER_AREA : cv::INTER_LINEAR);
  return resized;
}

cv::Mat proceduralBackground(std::uint64_t seed, int width, int height) {
  cv::RNG rng(seed);
  const cv::Size size(width, height);
  auto colour = [&] { return cv::Scalar(rng.uniform(0, 256), rng.uniform(0, 256), rng.uniform(0, 256)); };
  // A coarse random colour field, upsampled smoothly: blobs from half the frame to 1/32 of it.
  const int cells = 2 << rng.uniform(0, 5);
  cv::Mat coarse(cells, std::max(1, cells * width / std::max(1, height)), CV_8UC3), img;
  rng.fill(coarse, cv::RNG::UNIFORM, 0, 256);
  cv::resize(coarse, img, size, 0, 0, rng.uniform(0, 2) ? cv::INTER_CUBIC : cv::INTER_NEAREST);
  // Grain (concrete, fabric, carpet) at a random scale and strength.
  {
    const int scale = 1 << rng.uniform(0, 4);
    cv::Mat grain(std::max(1, height / scale), std::max(1, width / scale), CV_16SC3), up;
    rng.fill(grain, cv::RNG::NORMAL, 0, rng.uniform(2, 40));
    cv::resize(grain, up, size, 0, 0, cv::INTER_LINEAR);
    img.convertTo(img, CV_16SC3);
    img += up;
    img.convertTo(img, CV_8UC3);
  }
  // Stripes in half of them: a sinusoid of random period and angle, multiplied in.
  if (rng.uniform(0, 2)) {
    const double period = rng.uniform(4.0, std::max(8.0, width / 2.0)), angle = rng.uniform(0.0, CV_PI), depth = rng.uniform(0.2, 0.8);
    const double c = std::cos(angle) * 2 * CV_PI / period, s = std::sin(angle) * 2 * CV_PI / period;
    for (int v = 0; v < height; ++v) {
      auto* row = img.ptr<cv::Vec3b>(v);
      for (int u = 0; u < width; ++u) {
        const double f = 1 - depth * 0.5 * (1 + std::sin(c * u + s * v));
        for (int k = 0; k < 3; ++k) row[u][k] = cv::saturate_cast<std::uint8_t>(row[u][k] * f);
      }
    }
  }
  // Shapes with edges and corners, filled or outlined.
  const int shapes = rng.uniform(5, 40), side = std::max(width, height);
  for (int i = 0; i < shapes; ++i) {
    const cv::Point p(rng.uniform(0, width), rng.uniform(0, height));
    const int r = rng.uniform(2, std::max(3, side / 4));
    const int thick = rng.uniform(0, 3) == 0 ? rng.uniform(1, 6) : cv::FILLED;
    switch (rng.uniform(0, 4)) {
      case 0: cv::rectangle(img, p, p + cv::Point(rng.uniform(-r, r + 1), rng.uniform(-r, r + 1)), colour(), thick, cv::LINE_AA); break;
      case 1: cv::ellipse(img, p, cv::Size(r, rng.uniform(1, r + 1)), rng.uniform(0.0, 180.0), 0, 360, colour(), thick, cv::LINE_AA); break;
      case 2: cv::line(img, p, cv::Point(rng.uniform(0, width), rng.uniform(0, height)), colour(), rng.uniform(1, 8), cv::LINE_AA); break;
      default: {
        std::vector<cv::Point> poly;
        for (int k = rng.uniform(3, 7); k > 0; --k) poly.push_back(p + cv::Point(rng.uniform(-r, r + 1), rng.uniform(-r, r + 1)));
        if (thick == cv::FILLED) cv::fillPoly(img, std::vector<std::vector<cv::Point>>{poly}, colour(), cv::LINE_AA);
        else cv::polylines(img, poly, true, colour(), thick, cv::LINE_AA);
      }
    }
  }
  // Photos are rarely this saturated: scale saturation by 0.15-1 and brightness by 0.5-1.2.
  {
    cv::Mat hsv;
    cv::cvtColor(img, hsv, cv::COLOR_BGR2HSV);
    std::vector<cv::Mat> ch;
    cv::split(hsv, ch);
    ch[1].convertTo(ch[1], CV_8U, rng.uniform(0.15, 1.0));
    ch[2].convertTo(ch[2], CV_8U, rng.uniform(0.5, 1.2));
    cv::merge(ch, hsv);
    cv::cvtColor(hsv, img, cv::COLOR_HSV2BGR);
  }
  const double sigma = rng.uniform(0.0, 2.0);
  if (sigma > 0.3) cv::GaussianBlur(img, img, cv::Size(), sigma);
  return img;
}

}  // namespace yk6d::generator
