#include "yk6d/geometry/pose.hpp"

#include "yk6d/geometry/box.hpp"
#include "yk6d/geometry/inplane.hpp"
#include "yk6d/geometry/keypoints.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/geometry/symmetry.hpp"

#include <Eigen/Geometry>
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

Eigen::Matrix3d zoomAbout(double z, const Eigen::Vector2d& centre_px) {
  Eigen::Matrix3d A = Eigen::Matrix3d::Identity();
  A(0, 0) = A(1, 1) = z;
  A.block<2, 1>(0, 2) = (1 - z) * centre_px;
  return A;
}

Eigen::Vector2d pixelAtFraction(const Eigen::Vector2d& fraction, int width, int height) {
  return {fraction.x() * width - 0.5, fraction.y() * height - 0.5};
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

Symmetries Symmetries::merged(const Symmetries& other) const {
  Symmetries s = *this;
  s.discrete.insert(s.discrete.end(), other.discrete.begin(), other.discrete.end());
  s.continuous.insert(s.continuous.end(), other.continuous.begin(), other.continuous.end());
  return s;
}

namespace {

// pose * S(theta) for the turn about a continuous axis closest to R_ref.
Pose closestTurn(const Pose& pose, const ContinuousSymmetry& c, const Eigen::Matrix3d& R_ref) {
  const Eigen::Matrix3d M = R_ref.transpose() * pose.R_m2c;
  Eigen::Matrix3d K;
  K << 0, -c.axis.z(), c.axis.y(), c.axis.z(), 0, -c.axis.x(), -c.axis.y(), c.axis.x(), 0;
  const double A = M.trace() - c.axis.dot(M * c.axis);
  const double B = (M * K).trace();
  const double theta = std::atan2(B, A);
  const Eigen::Matrix3d R = rotationFromAxisAngle<double>(c.axis, theta);
  return pose * Pose{R, c.offset - R * c.offset};
}

}  // namespace

Pose closestEquivalent(const Pose& pose, const Symmetries& sym, const Eigen::Matrix3d& R_ref) {
  if (sym.empty()) return pose;
  std::vector<Pose> candidates;
  if (sym.continuous.size() > 1) {  // e.g. a sphere: no single closed form
    for (const auto& S : sym.transforms(1.0, 2.0 * std::sin(0.5 * degToRad(1.0)))) candidates.push_back(pose * S);
  } else {
    std::vector<Pose> discrete_all{Pose{}};
    discrete_all.insert(discrete_all.end(), sym.discrete.begin(), sym.discrete.end());
    for (const auto& d : discrete_all) {
      const Pose p = pose * d;
      candidates.push_back(sym.continuous.empty() ? p : closestTurn(p, sym.continuous.front(), R_ref));
    }
  }
  size_t best = 0;
  double best_d = 1e300;
  for (size_t i = 0; i < candidates.size(); ++i) {
    const double d = (candidates[i].R_m2c - R_ref).squaredNorm();
    if (d < best_d - 1e-12) {  // ties keep the first: the identity, then the declared order
      best_d = d;
      best = i;
    }
  }
  return candidates[best];
}

Eigen::Matrix3d rayRotation(const Eigen::Vector3d& t_cam) {
  if (!(t_cam.norm() > 0)) return Eigen::Matrix3d::Identity();
  return Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), t_cam.normalized()).toRotationMatrix();
}

Eigen::Matrix3d planarTwin(const Eigen::Matrix3d& R_m2c, const Eigen::Vector3d& t_m2c, int normal_axis) {
  if (!(t_m2c.norm() > 0) || normal_axis < 0 || normal_axis > 2) return R_m2c;
  const Eigen::Vector3d r = t_m2c.normalized();
  Eigen::Matrix3d F = Eigen::Matrix3d::Identity();
  F(normal_axis, normal_axis) = -1.0;
  return (Eigen::Matrix3d::Identity() - 2.0 * r * r.transpose()) * R_m2c * F;
}

Pose canonicalPose(const Pose& pose, const Symmetries& sym) {
  if (sym.empty()) return pose;
  return closestEquivalent(pose, sym, rayRotation(pose.t_m2c));
}

double symmetricRotationError(const Pose& est, const Pose& gt, const Symmetries& sym) {
  const Pose g = closestEquivalent(gt, sym, est.R_m2c);
  return geodesicAngle<double>(est.R_m2c, g.R_m2c);
}

}  // namespace yk6d::geometry
