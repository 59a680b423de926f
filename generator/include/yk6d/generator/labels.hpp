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

// The part of an amodal silhouette beyond the image border. bop_toolkit's calc_gt_info renders each object
// alone on a canvas 3x the image (the image in its middle), so its px_count_all, visib_fract and bbox_obj cover
// the whole silhouette, truncated part included; ours do the same.
struct Truncation {
  int px_outside = 0;  // silhouette pixels outside the image (within the 3x canvas)
  BoxXywh bbox_full;   // box of the whole silhouette in image coordinates (x, y may be < 0); updateMaskStatistics keeps it
};

struct InstanceLabel {
  int obj_id = 0;                 // BOP object id (1-based)
  geometry::Pose pose;            // model -> camera, metres
  BoxXywh bbox_obj;               // of the whole amodal silhouette, outside the image too (bop_toolkit's); -1s when nothing is visible
  BoxXywh bbox_visib;             // of the visible mask
  int px_count_all = 0;           // amodal silhouette pixels: the mask's plus truncation.px_outside
  int px_count_valid = 0;         // amodal pixels in the image with valid depth (= the mask's for synthetic data)
  int px_count_visib = 0;         // visible mask pixels
  double visib_fract = 0.0;       // px_count_visib / px_count_all (0 when px_count_all is 0)
  // The whole amodal silhouette on bop_toolkit's canvas (3 x 3 images, this image in the middle, which holds
  // `mask`) when part of it is beyond the border; else empty. Warps move it with the image.
  cv::Mat mask_canvas;            // CV_8U 0/255, 3 width x 3 height
  Truncation truncation;          // what of the silhouette the image does not hold: from mask_canvas, or from
                                  // scene_gt_info.json for a BOP image (which has no canvas)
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

// A copy whose images and masks have buffers of their own (cv::Mat copies share pixels, and augmentation
// works in place): for a sample used more than once.
Sample deepCopy(const Sample& s);

// Box of the non-zero pixels of a CV_8U mask.
BoxXywh maskBox(const cv::Mat& mask);

// Visibility of a keypoint at `uv` with camera depth `z` against a rendered depth map (metres, 0 = empty).
KeypointVisibility keypointVisibility(const Eigen::Vector2d& uv, double z, const cv::Mat& depth_m, double tolerance_m);

// True when the mask has a pixel on the image's outermost row or column (the silhouette may go on beyond it).
bool touchesBorder(const cv::Mat& mask);

// Fills bbox_obj, bbox_visib, px_count_* and visib_fract from the instance's two masks and its truncation.
void updateMaskStatistics(InstanceLabel& label);

// Warps the instance's amodal silhouette like the image, by the homography H (pixels, old -> new; with
// warpAffine when `affine`, as for a zoom), with nearest-neighbour sampling: the mask alone while the
// silhouette stays in the image, else the whole silhouette on bop_toolkit's canvas, so that what the warp moves
// out (or in) is still counted. A BOP image's truncation (known only as counts) is moved as an estimate: its
// area scaled by `area_scale` (z^2 for a zoom by z, 1 for an in-plane rotation), its box's corners mapped by H.
// Call it after warping mask_visib (whose pixels it keeps in the mask), and updateMaskStatistics after it.
void warpSilhouette(InstanceLabel& label, const Eigen::Matrix3d& H, double area_scale, bool affine);

}  // namespace yk6d::generator
