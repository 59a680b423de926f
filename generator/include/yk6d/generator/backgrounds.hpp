// Background photos: listed once, decoded on demand (least recently used dropped first), cropped and resized
// to a frame. The generator renders over them; BOP training images get them by background replacement.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "yk6d/core/result.hpp"
#include "yk6d/generator/scene.hpp"

namespace yk6d::generator {

// The photo folder a config names: `backgrounds`, else the asset folder's backgrounds/ (`assets`, else the
// bundled assets).
std::string backgroundsFolder(const GeneratorConfig& cfg);

// Lists image files (jpg, jpeg, png, bmp, tif, tiff, webp) under a folder, recursively, sorted.
Result<std::vector<std::string>> listImages(const std::string& folder);

// A procedural background from `seed` (BGR, CV_8UC3, width x height), the same for the same seed: a smooth
// random colour field, grain at a random scale, sometimes stripes, and a few dozen random shapes (rectangles,
// ellipses, lines, polygons), toned down in saturation and brightness, with blur. Domain randomisation's random textures: kinds of clutter that a photo
// folder of a few dozen images does not hold.
cv::Mat proceduralBackground(std::uint64_t seed, int width, int height);

class BackgroundPhotos {
 public:
  // `capacity` decoded photos are kept in memory.
  BackgroundPhotos(std::vector<std::string> files, size_t capacity);
  static Result<BackgroundPhotos> open(const std::string& folder, size_t capacity);
  BackgroundPhotos(BackgroundPhotos&&) noexcept;
  BackgroundPhotos& operator=(BackgroundPhotos&&) noexcept;
  ~BackgroundPhotos();

  const std::vector<std::string>& files() const;
  // Photo d.photo (or the next readable one: unreadable files are reported once and skipped), the part
  // d.crop of it with the frame's aspect ratio, resized to width x height. BGR, CV_8UC3. Thread-safe; throws
  // Failure when no photo can be decoded.
  cv::Mat frame(const BackgroundDraw& d, int width, int height);
  std::int64_t unreadable() const;  // photos that could not be decoded so far

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace yk6d::generator
