// Camera exactness: the clip-space projection derived from OpenCV's K.
//
// OpenCV puts the centre of pixel (0, 0) at (0, 0); Vulkan samples pixel (i, j) at framebuffer coordinate
// (i + 0.5, j + 0.5), with x right and y down, same as OpenCV. So a model point whose analytic projection is
// u = fx X/Z + s Y/Z + cx must land at framebuffer x_fb = u + 0.5, i.e.
//   x_ndc = 2 (u + 0.5) / W - 1,  y_ndc = 2 (v + 0.5) / H - 1  (Vulkan NDC y points down: no flip),
// and with w_clip = Z:
//   x_clip = (2 fx / W) X + (2 s / W) Y + ((2 cx + 1) / W - 1) Z
//   y_clip = (2 fy / H) Y + ((2 cy + 1) / H - 1) Z
//   z_clip = f / (f - n) (Z - n)      -> depth buffer 0 at the near plane, 1 at the far plane
// The point then covers exactly the pixel whose centre is (u, v). Metric depth is not read from the depth
// buffer: the fragment shader writes the interpolated camera-frame Z, which is exact for planar triangles.
#pragma once

#include <Eigen/Core>

#include "yk6d/geometry/camera.hpp"

namespace yk6d::renderer {

// Camera frame (OpenCV axes, metres) -> Vulkan clip space.
Eigen::Matrix4d projectionFromK(const geometry::PinholeCamera& cam, double near_m, double far_m);

// Inverse of the viewport transform: clip-space point -> OpenCV pixel coordinate (for tests and docs).
Eigen::Vector2d clipToPixel(const Eigen::Vector4d& clip, int width, int height);

}  // namespace yk6d::renderer
