// From head outputs to poses in the original image: R = SVD projection of the 9 numbers; t from the centre
// keypoint (o_x, o_y) and sigma through K^-1. The letterbox is folded into K (K_lb = letterbox.apply(K)), so
// t = t_z K_lb^-1 [o_lb, 1] equals t_z K^-1 [o, 1] for the same point: a pose does not depend on the input size.
#pragma once

#include <array>
#include <vector>

#include <Eigen/Core>

#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/depth.hpp"
#include "yk6d/geometry/pose.hpp"
#include "yk6d/trainer/data.hpp"
#include "yk6d/trainer/model.hpp"

namespace yk6d::trainer {

struct Detection {
  int cls = 0;
  int obj_id = 0;
  double score = 0;
  Eigen::Vector4d box = Eigen::Vector4d::Zero();   // x1 y1 x2 y2, original image pixels
  std::array<Eigen::Vector3d, 9> keypoints{};      // u, v (original pixels), visibility probability
  double sigma = 0;
  geometry::Pose pose;                              // model -> camera, metres
};

struct DecodeOptions {
  double conf = 0.25;      // minimum class score
  double iou = 0.7;        // NMS IoU (per class)
  int max_det = 100;       // per image
  geometry::DepthRange depth;
};

// Pose from the raw rotation (row-major 3x3), sigma, and the centre pixel in an image with intrinsics `cam`.
geometry::Pose decodePose(const Eigen::Matrix3d& rot9, double sigma, const Eigen::Vector2d& centre_px,
                          const geometry::PinholeCamera& cam, const geometry::DepthRange& depth);

// Per image, detections after NMS, highest score first.
std::vector<std::vector<Detection>> decode(const HeadOutput& out, const std::vector<geometry::Letterbox>& letterbox,
                                           const std::vector<geometry::PinholeCamera>& cameras, const ObjectTable& objects,
                                           const DecodeOptions& opts);

// IoU of two xyxy boxes (0 when the union is empty).
double boxIou(const Eigen::Vector4d& a, const Eigen::Vector4d& b);

// What an overlay shows: the best detection of each object, and any other with score >= conf.
std::vector<Detection> detectionsToDraw(const std::vector<Detection>& dets, double conf);

}  // namespace yk6d::trainer
