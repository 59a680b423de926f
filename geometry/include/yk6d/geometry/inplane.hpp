// In-plane rotation augmentation (paper, eq. rz/homo): rotating the scene by theta about the optical axis
// keeps every depth, so the image moves by the homography H = K R_z(theta) K^-1 and the pose becomes
// (R_z R, R_z t). Labels stay exact for any K, including an off-centre principal point.
#pragma once

#include <Eigen/Core>

#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/pose.hpp"

namespace yk6d::geometry {

Eigen::Matrix3d inPlaneHomography(const PinholeCamera& cam, double theta_rad);
Pose rotatePoseInPlane(const Pose& pose, double theta_rad);
// Applies a homography to a pixel (continuous OpenCV coordinates).
Eigen::Vector2d applyHomography(const Eigen::Matrix3d& H, const Eigen::Vector2d& uv);

}  // namespace yk6d::geometry
