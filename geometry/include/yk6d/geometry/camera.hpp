// Pinhole camera with OpenCV intrinsics, and how K changes when the image is resized, cropped or letterboxed.
// Pixel centres sit at integer coordinates (see conventions.hpp), so a resize by s maps a continuous
// coordinate u to s (u + 0.5) - 0.5, not s u: that half-pixel term is what keeps labels sub-pixel exact.
#pragma once

#include <Eigen/Dense>
#include <vector>

namespace yk6d::geometry {

struct PinholeCamera {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();  // [fx s cx; 0 fy cy; 0 0 1], pixels
  int width = 0;                                     // pixels
  int height = 0;                                    // pixels

  static PinholeCamera fromIntrinsics(double fx, double fy, double cx, double cy, int width, int height,
                                      double skew = 0.0);

  double fx() const { return K(0, 0); }
  double fy() const { return K(1, 1); }
  double cx() const { return K(0, 2); }
  double cy() const { return K(1, 2); }

  // Camera-frame point (metres, Z > 0) -> pixel (u, v).
  Eigen::Vector2d project(const Eigen::Vector3d& pt_cam) const;
  // Pixel (u, v) and depth Z (metres along the optical axis) -> camera-frame point.
  Eigen::Vector3d backProject(const Eigen::Vector2d& uv, double depth) const;
  // True when the continuous coordinate lies on the image: -0.5 <= u < width - 0.5, likewise v.
  bool inImage(const Eigen::Vector2d& uv) const;
  bool valid() const;  // finite, fx, fy > 0, size > 0

  // K for the image resized to (new_width, new_height), as cv::resize maps pixel centres.
  PinholeCamera resized(int new_width, int new_height) const;
  // K for the sub-image whose top-left pixel is (x0, y0) in this image.
  PinholeCamera cropped(int x0, int y0, int crop_width, int crop_height) const;
};

// Ultralytics-style letterbox: uniform scale r = min(W'/W, H'/H), resize to round(W r) x round(H r),
// then pad left/top (and right/bottom) to the target size.
struct Letterbox {
  int src_width = 0, src_height = 0;
  int dst_width = 0, dst_height = 0;
  int resized_width = 0, resized_height = 0;  // image size after the resize, before padding
  int pad_left = 0, pad_top = 0;              // pixels added on the left / top

  static Letterbox compute(int src_width, int src_height, int dst_width, int dst_height);
  // Ultralytics' "auto" letterbox for inference: the scale of compute(W, H, side, side), but each side padded
  // only up to a multiple of `stride` (640 x 480 stays 640 x 480 at side 640), so no compute is spent on bands.
  static Letterbox computeRect(int src_width, int src_height, int side, int stride);
  // The same resize, centred in a canvas of at least the resized size (a batch of mixed sizes shares one).
  Letterbox padded(int new_dst_width, int new_dst_height) const;
  PinholeCamera apply(const PinholeCamera& cam) const;  // K in the letterboxed image
  Eigen::Vector2d forward(const Eigen::Vector2d& uv_src) const;  // source pixel -> letterboxed pixel
  Eigen::Vector2d inverse(const Eigen::Vector2d& uv_dst) const;  // letterboxed pixel -> source pixel
};

// Maps a continuous pixel coordinate through a resize from src to dst size (per axis).
Eigen::Vector2d resizePixel(const Eigen::Vector2d& uv, int src_width, int src_height, int dst_width,
                            int dst_height);

}  // namespace yk6d::geometry
