#include "yk6d/calib/calibrate.hpp"

#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <algorithm>
#include <cstdlib>
#include <cmath>
#include <filesystem>

#include "yk6d/core/atomic_file.hpp"
#include "yk6d/core/json_file.hpp"
#include "yk6d/core/stats.hpp"
#include "yk6d/generator/backgrounds.hpp"
#include "yk6d/viz/video.hpp"

namespace yk6d::calib {
namespace fs = std::filesystem;

Result<std::vector<Frame>> readFrames(const std::string& source, int max_frames) {
  std::error_code ec;
  std::vector<Frame> frames;
  if (fs::is_directory(source, ec)) {
    auto files = generator::listImages(source);
    if (!files) return Error{files.error()};
    if (files->empty()) return makeError(source, "no images (jpg, png, bmp, tif, webp) in this folder");
    for (const auto& f : *files) {
      cv::Mat img = cv::imread(f, cv::IMREAD_COLOR);
      if (img.empty()) return makeError(f, "cannot be read as an image");
      frames.push_back({fs::relative(f, source, ec).string(), img});
    }
    return frames;
  }
  if (!fs::is_regular_file(source, ec)) return makeError(source, "no such folder or video file");
  cv::VideoCapture cap;
  if (!viz::openVideoQuietly(cap, source)) return makeError(source, "cannot open as a video (OpenCV VideoCapture); give a folder of photos or a video file");
  // Frames evenly over the clip, decoded one by one and kept only when chosen (a long clip never sits in memory).
  const auto total = static_cast<std::int64_t>(cap.get(cv::CAP_PROP_FRAME_COUNT));  // the container's count; may be 0 or a little off
  const std::int64_t n = max_frames > 0 && total > 0 ? std::min<std::int64_t>(total, max_frames) : total;
  std::int64_t next = 0;  // the k-th chosen frame is k * total / n
  for (std::int64_t idx = 0; cap.grab(); ++idx) {
    const bool chosen = total <= 0 || max_frames <= 0 || (next < n && idx == next * total / n);
    if (!chosen) continue;
    cv::Mat f;
    if (!cap.retrieve(f) || f.empty()) continue;
    frames.push_back({"frame_" + std::to_string(idx), f.clone()});
    ++next;
    if (total <= 0 && max_frames > 0 && static_cast<std::int64_t>(frames.size()) >= max_frames) break;  // no count: the first ones
  }
  if (frames.empty()) return makeError(source, "the video holds no frames that decode");
  return frames;
}

int Calibration::usedViews() const {
  return static_cast<int>(std::count_if(views.begin(), views.end(), [](const ViewReport& v) { return v.used; }));
}

cv::Mat cameraMatrix(const geometry::PinholeCamera& camera) {
  cv::Mat k(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) k.at<double>(r, c) = camera.K(r, c);
  return k;
}

cv::Mat Calibration::K() const { return cameraMatrix(camera); }

cv::Mat Calibration::distCoeffs() const { return cv::Mat(1, 5, CV_64F, const_cast<double*>(dist.data())).clone(); }

namespace {

struct Solve {
  cv::Mat K, dist;
  double rms = 0;
  std::vector<cv::Mat> rvecs, tvecs;
  std::vector<double> per_view;
};

Solve solve(const std::vector<std::vector<cv::Point3f>>& obj, const std::vector<std::vector<cv::Point2f>>& img, cv::Size size, bool fit_k3) {
  Solve s;
  cv::Mat std_in, std_ex, per_view;
  s.rms = cv::calibrateCamera(obj, img, size, s.K, s.dist, s.rvecs, s.tvecs, std_in, std_ex, per_view, fit_k3 ? 0 : cv::CALIB_FIX_K3,
                              cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-12));
  s.per_view.assign(per_view.begin<double>(), per_view.end<double>());
  return s;
}

// Fills `cal` (its views also when it fails).
Result<bool> calibrateInto(const BoardSpec& board, const std::vector<Frame>& frames, const std::string& source,
                           const CalibrationOptions& opts, Calibration& cal) {
  if (frames.empty()) return makeError(source, "no images");
  const cv::Size size = frames.front().bgr.size();
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img;
  std::vector<size_t> view_of;  // obj/img index -> frame index
  int found_any = 0;
  for (size_t k = 0; k < frames.size(); ++k) {
    ViewReport v;
    v.name = frames[k].name;
    if (frames[k].bgr.size() != size) {
      v.reason = "its size " + std::to_string(frames[k].bgr.cols) + "x" + std::to_string(frames[k].bgr.rows) + " differs from the first image's " +
                 std::to_string(size.width) + "x" + std::to_string(size.height);
    } else {
      const BoardDetection det = detectBoard(board, frames[k].bgr);
      v.corners = static_cast<int>(det.ids.size());
      found_any += v.corners > 0;
      if (v.corners == 0) v.reason = det.markers > 0 ? "markers found, but no board corner between them" : "no board found";
      else if (v.corners < opts.min_corners) v.reason = "only " + std::to_string(v.corners) + " corners (needs " + std::to_string(opts.min_corners) + ")";
      else if (!det.spansAPlane(board)) v.reason = "its corners lie on one line of the board";
      else {
        obj.push_back(det.objectPoints(board));
        img.push_back(det.image_px);
        view_of.push_back(k);
      }
    }
    cal.views.push_back(v);
  }
  if (!found_any) return makeError(source, "no board found in any of the " + std::to_string(frames.size()) + " images (is --board the printed one?)");
  const auto enough = [&](size_t n) -> Result<bool> {
    if (static_cast<int>(n) < opts.min_views)
      return makeError(source, "only " + std::to_string(n) + " usable views of the board (needs " + std::to_string(opts.min_views) +
                                   "; see the rejected images above)");
    return true;
  };
  if (auto e = enough(obj.size()); !e) return e;
  Solve s = solve(obj, img, size, opts.fit_k3);
  // One round of outlier rejection: a view far worse than the rest is a misdetection or a blurred frame.
  const double med = median(s.per_view);
  std::vector<std::vector<cv::Point3f>> obj2;
  std::vector<std::vector<cv::Point2f>> img2;
  std::vector<size_t> view_of2;
  for (size_t i = 0; i < obj.size(); ++i) {
    if (s.per_view[i] > opts.outlier_factor * std::max(med, 0.05)) {
      char why[96];
      std::snprintf(why, sizeof why, "reprojection RMS %.2f px, over %.0fx the median %.2f px", s.per_view[i], opts.outlier_factor, med);
      cal.views[view_of[i]].reason = why;
      continue;
    }
    obj2.push_back(obj[i]);
    img2.push_back(img[i]);
    view_of2.push_back(view_of[i]);
  }
  if (obj2.size() != obj.size()) {
    if (auto e = enough(obj2.size()); !e) return e;
    s = solve(obj2, img2, size, opts.fit_k3);
  }
  for (size_t i = 0; i < view_of2.size(); ++i) {
    ViewReport& v = cal.views[view_of2[i]];
    v.used = true;
    v.rms_px = s.per_view[i];
    v.rvec = cv::Vec3d(s.rvecs[i].ptr<double>());
    v.tvec = cv::Vec3d(s.tvecs[i].ptr<double>());
  }
  cal.rms_px = s.rms;
  cal.camera = geometry::PinholeCamera::fromIntrinsics(s.K.at<double>(0, 0), s.K.at<double>(1, 1), s.K.at<double>(0, 2), s.K.at<double>(1, 2),
                                                       size.width, size.height);
  for (int k = 0; k < 5; ++k) cal.dist[k] = s.dist.at<double>(k);
  return true;
}

}  // namespace

Result<Calibration> calibrateCamera(const BoardSpec& board, const std::vector<Frame>& frames, const std::string& source,
                                    const CalibrationOptions& opts, std::vector<ViewReport>* views) {
  Calibration cal;
  auto done = calibrateInto(board, frames, source, opts, cal);
  if (views) *views = cal.views;
  if (!done) return Error{done.error()};
  return cal;
}

Result<bool> writeCameraJson(const Calibration& c, const std::string& path) {
  nlohmann::ordered_json j;
  j["cx"] = c.camera.cx();
  j["cy"] = c.camera.cy();
  j["depth_scale"] = 1.0;
  j["fx"] = c.camera.fx();
  j["fy"] = c.camera.fy();
  j["height"] = c.camera.height;
  j["width"] = c.camera.width;
  j["dist"] = c.dist;  // k1, k2, p1, p2, k3 (OpenCV); undistorted copies have none
  j["rms_px"] = c.rms_px;
  j["views_used"] = c.usedViews();
  return writeTextAtomic(path, j.dump(2) + "\n");
}

Result<Calibration> readCameraJson(const std::string& path) {
  auto j = readJsonFile(path);
  if (!j) return Error{j.error()};
  Calibration c;
  try {
    for (const char* k : {"fx", "fy", "cx", "cy", "width", "height"})
      if (!j->contains(k)) return makeError(path, std::string("not a camera.json: no '") + k + "'");
    c.camera = geometry::PinholeCamera::fromIntrinsics((*j)["fx"].get<double>(), (*j)["fy"].get<double>(), (*j)["cx"].get<double>(),
                                                       (*j)["cy"].get<double>(), (*j)["width"].get<int>(), (*j)["height"].get<int>());
    if (j->contains("dist")) {
      const auto& d = (*j)["dist"];
      if (!d.is_array() || d.size() != 5) return makeError(path, "dist must be [k1, k2, p1, p2, k3]");
      for (int k = 0; k < 5; ++k) c.dist[k] = d[k].get<double>();
    }
    if (j->contains("rms_px")) c.rms_px = (*j)["rms_px"].get<double>();
  } catch (const nlohmann::json::exception& e) {
    return makeError(path, std::string("not a camera.json (") + e.what() + ")");
  }
  if (!c.camera.valid()) return makeError(path, "not a valid camera (fx, fy and the size must be positive and finite)");
  return c;
}

cv::Mat undistortImage(const cv::Mat& image, const Calibration& c) {
  cv::Mat out;
  cv::undistort(image, out, c.K(), c.distCoeffs(), c.K());
  return out;
}

namespace {

std::vector<cv::Point2f> imageGrid(cv::Size size) {
  std::vector<cv::Point2f> px;
  for (int v = 0; v <= 20; ++v)
    for (int u = 0; u <= 20; ++u) px.emplace_back(static_cast<float>(u * (size.width - 1) / 20.0), static_cast<float>(v * (size.height - 1) / 20.0));
  return px;
}

// Where an undistorted camera with the same K sees each pixel's ray (pixels).
std::vector<cv::Point2f> undistortedPixels(const std::vector<cv::Point2f>& px, const cv::Mat& K, const cv::Mat& dist) {
  std::vector<cv::Point2f> out;
  cv::undistortPoints(px, out, K, dist, cv::noArray(), K, cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-9));
  return out;
}

}  // namespace

double maxDistortionDifferencePx(const cv::Mat& K_a, const cv::Mat& dist_a, const cv::Mat& K_b, const cv::Mat& dist_b, cv::Size size) {
  const std::vector<cv::Point2f> px = imageGrid(size), a = undistortedPixels(px, K_a, dist_a), b = undistortedPixels(px, K_b, dist_b);
  double worst = 0;
  for (size_t i = 0; i < px.size(); ++i) worst = std::max(worst, static_cast<double>(cv::norm((px[i] - a[i]) - (px[i] - b[i]))));
  return worst;
}

double maxModelDifferencePx(const cv::Mat& K_a, const cv::Mat& dist_a, const cv::Mat& K_b, const cv::Mat& dist_b, cv::Size size) {
  const std::vector<cv::Point2f> px = imageGrid(size);
  std::vector<cv::Point2f> rays_2d;  // normalised image coordinates of model a's rays
  cv::undistortPoints(px, rays_2d, K_a, dist_a, cv::noArray(), cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-9));
  std::vector<cv::Point3f> rays;
  for (const auto& r : rays_2d) rays.emplace_back(r.x, r.y, 1.f);
  std::vector<cv::Point2f> back;
  const cv::Mat zero = cv::Mat::zeros(3, 1, CV_64F);
  cv::projectPoints(rays, zero, zero, K_b, dist_b, back);
  double worst = 0;
  for (size_t i = 0; i < px.size(); ++i) worst = std::max(worst, static_cast<double>(cv::norm(px[i] - back[i])));
  return worst;
}

}  // namespace yk6d::calib
