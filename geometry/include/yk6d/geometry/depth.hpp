// Translation parameterisation of the paper: centre (o_x, o_y) in pixels plus normalised depth sigma.
//   t_z = d_min + sigma (d_max - d_min),   t = t_z K^-1 [o_x, o_y, 1]^T
#pragma once

#include <Eigen/Core>

#include "yk6d/geometry/camera.hpp"

namespace yk6d::geometry {

struct DepthRange {
  double d_min = 0.0;  // metres
  double d_max = 1.0;  // metres

  bool valid() const { return d_min >= 0.0 && d_max > d_min; }
  double sigma(double t_z) const { return (t_z - d_min) / (d_max - d_min); }
  double depth(double sigma) const { return d_min + sigma * (d_max - d_min); }
};

// t = t_z K^-1 [o_x, o_y, 1]^T: the object origin projects to (o_x, o_y) at depth t_z.
inline Eigen::Vector3d translationFromCentre(const PinholeCamera& cam, const Eigen::Vector2d& centre_px,
                                             double t_z) {
  return cam.backProject(centre_px, t_z);
}

}  // namespace yk6d::geometry
