#include "yk6d/geometry/box_depth.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>

namespace yk6d::geometry {

std::vector<Eigen::Vector3d> supportPoints(const std::vector<Eigen::Vector3d>& pts_model, int directions) {
  std::vector<size_t> picked;
  if (pts_model.empty() || directions < 1) return {};
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int k = 0; k < directions; ++k) {
    const double z = 1.0 - 2.0 * (k + 0.5) / directions, r = std::sqrt(std::max(0.0, 1.0 - z * z));
    const Eigen::Vector3d d(r * std::cos(golden * k), r * std::sin(golden * k), z);
    size_t best = 0;
    double best_dot = -std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < pts_model.size(); ++i)
      if (const double s = d.dot(pts_model[i]); s > best_dot) best_dot = s, best = i;
    picked.push_back(best);
  }
  std::sort(picked.begin(), picked.end());
  picked.erase(std::unique(picked.begin(), picked.end()), picked.end());
  std::vector<Eigen::Vector3d> out;
  out.reserve(picked.size());
  for (size_t i : picked) out.push_back(pts_model[i]);
  return out;
}

double BoxDepth::bound() const {
  if (from_width > 0 && from_height > 0) return std::min(from_width, from_height);
  return std::max(from_width, from_height);
}

namespace {

// The projected extent (pixels) along image axis `axis` (0: u, 1: v) of pts_rot + z * ray; -1 if a point is
// not in front of the camera.
double extentAt(const std::vector<Eigen::Vector3d>& pts_rot, const Eigen::Vector3d& ray, double z, int axis, const PinholeCamera& cam) {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const auto& p : pts_rot) {
    const Eigen::Vector3d pt_cam = p + z * ray;
    if (pt_cam.z() <= 1e-6) return -1;
    const double c = cam.project(pt_cam)[axis];
    lo = std::min(lo, c);
    hi = std::max(hi, c);
  }
  return hi - lo;
}

double solve(const std::vector<Eigen::Vector3d>& pts_rot, const Eigen::Vector3d& ray, double target_px, int axis, const PinholeCamera& cam,
             double z0) {
  if (!(target_px > 0) || !(z0 > 0) || pts_rot.empty()) return 0;
  double z = z0;
  for (int it = 0; it < 50; ++it) {
    const double e = extentAt(pts_rot, ray, z, axis, cam);
    if (e < 0) {  // nearer than the model's own depth: step back
      z *= 2;
      continue;
    }
    if (!(e > 1e-9)) return 0;
    const double next = z * e / target_px;
    if (std::abs(next - z) < 1e-7 * z) return next;
    z = next;
  }
  return std::isfinite(z) && z > 0 ? z : 0;
}

}  // namespace

BoxDepth depthFromBoxSize(const Eigen::Matrix3d& R_m2c, const std::vector<Eigen::Vector3d>& pts_model, const Eigen::Vector2d& centre_px,
                          double w_px, double h_px, const PinholeCamera& cam, double z0) {
  std::vector<Eigen::Vector3d> pts_rot;
  pts_rot.reserve(pts_model.size());
  for (const auto& p : pts_model) pts_rot.push_back(R_m2c * p);
  const Eigen::Vector3d ray = cam.K.inverse() * Eigen::Vector3d(centre_px.x(), centre_px.y(), 1.0);  // ray.z() == 1
  return {solve(pts_rot, ray, w_px, 0, cam, z0), solve(pts_rot, ray, h_px, 1, cam, z0)};
}

}  // namespace yk6d::geometry
