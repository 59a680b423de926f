#include "yk6d/trainer/network/pose_coding.hpp"

#include <cmath>

#include "yk6d/geometry/symmetry.hpp"

namespace yk6d::trainer {

Result<RotFrame> parseRotFrame(const std::string& s) {
  if (s == "camera") return RotFrame::Camera;
  if (s == "ray") return RotFrame::Ray;
  return makeError("rot_frame '" + s + "': must be camera or ray");
}

Result<DepthNorm> parseDepthNorm(const std::string& s) {
  if (s == "none") return DepthNorm::None;
  if (s == "focal") return DepthNorm::Focal;
  return makeError("depth_norm '" + s + "': must be none or focal");
}

std::string toString(RotFrame f) { return f == RotFrame::Ray ? "ray" : "camera"; }
std::string toString(DepthNorm n) { return n == DepthNorm::Focal ? "focal" : "none"; }

double PoseCoding::focalOf(const geometry::PinholeCamera& cam_lb) { return std::sqrt(cam_lb.fx() * cam_lb.fy()); }

double PoseCoding::sigma(double t_z, double f_eff) const {
  const double z = depth_norm == DepthNorm::Focal ? t_z * f_ref / f_eff : t_z;
  return depth.sigma(z);
}

double PoseCoding::depthOf(double s, double f_eff) const {
  const double z = depth.depth(s);
  return depth_norm == DepthNorm::Focal ? z * f_eff / f_ref : z;
}

Eigen::Matrix3d PoseCoding::rotationTarget(const Eigen::Matrix3d& R_m2c, const Eigen::Vector3d& t_m2c) const {
  if (rot_frame == RotFrame::Camera) return R_m2c;
  return geometry::rayRotation(t_m2c).transpose() * R_m2c;
}

Eigen::Matrix3d PoseCoding::rotationFromHead(const Eigen::Matrix3d& R_head, const Eigen::Vector3d& t_m2c) const {
  if (rot_frame == RotFrame::Camera) return R_head;
  return geometry::rayRotation(t_m2c) * R_head;
}

}  // namespace yk6d::trainer
