// How the network's rotation and sigma outputs encode a pose. Recorded in every checkpoint, so that a model is
// decoded the way it was trained.
//   rot_frame camera (the paper's): the head regresses R_m2c itself (egocentric).
//   rot_frame ray: the head regresses R_ray^T R_m2c, the rotation relative to the ray through the object's centre
//     (allocentric; R_ray = geometry::rayRotation(t)). An object looks the same wherever it sits in the image
//     only in this frame, so a translation-equivariant network need not learn where it is to tell its rotation.
//   depth_norm none (the paper's): sigma encodes t_z in [d_min, d_max].
//   depth_norm focal: sigma encodes t_z * f_ref / f_eff, where f_eff is the focal length in network-input pixels
//     (fx, fy times the letterbox scale). Apparent size is f_eff / t_z, so the same look gives the same sigma at
//     any focal length or input size.
#pragma once

#include <string>

#include <Eigen/Core>

#include "yk6d/core/result.hpp"
#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/depth.hpp"

namespace yk6d::trainer {

enum class RotFrame { Camera, Ray };
enum class DepthNorm { None, Focal };

Result<RotFrame> parseRotFrame(const std::string& s);    // camera | ray
Result<DepthNorm> parseDepthNorm(const std::string& s);  // none | focal
std::string toString(RotFrame f);
std::string toString(DepthNorm n);

struct PoseCoding {
  geometry::DepthRange depth;            // sigma 0 <-> d_min, 1 <-> d_max (metres; normalised depth with focal)
  RotFrame rot_frame = RotFrame::Camera;
  DepthNorm depth_norm = DepthNorm::None;
  double f_ref = 0;                      // pixels (network input), focal only: where normalised depth = t_z
  // Flat objects (thinBoxAxis) only: the rotation head was trained on either of the pose's two planar twins
  // (geometry::planarTwin; the loss takes the nearer), so decoding picks the twin whose box corners lie nearer the
  // predicted keypoints. Without it the head learns their mean, the object face on, whatever its tilt.
  bool planar_twin = false;

  // f_eff of a camera whose K is already letterboxed: sqrt(fx fy).
  static double focalOf(const geometry::PinholeCamera& cam_lb);

  double sigma(double t_z, double f_eff) const;        // training target
  double depthOf(double sigma, double f_eff) const;    // decoded t_z (metres)
  // Rotation the head is trained on, from the model -> camera pose.
  Eigen::Matrix3d rotationTarget(const Eigen::Matrix3d& R_m2c, const Eigen::Vector3d& t_m2c) const;
  // R_m2c from the head's rotation (already on SO(3)) and the decoded translation.
  Eigen::Matrix3d rotationFromHead(const Eigen::Matrix3d& R_head, const Eigen::Vector3d& t_m2c) const;
};

}  // namespace yk6d::trainer
