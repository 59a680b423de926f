// Axis-aligned 3D box of a model in its own frame (metres).
#pragma once

#include <Eigen/Core>
#include <array>
#include <vector>

#include "yk6d/geometry/conventions.hpp"

namespace yk6d::geometry {

struct Box3 {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Zero();

  static Box3 fromPoints(const std::vector<Eigen::Vector3d>& pts);
  Eigen::Vector3d size() const { return max - min; }
  Eigen::Vector3d centre() const { return 0.5 * (min + max); }
  // Corner i: x = max if (i & 1), y = max if (i & 2), z = max if (i & 4); else min (conventions.hpp).
  Eigen::Vector3d corner(int i) const;
  std::array<Eigen::Vector3d, kNumCorners> corners() const;
};

// A flat object's box: its side under this share of the largest makes it thin (planarTwin applies).
inline constexpr double kThinBoxRatio = 0.1;
// The box's thin axis (0 x, 1 y, 2 z), or -1 when no side is under kThinBoxRatio of the largest.
inline int thinBoxAxis(const Box3& box) {
  const Eigen::Vector3d extent = box.max - box.min;
  int axis = 0;
  const double smallest = extent.minCoeff(&axis);
  return smallest < kThinBoxRatio * extent.maxCoeff() ? axis : -1;
}

}  // namespace yk6d::geometry
