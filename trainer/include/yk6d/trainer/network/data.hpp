// From labelled images (generator Samples, in memory or read from BOP) to network batches.
//   image: letterboxed to imgsz x imgsz (grey 114 padding), RGB float in [0, 1];
//   labels: boxes, keypoints in letterboxed pixels; R and sigma as PoseCoding encodes them (a letterbox does not
//   change the pose; with depth_norm focal it changes sigma).
#pragma once

#include <torch/torch.h>

#include <string>
#include <vector>

#include "yk6d/core/result.hpp"
#include "yk6d/generator/labels.hpp"
#include "yk6d/geometry/box.hpp"
#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/depth.hpp"
#include "yk6d/geometry/symmetry.hpp"
#include "yk6d/trainer/network/loss.hpp"
#include "yk6d/trainer/network/pose_coding.hpp"

namespace yk6d::trainer {

// The objects a network knows: class index c <-> BOP obj_id, with what decoding and scoring need.
struct ObjectInfo {
  int obj_id = 0;
  std::string name;
  geometry::Box3 box;                    // model frame, metres
  double diameter = 0;                   // metres
  geometry::Symmetries symmetries;       // for training targets: declared ones, plus hints with sym_hints
  std::vector<Eigen::Matrix3d> sym_rotations;  // identity first, then the rotations of the symmetry transforms
  std::vector<Eigen::Vector3d> support;  // model frame, metres: the mesh's extreme points (geometry::supportPoints), for the box depth
};

struct ObjectTable {
  std::vector<ObjectInfo> objects;      // index = class
  int classOf(int obj_id) const;        // -1 if unknown
};

// Fills sym_rotations from symmetries (continuous ones sampled every `step_deg`).
void expandSymmetries(ObjectInfo& o, double step_deg = 10.0);

struct Batch {
  torch::Tensor images;                            // (B, 3, S, S)
  Targets targets;
  std::vector<geometry::Letterbox> letterbox;      // per image
  std::vector<geometry::PinholeCamera> cameras;    // per image, original K
};

struct BatchOptions {
  int imgsz = 640;            // network input side (multiple of 32)
  bool rect = true;           // input padded to multiples of 32 (batchLetterboxes), not to imgsz x imgsz
  double visib_min = 0.1;     // instances less visible than this are not targets
  PoseCoding coding;          // rotation and sigma targets (sigma recomputed from t_z)
  // Symmetric objects: R, sigma and keypoint targets from the canonical pose (geometry::canonicalPose), so that
  // they are functions of the image; keypoint visibility is then recomputed from the image's depth by the
  // generator's rule (visib_tolerance), or, without depth, "visible" inside the image. false: the raw GT pose.
  bool sym_canonical = true;
  double visib_tolerance = 0.01;  // metres
};

// The pose, sigma and keypoints an instance is trained on: canonical for symmetric objects (opts.sym_canonical).
struct InstanceTarget {
  geometry::Pose pose;
  std::array<generator::Keypoint, geometry::kNumKeypoints> keypoints;
};
InstanceTarget instanceTarget(const generator::Sample& s, const generator::InstanceLabel& inst, const ObjectInfo& object, const BatchOptions& opts);

// Letterboxes and stacks. Instances of unknown objects are dropped.
Batch makeBatch(const std::vector<const generator::Sample*>& samples, const ObjectTable& objects, const BatchOptions& opts);

// Letterboxed image tensor (3, H, W) from a BGR image.
torch::Tensor imageTensor(const cv::Mat& bgr, const geometry::Letterbox& lb);

// Each image's letterbox into the one input size a batch shares, all at the square letterbox's scale
// min(imgsz / W, imgsz / H): imgsz x imgsz, or (rect) the smallest multiples of 32 that hold every resized image.
// rect saves the padding bands' compute: one 640 x 480 image at 640 runs as 640 x 480, at 256 as 256 x 192.
std::vector<geometry::Letterbox> batchLetterboxes(const std::vector<cv::Size>& sizes, int imgsz, bool rect);

}  // namespace yk6d::trainer
