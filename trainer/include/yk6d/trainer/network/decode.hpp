// From head outputs to poses in the original image: R = SVD projection of the 9 numbers; t from the centre
// keypoint (o_x, o_y) and sigma through K^-1. The letterbox is folded into K (K_lb = letterbox.apply(K)), so
// t = t_z K_lb^-1 [o_lb, 1] equals t_z K^-1 [o, 1] for the same point: a pose does not depend on the input size.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "yk6d/core/result.hpp"
#include "yk6d/geometry/box.hpp"
#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/depth.hpp"
#include "yk6d/geometry/metrics.hpp"
#include "yk6d/geometry/pose.hpp"
#include "yk6d/trainer/network/data.hpp"
#include "yk6d/trainer/network/model.hpp"
#include "yk6d/trainer/network/pose_coding.hpp"

namespace yk6d::trainer {

using geometry::kThinBoxRatio;
using geometry::thinBoxAxis;  // the box's thin axis, -1 when none (geometry/box.hpp)

struct Detection {
  int cls = 0;
  int obj_id = 0;
  double score = 0;
  Eigen::Vector4d box = Eigen::Vector4d::Zero();   // x1 y1 x2 y2, original image pixels
  std::array<Eigen::Vector3d, 9> keypoints{};      // u, v (original pixels), visibility probability
  double sigma = 0;
  geometry::Pose pose;                              // model -> camera, metres
};

// Where a detection's pose comes from.
enum class PoseSource {
  Head,   // the paper's: R from the rotation head, t from sigma and the centre keypoint
  Pnp,    // OpenCV's solvePnP on the predicted keypoints (EPnP, then iterative refinement)
  Fused,  // iterative PnP started from the head's pose
};
Result<PoseSource> parsePoseSource(const std::string& name);  // head | pnp | fused

// Where a head pose's depth comes from (the ray through the centre keypoint stays the head's).
enum class DepthSource {
  Sigma,   // the depth head (the paper's)
  Box,     // the detection box's size, given the head's rotation (geometry::depthFromBoxSize's bound)
  Nearer,  // the nearer of the two: the box bounds the depth from above (a visible box is never the larger)
};
Result<DepthSource> parseDepthSource(const std::string& name);  // sigma | box | nearer

struct DecodeOptions {
  double conf = 0.25;      // minimum class score
  double iou = 0.7;        // NMS IoU (per class)
  int max_det = 100;       // per image
  PoseCoding coding;       // from the checkpoint
  PoseSource pose = PoseSource::Head;
  DepthSource depth = DepthSource::Sigma;
};

// The head pose `pose` moved along its ray to the depth that `source` gives for the detection box `box_xyxy`
// (pixels of `cam`); the 3D box's corners stand in for an object without support points.
geometry::Pose withBoxDepth(const geometry::Pose& pose, const Eigen::Vector4d& box_xyxy, const ObjectInfo& object,
                            const geometry::PinholeCamera& cam, DepthSource source);

// Pose from the 9 keypoints (the 3D box's corners and its centre, `box` in the model frame) seen at `uv` (pixels
// of an image with intrinsics `cam`); only those with use[k] count, at least 6. Pnp: EPnP, then Levenberg-
// Marquardt; with `init`, Levenberg-Marquardt from it (Fused). Returns false (and leaves `out`) when it cannot.
// A thin box (thinBoxAxis: boards, phones, plates) has corner pairs that nearly coincide in the image, and PnP
// on 8 near-coplanar points is degenerate (a 2 mm board came out a metre away): it is solved as the plane
// through its middle, each corner pair one point (the mean of its usable image points) and the centre moved onto
// it, by IPPE (OpenCV's planar solver), then Levenberg-Marquardt; at least 4 points.
bool poseFromKeypoints(const std::array<Eigen::Vector2d, 9>& uv, const std::array<bool, 9>& use, const geometry::Box3& box,
                       const geometry::PinholeCamera& cam, const geometry::Pose* init, geometry::Pose& out);

// A flat object's head pose or its planar twin (geometry::planarTwin), whichever puts the box's 8 corners nearer
// the detection's keypoints (pixels of `cam`): perspective, which only the keypoints see, tells them apart.
geometry::Pose nearerPlanarTwin(const Detection& d, const geometry::Box3& box, int normal_axis, const geometry::PinholeCamera& cam);

// Pose from the raw rotation (row-major 3x3), sigma, and the centre pixel in the network input, whose
// intrinsics are `cam_lb` (the letterboxed K).
geometry::Pose decodePose(const Eigen::Matrix3d& rot9, double sigma, const Eigen::Vector2d& centre_px,
                          const geometry::PinholeCamera& cam_lb, const PoseCoding& coding);

// Per image, detections after NMS, highest score first.
std::vector<std::vector<Detection>> decode(const HeadOutput& out, const std::vector<geometry::Letterbox>& letterbox,
                                           const std::vector<geometry::PinholeCamera>& cameras, const ObjectTable& objects,
                                           const DecodeOptions& opts);

using geometry::boxIou;  // IoU of two xyxy boxes (geometry/metrics.hpp)

// What an overlay shows: the best detection of each object, and any other with score >= conf.
std::vector<Detection> detectionsToDraw(const std::vector<Detection>& dets, double conf);

}  // namespace yk6d::trainer
