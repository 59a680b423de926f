// The paper's augmentations, applied to a labelled sample so that its labels stay exact.
#pragma once

#include <cstdint>

#include <opencv2/core.hpp>

#include "yk6d/generator/config.hpp"
#include "yk6d/generator/labels.hpp"
#include "yk6d/generator/scene.hpp"

namespace yk6d::generator {

// Ultralytics-style HSV jitter: hue shifted by dh (fraction of the circle), saturation and value scaled.
void applyHsv(cv::Mat& bgr, double dh, double s_gain, double v_gain);
void applyBlur(cv::Mat& bgr, double sigma_px);
void applyNoise(cv::Mat& bgr, double std_0_255, std::uint64_t seed);

// In-plane rotation by theta about the optical axis (paper, eq. homo): the image, depth and masks move by
// H = K R_z(theta) K^-1 (depth values are unchanged, since R_z keeps every z), poses become (R_z R, R_z t),
// keypoints move by H, and their visibility and the mask statistics are recomputed. K is unchanged. For BOP
// images: a rendered scene turns its objects and lights instead (SceneSampler::sample), which is exact.
void rotateInPlane(Sample& s, double theta_rad, double visib_tolerance_m);

// Zoom (a valid 6D augmentation beyond the paper): the image, depth and masks scale by `z` about `centre`
// (pixels), uv' = z (uv - centre) + centre, so K becomes A K with A = [z 0 (1-z)c_x; 0 z (1-z)c_y; 0 0 1].
// Poses are unchanged (the same scene seen through another camera), keypoints move by A, visibility and mask
// statistics are recomputed. Uncovered borders are grey (114), depth 0. For BOP images; the generator renders
// through A K instead (SceneSampler), which is exact.
void zoomImage(Sample& s, double z, const Eigen::Vector2d& centre, double visib_tolerance_m);

// All of the above in the paper's order: geometry first (labels follow), then photometric (labels unaffected).
// Noise strength and the visibility tolerance come from cfg.
void applyAugment(Sample& s, const AugmentDraw& a, const GeneratorConfig& cfg);

// Background replacement (paper, Fig. bg): pixels outside the union of the instances' visible masks take
// `background` (BGR, the image's size). Labels, masks and object pixels are unchanged.
void replaceBackground(Sample& s, const cv::Mat& background);

}  // namespace yk6d::generator
