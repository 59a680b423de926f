// Camera calibration from photos of a board: the pinhole model plus OpenCV's five distortion coefficients,
// views checked one by one, and undistorted copies on which yk6d's pinhole convention holds.
#pragma once

#include <array>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "yk6d/calib/board.hpp"
#include "yk6d/core/result.hpp"
#include "yk6d/geometry/camera.hpp"

namespace yk6d::calib {

// One photo or video frame.
struct Frame {
  std::string name;  // the file name, or "frame_<n>" of a video
  cv::Mat bgr;
};

// The photos of a folder (sorted, recursively), or frames of a video taken evenly, at most `max_frames`
// (0: every frame). Errors name the source: no images, a video that cannot be opened, an unreadable image.
Result<std::vector<Frame>> readFrames(const std::string& source, int max_frames = 60);

struct CalibrationOptions {
  int min_views = 8;            // usable views needed (an error below it)
  int min_corners = 8;          // corners a view needs, not all on one line of the board
  double outlier_factor = 3.0;  // a view whose RMS exceeds this x the median is dropped, and the rest solved again
  bool fit_k3 = false;          // also the sixth-order radial term; off, k3 = 0 as ROS's camera_calibration does: free, it
                                // trades against k2 and bends the model in the corners the board did not reach
};

struct ViewReport {
  std::string name;
  bool used = false;
  std::string reason;  // why it was rejected ("" when used)
  int corners = 0;
  double rms_px = 0;   // its reprojection RMS (used views)
  cv::Vec3d rvec, tvec;  // board -> camera (metres), used views
};

struct Calibration {
  geometry::PinholeCamera camera;           // K and the image size
  std::array<double, 5> dist{};             // k1, k2, p1, p2, k3 (OpenCV's model)
  double rms_px = 0;                        // over every corner of the used views
  std::vector<ViewReport> views;            // in the frames' order
  int usedViews() const;
  cv::Mat K() const;  // cameraMatrix(camera)
  cv::Mat distCoeffs() const;
};

// `camera`'s K as OpenCV's 3x3 CV_64F camera matrix.
cv::Mat cameraMatrix(const geometry::PinholeCamera& camera);

// Finds the board in every frame and calibrates. Errors name `source` and the problem: no board in any frame,
// fewer usable views than options.min_views. `views`, when given, gets every frame's report, also on an error.
Result<Calibration> calibrateCamera(const BoardSpec& board, const std::vector<Frame>& frames, const std::string& source,
                                    const CalibrationOptions& opts = {}, std::vector<ViewReport>* views = nullptr);

// camera.json: BOP's fx, fy, cx, cy, width, height, depth_scale, plus dist [k1, k2, p1, p2, k3] and the RMS.
// Written atomically.
Result<bool> writeCameraJson(const Calibration& c, const std::string& path);
// Reads a camera.json; dist is zero when it has none.
Result<Calibration> readCameraJson(const std::string& path);

// The image as a distortion-free pinhole camera with the same K would see it (bilinear).
cv::Mat undistortImage(const cv::Mat& image, const Calibration& c);

// How far two camera models (K and distortion each) disagree, in pixels: the largest distance, over a grid on
// the image, between a pixel and where model b projects the ray that model a sees there. K and the distortion
// trade off against each other, so they are compared together, not coefficient by coefficient.
double maxModelDifferencePx(const cv::Mat& K_a, const cv::Mat& dist_a, const cv::Mat& K_b, const cv::Mat& dist_b, cv::Size size);
// How far two distortion models disagree, in pixels: the largest difference, over the same grid, between how far
// each model (with its own K) moves a pixel from where an undistorted camera would see its ray.
double maxDistortionDifferencePx(const cv::Mat& K_a, const cv::Mat& dist_a, const cv::Mat& K_b, const cv::Mat& dist_b, cv::Size size);

}  // namespace yk6d::calib
