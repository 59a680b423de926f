#include "yk6d/renderer/projection.hpp"

namespace yk6d::renderer {

Eigen::Matrix4d projectionFromK(const geometry::PinholeCamera& cam, double near_m, double far_m) {
  const double W = cam.width, H = cam.height;
  const Eigen::Matrix3d& K = cam.K;
  Eigen::Matrix4d P = Eigen::Matrix4d::Zero();
  // Derivation in projection.hpp: x_fb = u + 0.5 (pixel centres), NDC = 2 x_fb / W - 1, w_clip = Z.
  P(0, 0) = 2.0 * K(0, 0) / W;
  P(0, 1) = 2.0 * K(0, 1) / W;
  P(0, 2) = (2.0 * K(0, 2) + 1.0) / W - 1.0;
  P(1, 1) = 2.0 * K(1, 1) / H;
  P(1, 2) = (2.0 * K(1, 2) + 1.0) / H - 1.0;
  P(2, 2) = far_m / (far_m - near_m);
  P(2, 3) = -far_m * near_m / (far_m - near_m);
  P(3, 2) = 1.0;
  return P;
}

Eigen::Vector2d clipToPixel(const Eigen::Vector4d& clip, int width, int height) {
  const double x_ndc = clip.x() / clip.w(), y_ndc = clip.y() / clip.w();
  const double x_fb = (x_ndc + 1.0) * 0.5 * width, y_fb = (y_ndc + 1.0) * 0.5 * height;
  return {x_fb - 0.5, y_fb - 0.5};
}

}  // namespace yk6d::renderer
