// Task-aligned assignment (TOOD; Ultralytics' TaskAlignedAssigner): which anchors learn which object.
// For each GT box, the anchors whose centres lie inside it are ranked by  t = score^alpha * IoU^beta  and the
// top k become positives; an anchor claimed by several GTs goes to the one it overlaps most. Class targets are
// the alignment t, normalised per GT so that its best anchor gets that anchor's IoU (or 1: presence_targets).
#pragma once

#include <torch/torch.h>

namespace yk6d::trainer {

struct AssignerOptions {
  int topk = 10;        // positives per GT, at most
  double alpha = 0.5;   // weight of the class score in the alignment
  double beta = 6.0;    // weight of the IoU
  // false (Ultralytics): each GT's best anchor has its IoU as class target, so the score also grades the box;
  // true: it has 1, so the score says "the object is here" however well the box fits (cls_target: one).
  bool presence_targets = false;
  double eps = 1e-9;
};

struct Assignment {
  torch::Tensor target_boxes;   // (B, A, 4) xyxy, same units as gt_boxes
  torch::Tensor target_scores;  // (B, A, nc) soft class targets
  torch::Tensor fg_mask;        // (B, A) bool: positive anchors
  torch::Tensor target_gt_idx;  // (B, A) long: index of the assigned GT in its image
};

// pd_scores (B, A, nc) probabilities; pd_boxes (B, A, 4) xyxy; anchors (A, 2) points; gt_labels (B, M, 1) long;
// gt_boxes (B, M, 4) xyxy; mask_gt (B, M, 1) 1 for real GTs (padding 0). Runs without gradient.
Assignment taskAlignedAssign(const torch::Tensor& pd_scores, const torch::Tensor& pd_boxes, const torch::Tensor& anchors,
                             const torch::Tensor& gt_labels, const torch::Tensor& gt_boxes, const torch::Tensor& mask_gt,
                             const AssignerOptions& opts = {});

// CIoU of matching boxes (..., 4) xyxy (broadcasting).
torch::Tensor ciou(const torch::Tensor& box1, const torch::Tensor& box2, double eps = 1e-7);

}  // namespace yk6d::trainer
