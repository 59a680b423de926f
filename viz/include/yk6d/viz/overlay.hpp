// Pictures people look at: 3D boxes and keypoints drawn over images, depth and masks made visible.
#pragma once

#include <opencv2/core.hpp>

#include "yk6d/geometry/box.hpp"
#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/pose.hpp"

namespace yk6d::viz {

// Draws the model's 3D box (12 edges, front face brighter) and its 9 keypoints onto a BGR image.
void drawBox3d(cv::Mat& bgr, const geometry::PinholeCamera& cam, const geometry::Pose& pose, const geometry::Box3& box,
               const cv::Scalar& color = {0, 255, 0}, int thickness = 2);
// Draws the model axes (x red, y green, z blue), each `length` metres long, from the model origin.
void drawAxes(cv::Mat& bgr, const geometry::PinholeCamera& cam, const geometry::Pose& pose, double length);
// Depth (metres, 0 = none) as a colour map over [d_min, d_max]; empty pixels black.
cv::Mat colorizeDepth(const cv::Mat& depth_m, double d_min, double d_max);
// Instance ids as distinct colours; 0 black.
cv::Mat colorizeIds(const cv::Mat& ids_u16);

}  // namespace yk6d::viz
