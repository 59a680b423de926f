#include "yk6d/generator/augment.hpp"

#include <map>
#include <mutex>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>
#include <tuple>

#include "yk6d/geometry/inplane.hpp"
#include "yk6d/geometry/so3.hpp"

namespace yk6d::generator {

void applyHsv(cv::Mat& bgr, double dh, double s_gain, double v_gain) {
  if (dh == 0 && s_gain == 1 && v_gain == 1) return;
  // Lookup tables per channel, as Ultralytics' augment_hsv (OpenCV hue is 0..179).
  cv::Mat hsv;
  cv::cvtColor(bgr, hsv, cv::COLOR_BGR2HSV);
  cv::Mat lut(1, 256, CV_8UC3);
  for (int i = 0; i < 256; ++i) {
    const int h = static_cast<int>(std::lround(i + dh * 180.0)) % 180;
    lut.at<cv::Vec3b>(0, i) = cv::Vec3b(static_cast<uchar>((h + 180) % 180), cv::saturate_cast<uchar>(i * s_gain),
                                        cv::saturate_cast<uchar>(i * v_gain));
  }
  cv::LUT(hsv, lut, hsv);
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
}

void applyBlur(cv::Mat& bgr, double sigma_px) {
  if (sigma_px > 0) cv::GaussianBlur(bgr, bgr, cv::Size(0, 0), sigma_px);
}

namespace {
// Per-pixel Gaussian draws cost more than rendering the frame, so noise comes from a fixed bank twice the
// image size (made once per size and std, from a constant seed), read at a random offset. Positive and
// negative parts are stored apart so that two saturating uint8 ops apply them.
struct NoiseBank {
  cv::Mat pos, neg;  // CV_8UC3
};
const NoiseBank& noiseBank(cv::Size size, double std_0_255) {
  static std::mutex mu;
  static std::map<std::tuple<int, int, double>, NoiseBank> banks;
  std::lock_guard<std::mutex> lock(mu);
  auto key = std::make_tuple(size.width, size.height, std_0_255);
  auto it = banks.find(key);
  if (it != banks.end()) return it->second;
  cv::RNG rng(0x5eed);
  cv::Mat noise(size.height * 2, size.width * 2, CV_32FC3);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, std_0_255);
  NoiseBank b;
  cv::Mat p = cv::max(noise, 0.0), n = cv::max(-noise, 0.0);
  p.convertTo(b.pos, CV_8UC3);
  n.convertTo(b.neg, CV_8UC3);
  return banks.emplace(key, std::move(b)).first->second;
}
}  // namespace

void applyNoise(cv::Mat& bgr, double std_0_255, std::uint64_t seed) {
  if (std_0_255 <= 0) return;
  const NoiseBank& bank = noiseBank(bgr.size(), std_0_255);
  const cv::Rect win(static_cast<int>(seed % static_cast<std::uint64_t>(bgr.cols)),
                     static_cast<int>((seed >> 32) % static_cast<std::uint64_t>(bgr.rows)), bgr.cols, bgr.rows);
  cv::add(bgr, bank.pos(win), bgr);
  cv::subtract(bgr, bank.neg(win), bgr);
}

namespace {

// After the image moved: visibility of l's (moved) keypoints against the moved depth; without depth, occlusion
// flags move with the point and points entering the image count as visible.
void updateKeypointVisibility(const Sample& s, InstanceLabel& l, double visib_tolerance_m) {
  for (auto& kp : l.keypoints) {
    if (!s.depth.empty()) {
      kp.visibility = keypointVisibility(kp.uv, kp.z, s.depth, visib_tolerance_m);
    } else {
      const bool inside = kp.z > 0 && s.camera.inImage(kp.uv);
      kp.visibility = !inside ? KeypointVisibility::Outside
                              : (kp.visibility == KeypointVisibility::Outside ? KeypointVisibility::Visible : kp.visibility);
    }
  }
}

}  // namespace

void rotateInPlane(Sample& s, double theta_rad, double visib_tolerance_m) {
  if (theta_rad == 0) return;
  const Eigen::Matrix3d H = geometry::inPlaneHomography(s.camera, theta_rad);
  cv::Mat Hcv;
  cv::eigen2cv(H, Hcv);
  // warpPerspective maps with the pixel-centre convention of conventions.hpp (OpenCV's own), so H applies as is.
  const cv::Size size = s.rgb.size();
  // Uncovered corners get Ultralytics' grey: reflecting would mirror objects in without labels.
  cv::warpPerspective(s.rgb, s.rgb, Hcv, size, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar::all(114));
  const bool has_depth = !s.depth.empty();  // BOP images may come without depth
  if (has_depth) cv::warpPerspective(s.depth, s.depth, Hcv, size, cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
  for (auto& l : s.instances) {
    cv::warpPerspective(l.mask_visib, l.mask_visib, Hcv, size, cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
    warpSilhouette(l, H, /*area_scale=*/1.0, /*affine=*/false);  // K Rz K^-1 keeps areas (determinant 1)
    l.pose = geometry::rotatePoseInPlane(l.pose, theta_rad);
    for (auto& kp : l.keypoints) kp.uv = geometry::applyHomography(H, kp.uv);  // z is unchanged by R_z
    updateKeypointVisibility(s, l, visib_tolerance_m);
    updateMaskStatistics(l);
    if (has_depth) l.px_count_valid = cv::countNonZero(l.mask & (s.depth > 0));  // none where the grey border came in
  }
}

void zoomImage(Sample& s, double z, const Eigen::Vector2d& centre, double visib_tolerance_m) {
  if (z == 1) return;
  const Eigen::Matrix3d A = geometry::zoomAbout(z, centre);
  cv::Mat A3;
  cv::eigen2cv(A, A3);
  const cv::Mat Acv = A3.rowRange(0, 2);  // the affine rows
  const cv::Size size = s.rgb.size();
  cv::warpAffine(s.rgb, s.rgb, Acv, size, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar::all(114));
  const bool has_depth = !s.depth.empty();
  if (has_depth) cv::warpAffine(s.depth, s.depth, Acv, size, cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
  s.camera.K = A * s.camera.K;
  for (auto& l : s.instances) {
    cv::warpAffine(l.mask_visib, l.mask_visib, Acv, size, cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
    warpSilhouette(l, A, /*area_scale=*/z * z, /*affine=*/true);
    for (auto& kp : l.keypoints) kp.uv = z * (kp.uv - centre) + centre;
    updateKeypointVisibility(s, l, visib_tolerance_m);
    updateMaskStatistics(l);
    if (has_depth) l.px_count_valid = cv::countNonZero(l.mask & (s.depth > 0));  // none where the grey border came in
  }
}

void applyAugment(Sample& s, const AugmentDraw& a, const GeneratorConfig& cfg) {
  zoomImage(s, a.zoom, geometry::pixelAtFraction(a.zoom_centre, s.rgb.cols, s.rgb.rows), cfg.visib_tolerance);
  rotateInPlane(s, a.inplane_theta, cfg.visib_tolerance);
  applyHsv(s.rgb, a.hsv_gain[0], a.hsv_gain[1], a.hsv_gain[2]);
  applyBlur(s.rgb, a.blur_sigma);
  applyNoise(s.rgb, cfg.noise_std, a.noise_seed);
}

void replaceBackground(Sample& s, const cv::Mat& background) {
  CV_Assert(background.size() == s.rgb.size() && background.type() == s.rgb.type());
  cv::Mat keep = cv::Mat::zeros(s.rgb.size(), CV_8U);
  for (const auto& l : s.instances)
    if (!l.mask_visib.empty()) keep |= l.mask_visib;
  cv::Mat out = background.clone();
  s.rgb.copyTo(out, keep);
  s.rgb = out;
}

}  // namespace yk6d::generator
