// The 9 pose keypoints: 8 corners of the model's 3D box + the model origin (conventions.hpp fixes the order).
#pragma once

#include <Eigen/Core>
#include <array>

#include "yk6d/geometry/box.hpp"
#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/conventions.hpp"
#include "yk6d/geometry/pose.hpp"

namespace yk6d::geometry {

using Keypoints3 = std::array<Eigen::Vector3d, kNumKeypoints>;  // model frame, metres
using Keypoints2 = std::array<Eigen::Vector2d, kNumKeypoints>;  // pixels

// Edges of the 3D box as pairs of corner indices (for drawing overlays).
inline constexpr std::array<std::array<int, 2>, 12> kBoxEdges = {{
    {0, 1}, {2, 3}, {4, 5}, {6, 7},  // along x
    {0, 2}, {1, 3}, {4, 6}, {5, 7},  // along y
    {0, 4}, {1, 5}, {2, 6}, {3, 7},  // along z
}};

Keypoints3 modelKeypoints(const Box3& box_model);
Keypoints3 keypointsInCamera(const Keypoints3& kps_model, const Pose& pose);
Keypoints2 projectKeypoints(const Keypoints3& kps_model, const Pose& pose, const PinholeCamera& cam);

}  // namespace yk6d::geometry
