// SO(3) helpers: the SVD projection used by the rotation head, geodesic distance, axis rotations.
#pragma once

#include <Eigen/Dense>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

namespace yk6d::geometry {

template <typename S>
using Mat3 = Eigen::Matrix<S, 3, 3>;
template <typename S>
using Vec3 = Eigen::Matrix<S, 3, 1>;
template <typename S>
using Vec2 = Eigen::Matrix<S, 2, 1>;

// Nearest rotation to M in the Frobenius norm (orthogonal Procrustes, special-orthogonal variant):
// M = U S V^T  ->  R = U diag(1, 1, det(U V^T)) V^T. The sign fix keeps det(R) = +1 even when M is a
// reflection; it flips the axis of the smallest singular value, which is the Frobenius-optimal choice.
template <typename S>
Mat3<S> makeRotationMatrix(const Mat3<S>& M) {
  Eigen::JacobiSVD<Mat3<S>> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Mat3<S>& U = svd.matrixU();
  const Mat3<S>& V = svd.matrixV();
  const S d = (U * V.transpose()).determinant() < S(0) ? S(-1) : S(1);
  Vec3<S> diag(S(1), S(1), d);
  return U * diag.asDiagonal() * V.transpose();
}

// Angle (radians, in [0, pi]) of the relative rotation Ra^T Rb. Uses atan2 of the skew and trace parts,
// which stays accurate near 0 and pi where acos((tr - 1) / 2) loses precision.
template <typename S>
S geodesicAngle(const Mat3<S>& Ra, const Mat3<S>& Rb) {
  const Mat3<S> Rd = Ra.transpose() * Rb;
  const Vec3<S> w(Rd(2, 1) - Rd(1, 2), Rd(0, 2) - Rd(2, 0), Rd(1, 0) - Rd(0, 1));
  const S sin2 = w.norm();            // 2 sin(theta)
  const S cos2 = Rd.trace() - S(1);   // 2 cos(theta)
  return std::atan2(sin2, cos2);
}

// Rotation by theta (radians) about the camera's z (principal) axis.
template <typename S>
Mat3<S> rotZ(S theta) {
  const S c = std::cos(theta), s = std::sin(theta);
  Mat3<S> R;
  R << c, -s, S(0), s, c, S(0), S(0), S(0), S(1);
  return R;
}

// Rotation from axis-angle (axis need not be unit; zero axis gives identity).
template <typename S>
Mat3<S> rotationFromAxisAngle(const Vec3<S>& axis, S angle) {
  const S n = axis.norm();
  if (n == S(0)) return Mat3<S>::Identity();
  const Vec3<S> k = axis / n;
  Mat3<S> Kx;
  Kx << S(0), -k.z(), k.y(), k.z(), S(0), -k.x(), -k.y(), k.x(), S(0);
  return Mat3<S>::Identity() + std::sin(angle) * Kx + (S(1) - std::cos(angle)) * Kx * Kx;
}

inline constexpr double kPi = 3.14159265358979323846;
inline double degToRad(double deg) { return deg * kPi / 180.0; }
inline double radToDeg(double rad) { return rad * 180.0 / kPi; }

}  // namespace yk6d::geometry
