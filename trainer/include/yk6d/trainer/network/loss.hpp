// The Yolo-Key-6D loss: box (CIoU + DFL), class (BCE), rotation (geodesic on the SVD-projected R), depth
// (SmoothL1 on sigma, or BCE on its logit), keypoints (the paper's visibility-weighted L2) and keypoint visibility (BCE).
//   L = B (l_box L_box + l_dfl L_dfl + l_cls L_cls + l_rot L_R + l_depth L_t + l_kp L_kp + l_kobj L_vis)
// (scaled by the batch size B, as Ultralytics does).
#pragma once

#include <torch/torch.h>

#include <array>
#include <functional>
#include <string>

#include "yk6d/trainer/network/assigner.hpp"
#include "yk6d/trainer/network/model.hpp"

namespace yk6d::trainer {

struct LossOptions {
  double box = 7.5;     // CIoU weight
  double cls = 0.5;     // class BCE weight
  // Class loss modulation (GFL's quality focal loss, Li et al. 2020): each anchor's BCE times |target - score|^qfl_beta,
  // so anchors already near their soft target (easy background, well-scored objects) weigh less. 0: plain BCE.
  double qfl_beta = 0.0;
  double dfl = 1.5;     // distribution focal loss weight
  double rot = 1.0;     // geodesic rotation weight (radians)
  // Squared Frobenius distance of the head's raw 3x3 (before the SVD) to the nearest correct rotation. The
  // geodesic loss ignores the raw matrix's scale, and its gradient through the SVD shrinks as 1 / (s_i + s_j)
  // when the scale grows; this term holds the scale near a rotation's (Levinson et al. 2020's direct loss). 0: off.
  double rot_raw = 0.0;
  double depth = 5.0;   // depth (sigma) weight
  bool depth_bce = false;  // depth loss: BCE on the sigma logit (true) or the paper's SmoothL1 on sigma (false)
  double kp = 1.0;      // keypoint weight
  double kobj = 1.0;    // keypoint visibility BCE weight
  bool sym_min = true;  // rotation loss: minimum over the object's symmetry rotations
  bool kp_inside = true;  // keypoints inside the image count (true) or only visible ones (false, the paper's v)
  AssignerOptions assigner;
  // Data-parallel: sums its values over the ranks (distributed.hpp). Set, the normalisers (target-score sum,
  // positives, images) are the global batch's, so the ranks' totals add up to the loss of one rank with the
  // whole batch, and summed gradients are that loss's gradient. Unset: this batch alone.
  std::function<std::vector<double>(std::vector<double>)> reduce;
};

// Ground truth of a batch, padded to M instances per image (mask 0 for padding). Pixels of the network input.
struct Targets {
  torch::Tensor labels;   // (B, M, 1) long class index
  torch::Tensor boxes;    // (B, M, 4) xyxy pixels
  torch::Tensor mask;     // (B, M, 1) float 1 = real
  torch::Tensor R;        // (B, M, 3, 3) R_m2c
  torch::Tensor sigma;    // (B, M, 1) normalised depth
  torch::Tensor kp;       // (B, M, 9, 3) u, v pixels, visibility code (0 outside, 1 occluded, 2 visible)
  torch::Tensor sym;      // (B, M, S, 3, 3) symmetry rotations of the object (identity first, padded by identity)

  Targets to(const torch::Device& device) const {
    return {labels.to(device), boxes.to(device), mask.to(device), R.to(device), sigma.to(device), kp.to(device), sym.to(device)};
  }
};

// Loss parts, each a mean over what it covers (unweighted), for logging.
inline constexpr std::array<const char*, 7> kLossNames = {"box", "cls", "dfl", "rot", "depth", "kp", "kobj"};

struct LossResult {
  torch::Tensor total;               // weighted sum x batch size; backward() on this
  std::array<double, 7> parts{};     // unweighted parts in kLossNames order
  std::int64_t positives = 0;        // positive anchors
  double assign_seconds = 0;         // of which the task-aligned assignment took (bench train)
  double reduce_seconds = 0;         // of which LossOptions::reduce took (data-parallel)
};

LossResult computeLoss(const HeadOutput& out, const Targets& targets, const LossOptions& opts);

// Decoding shared by the loss and inference.
torch::Tensor dflExpectation(const torch::Tensor& box_logits, int reg_max);   // (B, A, 4R) -> (B, A, 4) ltrb
torch::Tensor distToBox(const torch::Tensor& ltrb, const torch::Tensor& anchors);  // -> xyxy (grid units)
// Keypoints (B, A, 27) raw -> (B, A, 9, 3): x, y in grid units, visibility logit.
torch::Tensor decodeKeypoints(const torch::Tensor& kp_raw, const torch::Tensor& anchors);
// Geodesic rotation loss per anchor, minimised over symmetry rotations: R_pred (N,3,3), R_gt (N,3,3), sym (N,S,3,3).
// R_nearest, when given, receives the minimising R_gt S_k (N,3,3), detached.
torch::Tensor rotationLoss(const torch::Tensor& R_pred, const torch::Tensor& R_gt, const torch::Tensor& sym,
                           torch::Tensor* R_nearest = nullptr);
// Per anchor: || m - R_target ||_F^2 with m the head's raw output (N,9) or (N,3,3).
torch::Tensor rawRotationLoss(const torch::Tensor& m, const torch::Tensor& R_target);
// The paper's keypoint loss per anchor: (N_kp / sum v) sum_i v_i |d_i| / s, with s = sqrt(box area) (grid units).
torch::Tensor keypointLoss(const torch::Tensor& pred_xy, const torch::Tensor& gt_xy, const torch::Tensor& v,
                           const torch::Tensor& area);

}  // namespace yk6d::trainer
