#include "yk6d/generator/labels.hpp"

#include <algorithm>
#include <cmath>
#include <utility>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>

namespace yk6d::generator {

Sample deepCopy(const Sample& s) {
  Sample c = s;
  c.rgb = s.rgb.clone();
  c.depth = s.depth.clone();
  for (auto& l : c.instances) {
    l.mask = l.mask.clone();
    l.mask_visib = l.mask_visib.clone();
    l.mask_canvas = l.mask_canvas.clone();
  }
  return c;
}

BoxXywh maskBox(const cv::Mat& mask) {
  const cv::Rect r = cv::boundingRect(mask);
  if (r.width <= 0 || r.height <= 0) return {};
  // bop_toolkit's calc_2d_bbox: width = x_max - x_min over the pixels (one less than the pixel count).
  return {r.x, r.y, r.width - 1, r.height - 1};
}

namespace {

// Smallest box holding both (an empty one adds nothing).
BoxXywh boxUnion(const BoxXywh& a, const BoxXywh& b) {
  if (a.empty()) return b;
  if (b.empty()) return a;
  const int x0 = std::min(a.x, b.x), y0 = std::min(a.y, b.y);
  return {x0, y0, std::max(a.x + a.w, b.x + b.w) - x0, std::max(a.y + a.h, b.y + b.h) - y0};
}

}  // namespace

KeypointVisibility keypointVisibility(const Eigen::Vector2d& uv, double z, const cv::Mat& depth_m, double tolerance_m) {
  // floor(x + 0.5): the pixel whose square [u - 0.5, u + 0.5) holds the point (conventions.hpp).
  const int u = static_cast<int>(std::floor(uv.x() + 0.5)), v = static_cast<int>(std::floor(uv.y() + 0.5));
  if (z <= 0 || u < 0 || v < 0 || u >= depth_m.cols || v >= depth_m.rows) return KeypointVisibility::Outside;
  const float d = depth_m.at<float>(v, u);
  // Nothing rendered there, or the surface is not nearer than the point by more than the tolerance.
  return (d > 0 && d < z - tolerance_m) ? KeypointVisibility::Occluded : KeypointVisibility::Visible;
}

bool touchesBorder(const cv::Mat& mask) {
  const cv::Rect r = cv::boundingRect(mask);
  return r.width > 0 && (r.x == 0 || r.y == 0 || r.x + r.width == mask.cols || r.y + r.height == mask.rows);
}

void updateMaskStatistics(InstanceLabel& l) {
  const int px_in = cv::countNonZero(l.mask);
  if (!l.mask_canvas.empty()) {  // the whole silhouette: the image is the canvas's middle
    const int W = l.mask.cols, H = l.mask.rows;
    BoxXywh box = maskBox(l.mask_canvas);
    box.x -= W, box.y -= H;
    l.truncation = {cv::countNonZero(l.mask_canvas) - cv::countNonZero(l.mask_canvas(cv::Rect(W, H, W, H))), box};
  }
  l.truncation.px_outside = std::max(0, l.truncation.px_outside);
  l.truncation.bbox_full = l.truncation.px_outside > 0 ? boxUnion(l.truncation.bbox_full, maskBox(l.mask)) : maskBox(l.mask);
  l.bbox_visib = maskBox(l.mask_visib);
  l.px_count_all = px_in + l.truncation.px_outside;
  l.px_count_valid = px_in;  // synthetic depth is valid wherever the object is
  l.px_count_visib = cv::countNonZero(l.mask_visib);
  // bop_toolkit gives no box to an instance with nothing visible.
  l.bbox_obj = l.px_count_visib > 0 ? l.truncation.bbox_full : BoxXywh{};
  l.visib_fract = l.px_count_all > 0 ? static_cast<double>(l.px_count_visib) / l.px_count_all : 0.0;
}

namespace {

// warpAffine or warpPerspective (as the image's own warp), nearest neighbour, zeros coming in.
cv::Mat warpMask(const cv::Mat& src, const Eigen::Matrix3d& H, cv::Size size, bool affine) {
  cv::Mat Hcv;
  cv::eigen2cv(H, Hcv);
  cv::Mat dst;
  if (affine)
    cv::warpAffine(src, dst, Hcv.rowRange(0, 2), size, cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
  else
    cv::warpPerspective(src, dst, Hcv, size, cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
  return dst;
}

// The box's continuous corners through H, and the box of the pixels whose centres the mapped box holds.
BoxXywh mapBox(const BoxXywh& box, const Eigen::Matrix3d& H, bool& leaves, int width, int height) {
  const Eigen::Vector4d e = box.edges();
  double u0 = 1e30, v0 = 1e30, u1 = -1e30, v1 = -1e30;
  for (const auto& [x, y] : {std::pair{e[0], e[1]}, {e[2], e[1]}, {e[0], e[3]}, {e[2], e[3]}}) {
    const Eigen::Vector3d p = H * Eigen::Vector3d(x, y, 1.0);
    u0 = std::min(u0, p.x() / p.z()), v0 = std::min(v0, p.y() / p.z());
    u1 = std::max(u1, p.x() / p.z()), v1 = std::max(v1, p.y() / p.z());
  }
  leaves = u0 < -0.5 || v0 < -0.5 || u1 > width - 0.5 || v1 > height - 0.5;
  const int x0 = static_cast<int>(std::ceil(u0)), y0 = static_cast<int>(std::ceil(v0));
  return {x0, y0, static_cast<int>(std::floor(u1)) - x0, static_cast<int>(std::floor(v1)) - y0};
}

}  // namespace

void warpSilhouette(InstanceLabel& l, const Eigen::Matrix3d& H, double area_scale, bool affine) {
  const int W = l.mask.cols, Ht = l.mask.rows;
  const cv::Rect middle(W, Ht, W, Ht);
  bool leaves = false;
  const BoxXywh in_box = maskBox(l.mask);
  if (l.mask_canvas.empty() && l.truncation.px_outside <= 0 && !in_box.empty()) mapBox(in_box, H, leaves, W, Ht);
  if (!l.mask_canvas.empty() || leaves) {
    cv::Mat src = l.mask_canvas;
    if (src.empty()) {  // the whole silhouette is in the image: put it on a canvas before the warp moves it out
      src = cv::Mat::zeros(3 * Ht, 3 * W, CV_8U);
      l.mask.copyTo(src(middle));
    }
    Eigen::Matrix3d T = Eigen::Matrix3d::Identity();  // image pixel -> canvas pixel
    T(0, 2) = W, T(1, 2) = Ht;
    cv::Mat canvas = warpMask(src, T * H * T.inverse(), src.size(), affine);
    // Visible pixels belong to the silhouette, whatever the rounding of two warps of different sizes.
    cv::Mat inner = canvas(middle);
    if (!l.mask_visib.empty()) cv::bitwise_or(inner, l.mask_visib, inner);
    l.mask = inner.clone();
    l.mask_canvas = cv::countNonZero(canvas) > cv::countNonZero(l.mask) ? canvas : cv::Mat();
    l.truncation = {};  // updateMaskStatistics counts it on the canvas
    return;
  }
  const double area = l.px_count_all * area_scale;  // the whole silhouette's, after the map
  const BoxXywh full = l.truncation.bbox_full;
  const bool truncated = l.truncation.px_outside > 0;
  l.mask = warpMask(l.mask, H, l.mask.size(), affine);
  l.truncation = {};
  if (!truncated) return;
  // A BOP image's truncation, known only as counts and a box: estimated.
  l.truncation.px_outside = std::max(0, static_cast<int>(std::lround(area)) - cv::countNonZero(l.mask));
  l.truncation.bbox_full = mapBox(full, H, leaves, W, Ht);
}

}  // namespace yk6d::generator
