// Rigid pose (R_m2c, t_m2c): p_cam = R_m2c p_model + t_m2c, metres.
#pragma once

#include <Eigen/Dense>
#include <vector>

namespace yk6d::geometry {

struct Pose {
  Eigen::Matrix3d R_m2c = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t_m2c = Eigen::Vector3d::Zero();  // metres

  Eigen::Vector3d apply(const Eigen::Vector3d& pt_model) const { return R_m2c * pt_model + t_m2c; }
  std::vector<Eigen::Vector3d> apply(const std::vector<Eigen::Vector3d>& pts_model) const;
  Pose inverse() const { return {R_m2c.transpose(), -(R_m2c.transpose() * t_m2c)}; }
  // (this * other) applies other first: p -> R (R_o p + t_o) + t.
  Pose operator*(const Pose& other) const { return {R_m2c * other.R_m2c, R_m2c * other.t_m2c + t_m2c}; }
  Eigen::Matrix4d matrix() const;
  bool finite() const { return R_m2c.allFinite() && t_m2c.allFinite(); }
};

// A flat object's two-fold pose ambiguity. Seen at a distance (weak perspective) a plane tilted by +theta and by
// -theta about the same image line gives the same picture: its points reflected in depth through the object's
// centre. The twin is that reflection, (I - 2 r r^T) R_m2c, composed with the mirror through the object's own
// plane (F: -1 on its normal axis, 0 x, 1 y, 2 z), which leaves the flat object's points where they are, so the
// twin is a proper rotation. r is the unit ray through t_m2c. Only perspective tells the two apart.
Eigen::Matrix3d planarTwin(const Eigen::Matrix3d& R_m2c, const Eigen::Vector3d& t_m2c, int normal_axis);

}  // namespace yk6d::geometry
