#include "yk6d/generator/backgrounds.hpp"

#include <algorithm>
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

}  // namespace yk6d::generator
