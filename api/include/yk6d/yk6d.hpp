// yk6d's embedding API: 6D poses from a trained checkpoint, for robot and XR apps.
//
//   #include <yk6d/yk6d.hpp>
//   auto est = yk6d::PoseEstimator::load("best.pt");
//   std::vector<yk6d::ObjectPose> poses = est.estimate(bgr_image, K);
//
// CMake: find_package(yk6d REQUIRED) and target_link_libraries(app PRIVATE yk6d::yk6d) (examples/estimate_pose).
// Conventions as everywhere in yk6d (docs/conventions.md): metres, OpenCV camera axes (x right, y down, z
// forward), R and t map model -> camera, pixel centres at integer (u, v). Only OpenCV's core and Eigen appear
// here; LibTorch stays inside libyk6d.
#pragma once

#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace yk6d {

// The version of the library (and of the CLI built with it).
std::string version();

struct ObjectPose {
  int obj_id = 0;             // the object's id in the training dataset (BOP obj_id)
  std::string name;           // its name there (model file stem)
  double score = 0;           // detection score in [0, 1]
  Eigen::Matrix3d R_m2c = Eigen::Matrix3d::Identity();  // rotation, model -> camera
  Eigen::Vector3d t_m2c = Eigen::Vector3d::Zero();      // translation, metres
  Eigen::Vector4d box_xyxy = Eigen::Vector4d::Zero();   // 2D box x1 y1 x2 y2, pixels of the input image
  // The 9 keypoints as the keypoint head sees them: the 8 corners of the model's 3D box, then its centre
  // (order in docs/conventions.md); u, v in pixels of the input image and the probability of being visible.
  std::array<Eigen::Vector3d, 9> keypoints{};
};

struct EstimatorOptions {
  double conf = -1;          // minimum score; < 0: the checkpoint's calibrated threshold, else 0.25
  double iou = 0.7;          // NMS IoU, per class
  int max_det = 100;         // poses per image at most
  int imgsz = 0;             // network input side (multiple of 32); 0: the training one
  // Pad each side only to a multiple of 32 (true: 640 x 480 runs as 640 x 480) or to imgsz x imgsz (false);
  // unset: as the checkpoint was trained (rect since 2026-12-20, square before).
  std::optional<bool> rect;
  std::string pose = "head"; // head (the paper's direct R, t), pnp (solvePnP on the keypoints), fused
  int threads = 0;           // LibTorch threads, set once per process; 0: leave as they are
};

// Loads once, then estimates on any number of images. Not thread-safe: use one estimator per thread.
class PoseEstimator {
 public:
  // Throws std::runtime_error with a one-line message naming the file when it cannot be used.
  static PoseEstimator load(const std::string& checkpoint, const EstimatorOptions& options = {});

  // `bgr`: 8-bit, 1, 3 or 4 channels (OpenCV's order), any size. `K`: the camera matrix of that image
  // (fx, fy, cx, cy; pixels). Poses sorted by score, highest first. Throws std::invalid_argument on an empty
  // image or a K that is not a pinhole matrix.
  std::vector<ObjectPose> estimate(const cv::Mat& bgr, const Eigen::Matrix3d& K) const;
  std::vector<ObjectPose> estimate(const cv::Mat& bgr, const cv::Matx33d& K) const;

  // The score threshold in use (see EstimatorOptions::conf) and the network's input side.
  double conf() const;
  int imgsz() const;
  // The objects the checkpoint knows: (obj_id, name), by class index.
  std::vector<std::pair<int, std::string>> objects() const;

  PoseEstimator(PoseEstimator&&) noexcept;
  PoseEstimator& operator=(PoseEstimator&&) noexcept;
  ~PoseEstimator();

 private:
  struct Impl;
  explicit PoseEstimator(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace yk6d
