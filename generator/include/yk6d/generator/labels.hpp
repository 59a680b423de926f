// Labels of one generated image, in memory (metres). The BOP writer converts to millimetres on disk.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/conventions.hpp"
#include "yk6d/geometry/pose.hpp"

namespace yk6d::generator {

// Keypoint visibility (scene_gt_kp.json): 0 outside the image, 1 inside but occluded (the rendered depth at its
// pixel is nearer than the point by more than the occlusion tolerance, default 10 mm), 2 visible.
enum class KeypointVisibility : int { Outside = 0, Occluded = 1, Visible = 2 };

struct Keypoint {
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();  // pixels
  double z = 0.0;                                 // camera-frame depth of the 3D point, metres
  KeypointVisibility visibility = KeypointVisibility::Outside;
};

// 2D box as bop_toolkit writes it: x, y of the top-left pixel, w = x_max - x_min, h = y_max - y_min over the
// pixels (so a single pixel has w = h = 0); all -1 when there are no pixels.
struct BoxXywh {
  int x = -1, y = -1, w = -1, h = -1;
  bool empty() const { return w < 0 || h < 0; }
  // The box's continuous pixel edges (x0, y0, x1, y1): pixel centres sit at integers, so the first pixel starts
  // at x - 0.5 and the last (x + w) ends at x + w + 0.5.
  Eigen::Vector4d edges() const { return {x - 0.5, y - 0.5, x + w + 0.5, y + h + 0.5}; }
};

struct InstanceLabel {
  int obj_id = 0;                 // BOP object id (1-based)
  geometry::Pose pose;            // model -> camera, metres
  BoxXywh bbox_obj;               // of the amodal mask (clipped to the image; bop_toolkit does not clip)
  BoxXywh bbox_visib;             // of the visible mask
  int px_count_all = 0;           // amodal mask pixels
  int px_count_valid = 0;         // amodal pixels with valid depth (= px_count_all for synthetic data)
  int px_count_visib = 0;         // visible mask pixels
  double visib_fract = 0.0;       // px_count_visib / px_count_all (0 when px_count_all is 0)
  std::array<Keypoint, geometry::kNumKeypoints> keypoints;
  cv::Mat mask;                   // CV_8U 0/255, amodal
  cv::Mat mask_visib;             // CV_8U 0/255, visible
};

// One generated image with everything the BOP writer writes and the trainer reads.
struct Sample {
  std::int64_t index = 0;         // global image index in the dataset (0..count-1)
  int scene_id = 0;
  int im_id = 0;
  geometry::PinholeCamera camera; // K of this image (after augmentation)
  cv::Mat rgb;                    // CV_8UC3, BGR (OpenCV order)
  cv::Mat depth;                  // CV_32F metres, 0 = no surface; empty for a BOP image without depth
  std::vector<InstanceLabel> instances;  // targets only (distractors carry no labels)
};

// Box of the non-zero pixels of a CV_8U mask.
BoxXywh maskBox(const cv::Mat& mask);

// Visibility of a keypoint at `uv` with camera depth `z` against a rendered depth map (metres, 0 = empty).
KeypointVisibility keypointVisibility(const Eigen::Vector2d& uv, double z, const cv::Mat& depth_m, double tolerance_m);

// Fills bbox_obj, bbox_visib, px_count_* and visib_fract from the instance's two masks.
void updateMaskStatistics(InstanceLabel& label);

}  // namespace yk6d::generator
