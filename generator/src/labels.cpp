#include "yk6d/generator/labels.hpp"

#include <cmath>
#include <opencv2/imgproc.hpp>

namespace yk6d::generator {

BoxXywh maskBox(const cv::Mat& mask) {
  const cv::Rect r = cv::boundingRect(mask);
  if (r.width <= 0 || r.height <= 0) return {};
  // bop_toolkit's calc_2d_bbox: width = x_max - x_min over the pixels (one less than the pixel count).
  return {r.x, r.y, r.width - 1, r.height - 1};
}

KeypointVisibility keypointVisibility(const Eigen::Vector2d& uv, double z, const cv::Mat& depth_m, double tolerance_m) {
  // floor(x + 0.5): the pixel whose square [u - 0.5, u + 0.5) holds the point (conventions.hpp).
  const int u = static_cast<int>(std::floor(uv.x() + 0.5)), v = static_cast<int>(std::floor(uv.y() + 0.5));
  if (z <= 0 || u < 0 || v < 0 || u >= depth_m.cols || v >= depth_m.rows) return KeypointVisibility::Outside;
  const float d = depth_m.at<float>(v, u);
  // Nothing rendered there, or the surface is not nearer than the point by more than the tolerance.
  return (d > 0 && d < z - tolerance_m) ? KeypointVisibility::Occluded : KeypointVisibility::Visible;
}

void updateMaskStatistics(InstanceLabel& l) {
  l.bbox_obj = maskBox(l.mask);
  l.bbox_visib = maskBox(l.mask_visib);
  l.px_count_all = cv::countNonZero(l.mask);
  l.px_count_valid = l.px_count_all;  // synthetic depth is valid wherever the object is
  l.px_count_visib = cv::countNonZero(l.mask_visib);
  l.visib_fract = l.px_count_all > 0 ? static_cast<double>(l.px_count_visib) / l.px_count_all : 0.0;
}

}  // namespace yk6d::generator
