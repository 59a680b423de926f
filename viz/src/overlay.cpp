#include "yk6d/viz/overlay.hpp"

#include <opencv2/imgproc.hpp>

#include "yk6d/geometry/keypoints.hpp"

namespace yk6d::viz {

namespace {
// Sub-pixel drawing: OpenCV's shift argument takes fixed-point coordinates.
constexpr int kShift = 4;
cv::Point fixedPoint(const Eigen::Vector2d& p) {
  return {static_cast<int>(std::lround(p.x() * (1 << kShift))), static_cast<int>(std::lround(p.y() * (1 << kShift)))};
}
}  // namespace

void drawBox3d(cv::Mat& bgr, const geometry::PinholeCamera& cam, const geometry::Pose& pose, const geometry::Box3& box,
               const cv::Scalar& color, int thickness) {
  const auto kps_model = geometry::modelKeypoints(box);
  const auto kps_cam = geometry::keypointsInCamera(kps_model, pose);
  for (const auto& p : kps_cam)
    if (p.z() <= 1e-6) return;  // behind the camera: nothing sensible to draw
  const auto kps = geometry::projectKeypoints(kps_model, pose, cam);
  const cv::Scalar dim = color * 0.6;
  for (const auto& e : geometry::kBoxEdges) {
    // Edges of the face z = max (corners 4..7) bright, the rest dimmer: shows which way the box faces.
    const bool front = (e[0] & 4) && (e[1] & 4);
    cv::line(bgr, fixedPoint(kps[e[0]]), fixedPoint(kps[e[1]]), front ? color : dim, thickness, cv::LINE_AA, kShift);
  }
  for (int i = 0; i < geometry::kNumKeypoints; ++i)
    cv::circle(bgr, fixedPoint(kps[i]), (i == geometry::kCentreKeypoint ? 4 : 3) << kShift,
               i == geometry::kCentreKeypoint ? cv::Scalar(0, 0, 255) : color, cv::FILLED, cv::LINE_AA, kShift);
}

void drawAxes(cv::Mat& bgr, const geometry::PinholeCamera& cam, const geometry::Pose& pose, double length) {
  const Eigen::Vector3d o = pose.apply(Eigen::Vector3d::Zero());
  if (o.z() <= 1e-6) return;
  const cv::Scalar colors[3] = {{0, 0, 255}, {0, 255, 0}, {255, 0, 0}};
  for (int a = 0; a < 3; ++a) {
    const Eigen::Vector3d tip = pose.apply(Eigen::Vector3d::Unit(a) * length);
    if (tip.z() <= 1e-6) continue;
    cv::line(bgr, fixedPoint(cam.project(o)), fixedPoint(cam.project(tip)), colors[a], 2, cv::LINE_AA, kShift);
  }
}

cv::Mat colorizeDepth(const cv::Mat& depth_m, double d_min, double d_max) {
  cv::Mat scaled;
  depth_m.convertTo(scaled, CV_8U, -255.0 / (d_max - d_min), 255.0 * d_max / (d_max - d_min));  // near = bright
  cv::Mat out;
  cv::applyColorMap(scaled, out, cv::COLORMAP_TURBO);
  out.setTo(cv::Scalar::all(0), depth_m <= 0);
  return out;
}

cv::Mat colorizeIds(const cv::Mat& ids_u16) {
  // 180 well-separated hues (id * 97 mod 180), converted once.
  static const cv::Mat palette = [] {
    cv::Mat hsv(1, 180, CV_8UC3);
    for (int i = 0; i < 180; ++i) hsv.at<cv::Vec3b>(0, i) = cv::Vec3b(static_cast<uchar>(i), 200, 255);
    cv::Mat bgr;
    cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
    return bgr;
  }();
  cv::Mat out(ids_u16.size(), CV_8UC3, cv::Scalar::all(0));
  for (int v = 0; v < ids_u16.rows; ++v)
    for (int u = 0; u < ids_u16.cols; ++u) {
      const unsigned id = ids_u16.at<std::uint16_t>(v, u);
      if (id != 0) out.at<cv::Vec3b>(v, u) = palette.at<cv::Vec3b>(0, static_cast<int>((id * 97u) % 180u));
    }
  return out;
}

}  // namespace yk6d::viz
