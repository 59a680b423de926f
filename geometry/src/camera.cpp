#include "yk6d/geometry/camera.hpp"

#include <algorithm>
#include <cmath>

namespace yk6d::geometry {

PinholeCamera PinholeCamera::fromIntrinsics(double fx, double fy, double cx, double cy, int width,
                                            int height, double skew) {
  PinholeCamera cam;
  cam.K << fx, skew, cx, 0.0, fy, cy, 0.0, 0.0, 1.0;
  cam.width = width;
  cam.height = height;
  return cam;
}

Eigen::Vector2d PinholeCamera::project(const Eigen::Vector3d& pt_cam) const {
  const Eigen::Vector3d h = K * pt_cam;
  return {h.x() / h.z(), h.y() / h.z()};
}

Eigen::Vector3d PinholeCamera::backProject(const Eigen::Vector2d& uv, double depth) const {
  // K^-1 [u v 1]^T scaled so that its z equals depth (K's last row is [0 0 1]).
  const double y = (uv.y() - cy()) / fy();
  const double x = (uv.x() - cx() - K(0, 1) * y) / fx();
  return {x * depth, y * depth, depth};
}

bool PinholeCamera::inImage(const Eigen::Vector2d& uv) const {
  return uv.x() >= -0.5 && uv.x() < width - 0.5 && uv.y() >= -0.5 && uv.y() < height - 0.5;
}

bool PinholeCamera::valid() const {
  return K.allFinite() && fx() > 0.0 && fy() > 0.0 && width > 0 && height > 0 && K(1, 0) == 0.0 &&
         K(2, 0) == 0.0 && K(2, 1) == 0.0 && K(2, 2) == 1.0;
}

PinholeCamera PinholeCamera::resized(int new_width, int new_height) const {
  const double sx = static_cast<double>(new_width) / width;
  const double sy = static_cast<double>(new_height) / height;
  PinholeCamera out = *this;
  out.K(0, 0) = sx * fx();
  out.K(0, 1) = sx * K(0, 1);
  out.K(0, 2) = sx * (cx() + 0.5) - 0.5;
  out.K(1, 1) = sy * fy();
  out.K(1, 2) = sy * (cy() + 0.5) - 0.5;
  out.width = new_width;
  out.height = new_height;
  return out;
}

PinholeCamera PinholeCamera::cropped(int x0, int y0, int crop_width, int crop_height) const {
  PinholeCamera out = *this;
  out.K(0, 2) -= x0;
  out.K(1, 2) -= y0;
  out.width = crop_width;
  out.height = crop_height;
  return out;
}

Eigen::Vector2d resizePixel(const Eigen::Vector2d& uv, int src_width, int src_height, int dst_width,
                            int dst_height) {
  const double sx = static_cast<double>(dst_width) / src_width;
  const double sy = static_cast<double>(dst_height) / src_height;
  return {sx * (uv.x() + 0.5) - 0.5, sy * (uv.y() + 0.5) - 0.5};
}

Letterbox Letterbox::compute(int src_width, int src_height, int dst_width, int dst_height) {
  Letterbox lb;
  lb.src_width = src_width;
  lb.src_height = src_height;
  lb.dst_width = dst_width;
  lb.dst_height = dst_height;
  const double r = std::min(static_cast<double>(dst_width) / src_width,
                            static_cast<double>(dst_height) / src_height);
  lb.resized_width = std::max(1, static_cast<int>(std::lround(src_width * r)));
  lb.resized_height = std::max(1, static_cast<int>(std::lround(src_height * r)));
  // Same split as Ultralytics: round(dw/2 - 0.1) on the left/top, the rest on the right/bottom.
  const double dw = (dst_width - lb.resized_width) / 2.0;
  const double dh = (dst_height - lb.resized_height) / 2.0;
  lb.pad_left = static_cast<int>(std::lround(dw - 0.1));
  lb.pad_top = static_cast<int>(std::lround(dh - 0.1));
  return lb;
}

Letterbox Letterbox::computeRect(int src_width, int src_height, int side, int stride) {
  const Letterbox square = compute(src_width, src_height, side, side);  // the scale and the resized size
  auto up = [stride, side](int n) { return std::min(side, (n + stride - 1) / stride * stride); };
  return square.padded(up(square.resized_width), up(square.resized_height));
}

Letterbox Letterbox::padded(int new_dst_width, int new_dst_height) const {
  Letterbox lb = *this;
  lb.dst_width = std::max(new_dst_width, resized_width);
  lb.dst_height = std::max(new_dst_height, resized_height);
  // Same split as compute().
  lb.pad_left = static_cast<int>(std::lround((lb.dst_width - resized_width) / 2.0 - 0.1));
  lb.pad_top = static_cast<int>(std::lround((lb.dst_height - resized_height) / 2.0 - 0.1));
  return lb;
}

PinholeCamera Letterbox::apply(const PinholeCamera& cam) const {
  PinholeCamera out = cam.resized(resized_width, resized_height);
  out.K(0, 2) += pad_left;
  out.K(1, 2) += pad_top;
  out.width = dst_width;
  out.height = dst_height;
  return out;
}

Eigen::Vector2d Letterbox::forward(const Eigen::Vector2d& uv_src) const {
  const Eigen::Vector2d r = resizePixel(uv_src, src_width, src_height, resized_width, resized_height);
  return {r.x() + pad_left, r.y() + pad_top};
}

Eigen::Vector2d Letterbox::inverse(const Eigen::Vector2d& uv_dst) const {
  const Eigen::Vector2d r(uv_dst.x() - pad_left, uv_dst.y() - pad_top);
  return resizePixel(r, resized_width, resized_height, src_width, src_height);
}

}  // namespace yk6d::geometry
