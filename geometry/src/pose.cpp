#include "yk6d/geometry/pose.hpp"

#include "yk6d/geometry/box.hpp"
#include "yk6d/geometry/inplane.hpp"
#include "yk6d/geometry/keypoints.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/geometry/symmetry.hpp"

#include <cmath>
#include <limits>

namespace yk6d::geometry {

std::vector<Eigen::Vector3d> Pose::apply(const std::vector<Eigen::Vector3d>& pts_model) const {
  std::vector<Eigen::Vector3d> pts_cam;
  pts_cam.reserve(pts_model.size());
  for (const auto& p : pts_model) pts_cam.push_back(R_m2c * p + t_m2c);
  return pts_cam;
}

Eigen::Matrix4d Pose::matrix() const {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = R_m2c;
  T.topRightCorner<3, 1>() = t_m2c;
  return T;
}

Box3 Box3::fromPoints(const std::vector<Eigen::Vector3d>& pts) {
  Box3 b;
  if (pts.empty()) return b;
  b.min = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  b.max = -b.min;
  for (const auto& p : pts) {
    b.min = b.min.cwiseMin(p);
    b.max = b.max.cwiseMax(p);
  }
  return b;
}

Eigen::Vector3d Box3::corner(int i) const {
  return {(i & 1) ? max.x() : min.x(), (i & 2) ? max.y() : min.y(), (i & 4) ? max.z() : min.z()};
}

std::array<Eigen::Vector3d, kNumCorners> Box3::corners() const {
  std::array<Eigen::Vector3d, kNumCorners> c;
  for (int i = 0; i < kNumCorners; ++i) c[i] = corner(i);
  return c;
}

Keypoints3 modelKeypoints(const Box3& box_model) {
  Keypoints3 kps;
  for (int i = 0; i < kNumCorners; ++i) kps[i] = box_model.corner(i);
  kps[kCentreKeypoint] = Eigen::Vector3d::Zero();  // model origin
  return kps;
}

Keypoints3 keypointsInCamera(const Keypoints3& kps_model, const Pose& pose) {
  Keypoints3 out;
  for (int i = 0; i < kNumKeypoints; ++i) out[i] = pose.apply(kps_model[i]);
  return out;
}

Keypoints2 projectKeypoints(const Keypoints3& kps_model, const Pose& pose, const PinholeCamera& cam) {
  Keypoints2 out;
  for (int i = 0; i < kNumKeypoints; ++i) out[i] = cam.project(pose.apply(kps_model[i]));
  return out;
}

Eigen::Matrix3d inPlaneHomography(const PinholeCamera& cam, double theta_rad) {
  return cam.K * rotZ(theta_rad) * cam.K.inverse();
}

Pose rotatePoseInPlane(const Pose& pose, double theta_rad) {
  const Eigen::Matrix3d Rz = rotZ(theta_rad);
  return {Rz * pose.R_m2c, Rz * pose.t_m2c};
}

Eigen::Vector2d applyHomography(const Eigen::Matrix3d& H, const Eigen::Vector2d& uv) {
  const Eigen::Vector3d h = H * Eigen::Vector3d(uv.x(), uv.y(), 1.0);
  return {h.x() / h.z(), h.y() / h.z()};
}

std::vector<Pose> Symmetries::transforms(double max_radius, double max_step) const {
  std::vector<Pose> discrete_all{Pose{}};
  discrete_all.insert(discrete_all.end(), discrete.begin(), discrete.end());
  std::vector<Pose> continuous_all{Pose{}};
  for (const auto& c : continuous) {
    const int steps = std::max(1, static_cast<int>(std::ceil(2.0 * kPi * max_radius / max_step)));
    for (int i = 1; i < steps; ++i) {
      const Eigen::Matrix3d R = rotationFromAxisAngle<double>(c.axis, 2.0 * kPi * i / steps);
      continuous_all.push_back({R, c.offset - R * c.offset});
    }
  }
  std::vector<Pose> out;
  out.reserve(discrete_all.size() * continuous_all.size());
  for (const auto& d : discrete_all)
    for (const auto& c : continuous_all) out.push_back(c * d);
  return out;
}

}  // namespace yk6d::geometry
