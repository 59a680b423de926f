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

// Zoom about a pixel (the generator's zoom augmentation): uv' = z (uv - centre) + centre, so K becomes A K with
// A = [z 0 (1-z)c_x; 0 z (1-z)c_y; 0 0 1]. The pose is unchanged: the same scene through another camera.
Eigen::Matrix3d zoomAbout(double z, const Eigen::Vector2d& centre_px);
// The pixel at a fraction of a width x height image (0.5, 0.5: its middle), pixel centres at integers.
Eigen::Vector2d pixelAtFraction(const Eigen::Vector2d& fraction, int width, int height);

}  // namespace yk6d::geometry
