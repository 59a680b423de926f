// SO(3) on tensors, task-aligned assignment and the loss (one translation unit: LibTorch headers are slow).
#include "yk6d/trainer/network/loss.hpp"

#include <chrono>
#include <cmath>

#include "yk6d/trainer/network/so3.hpp"

namespace yk6d::trainer {

using torch::indexing::None;
using torch::indexing::Slice;

// ------------------------------------------------------------------------------------------------ SO(3)

namespace {

struct SvdToRotationFn : torch::autograd::Function<SvdToRotationFn> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& m) {
    const auto md = m.to(torch::kDouble);
    auto [U, S, Vh] = torch::linalg_svd(md, /*full_matrices=*/false, c10::nullopt);
    // det(U V^T) < 0: flip the last column of U and the last singular value (then M = U' S' V^T still holds).
    auto d = torch::linalg_det(torch::matmul(U, Vh));
    auto sign = torch::where(d < 0, torch::full_like(d, -1.0), torch::ones_like(d));
    auto flip = torch::ones({m.size(0), 3}, md.options());
    flip.index_put_({Slice(), 2}, sign);
    U = U * flip.unsqueeze(1);
    S = S * flip;
    auto R = torch::matmul(U, Vh);
    ctx->save_for_backward({U, S, Vh});
    return R.to(m.scalar_type());
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx, torch::autograd::variable_list grad) {
    auto saved = ctx->get_saved_variables();
    const auto& U = saved[0];
    const auto& S = saved[1];
    const auto& Vh = saved[2];
    const auto V = Vh.transpose(1, 2);
    const auto G = grad[0].to(torch::kDouble);
    // dR = U Omega V^T with Omega_ij = (X_ij - X_ji) / (s_i + s_j), X = U^T dM V  =>  dL/dM = U (W o (H - H^T)) V^T.
    const auto H = torch::matmul(torch::matmul(U.transpose(1, 2), G), V);
    auto denom = S.unsqueeze(2) + S.unsqueeze(1);
    denom = torch::where(denom.abs() < 1e-6, torch::full_like(denom, 1e-6), denom);
    auto W = 1.0 / denom;
    W = W * (1.0 - torch::eye(3, W.options())).unsqueeze(0);
    const auto gM = torch::matmul(torch::matmul(U, W * (H - H.transpose(1, 2))), Vh);
    return {gM.to(grad[0].scalar_type())};
  }
};

}  // namespace

torch::Tensor svdToRotation(const torch::Tensor& m) {
  const auto m3 = m.reshape({-1, 3, 3});
  if (m3.size(0) == 0) return m3;
  return SvdToRotationFn::apply(m3);
}

torch::Tensor geodesicDistance(const torch::Tensor& R_a, const torch::Tensor& R_b) {
  const auto rel = torch::matmul(R_a.transpose(-2, -1), R_b);
  const auto tr = rel.diagonal(0, -2, -1).sum(-1);
  const auto skew = rel - rel.transpose(-2, -1);
  const auto vx = skew.index({"...", 2, 1});
  const auto vy = skew.index({"...", 0, 2});
  const auto vz = skew.index({"...", 1, 0});
  const auto sin2 = torch::sqrt(vx * vx + vy * vy + vz * vz + 1e-12);  // 2 sin(theta)
  return torch::atan2(sin2, tr - 1.0);                                  // atan2(2 sin, 2 cos)
}

// ------------------------------------------------------------------------------------------------ boxes

torch::Tensor ciou(const torch::Tensor& box1, const torch::Tensor& box2, double eps) {
  const auto b1x1 = box1.select(-1, 0), b1y1 = box1.select(-1, 1), b1x2 = box1.select(-1, 2), b1y2 = box1.select(-1, 3);
  const auto b2x1 = box2.select(-1, 0), b2y1 = box2.select(-1, 1), b2x2 = box2.select(-1, 2), b2y2 = box2.select(-1, 3);
  const auto w1 = b1x2 - b1x1, h1 = b1y2 - b1y1 + eps;
  const auto w2 = b2x2 - b2x1, h2 = b2y2 - b2y1 + eps;
  const auto inter = (torch::minimum(b1x2, b2x2) - torch::maximum(b1x1, b2x1)).clamp_min(0) *
                     (torch::minimum(b1y2, b2y2) - torch::maximum(b1y1, b2y1)).clamp_min(0);
  const auto uni = w1 * h1 + w2 * h2 - inter + eps;
  const auto iou = inter / uni;
  const auto cw = torch::maximum(b1x2, b2x2) - torch::minimum(b1x1, b2x1);
  const auto ch = torch::maximum(b1y2, b2y2) - torch::minimum(b1y1, b2y1);
  const auto c2 = cw * cw + ch * ch + eps;
  const auto rho2 = ((b2x1 + b2x2 - b1x1 - b1x2).pow(2) + (b2y1 + b2y2 - b1y1 - b1y2).pow(2)) / 4;
  const auto v = (4 / (M_PI * M_PI)) * (torch::atan(w2 / h2) - torch::atan(w1 / h1)).pow(2);
  torch::Tensor alpha;
  {
    torch::NoGradGuard ng;
    alpha = v / (v - iou + (1 + eps));
  }
  return iou - (rho2 / c2 + v * alpha);
}

// ------------------------------------------------------------------------------------------------ assigner

Assignment taskAlignedAssign(const torch::Tensor& pd_scores, const torch::Tensor& pd_boxes, const torch::Tensor& anchors,
                             const torch::Tensor& gt_labels, const torch::Tensor& gt_boxes, const torch::Tensor& mask_gt,
                             const AssignerOptions& o) {
  torch::NoGradGuard ng;
  const auto B = pd_scores.size(0), A = pd_scores.size(1), nc = pd_scores.size(2), M = gt_boxes.size(1);
  Assignment r;
  if (M == 0) {
    r.target_boxes = torch::zeros({B, A, 4}, pd_boxes.options());
    r.target_scores = torch::zeros({B, A, nc}, pd_scores.options());
    r.fg_mask = torch::zeros({B, A}, pd_scores.options().dtype(torch::kBool));
    r.target_gt_idx = torch::zeros({B, A}, pd_scores.options().dtype(torch::kLong));
    return r;
  }
  // Anchors inside each GT box: (B, M, A).
  const auto anc = anchors.view({1, 1, A, 2});
  const auto lt = anc - gt_boxes.index({Slice(), Slice(), None, Slice(0, 2)});
  const auto rb = gt_boxes.index({Slice(), Slice(), None, Slice(2, 4)}) - anc;
  const auto mask_in = (std::get<0>(torch::cat({lt, rb}, -1).min(-1)) > o.eps).to(pd_scores.dtype());
  const auto mask = (mask_in * mask_gt) > 0;  // (B, M, A)

  // Alignment metric.
  const auto labels = gt_labels.to(torch::kLong).clamp(0, nc - 1);
  const auto scores = torch::gather(pd_scores.permute({0, 2, 1}), 1, labels.expand({B, M, A}));  // (B, M, A)
  auto overlaps = ciou(gt_boxes.unsqueeze(2), pd_boxes.unsqueeze(1)).clamp_min(0);
  overlaps = torch::where(mask, overlaps, torch::zeros_like(overlaps));
  const auto bbox_scores = torch::where(mask, scores, torch::zeros_like(scores));
  auto align = bbox_scores.pow(o.alpha) * overlaps.pow(o.beta);

  // Top-k anchors per GT.
  const int k = static_cast<int>(std::min<std::int64_t>(o.topk, A));
  auto topk_idx = std::get<1>(align.topk(k, -1, /*largest=*/true));
  topk_idx.masked_fill_(~(mask_gt > 0).expand({B, M, k}), 0);
  auto count = torch::zeros({B, M, A}, pd_scores.options().dtype(torch::kInt));
  count.scatter_add_(-1, topk_idx, torch::ones_like(topk_idx, torch::kInt));
  count.masked_fill_(count > 1, 0);
  auto mask_pos = count.to(pd_scores.dtype()) * mask_in * mask_gt;

  // An anchor claimed by several GTs goes to the one with the highest IoU.
  auto fg = mask_pos.sum(-2);  // (B, A)
  if (fg.max().item<double>() > 1) {
    const auto multi = (fg.unsqueeze(1) > 1).expand({B, M, A});
    const auto max_idx = overlaps.argmax(1);  // (B, A)
    auto is_max = torch::zeros_like(mask_pos);
    is_max.scatter_(1, max_idx.unsqueeze(1), 1.0);
    mask_pos = torch::where(multi, is_max, mask_pos);
    fg = mask_pos.sum(-2);
  }
  const auto gt_idx = mask_pos.argmax(-2);  // (B, A)

  // Targets.
  const auto batch_ind = torch::arange(B, pd_scores.options().dtype(torch::kLong)).unsqueeze(1);
  const auto flat_idx = gt_idx + batch_ind * M;
  const auto t_labels = labels.flatten().index({flat_idx});              // (B, A)
  r.target_boxes = gt_boxes.reshape({-1, 4}).index({flat_idx});          // (B, A, 4)
  auto t_scores = torch::one_hot(t_labels, nc).to(pd_scores.dtype());    // (B, A, nc)
  r.fg_mask = fg > 0;
  t_scores = t_scores * r.fg_mask.unsqueeze(-1).to(t_scores.dtype());

  align = align * mask_pos;
  const auto pos_align = std::get<0>(align.max(-1, /*keepdim=*/true));             // (B, M, 1)
  const auto pos_overlap = o.presence_targets ? torch::ones_like(pos_align)
                                              : std::get<0>((overlaps * mask_pos).max(-1, true));  // (B, M, 1)
  const auto norm = std::get<0>((align * pos_overlap / (pos_align + o.eps)).max(-2)).unsqueeze(-1);  // (B, A, 1)
  r.target_scores = t_scores * norm;
  r.target_gt_idx = gt_idx;
  return r;
}

// ------------------------------------------------------------------------------------------------ loss

torch::Tensor dflExpectation(const torch::Tensor& box_logits, int reg_max) {
  const auto B = box_logits.size(0), A = box_logits.size(1);
  const auto proj = torch::arange(reg_max, box_logits.options());
  return torch::matmul(box_logits.view({B, A, 4, reg_max}).softmax(3), proj);
}

torch::Tensor distToBox(const torch::Tensor& ltrb, const torch::Tensor& anchors) {
  const auto lt = ltrb.index({"...", Slice(0, 2)});
  const auto rb = ltrb.index({"...", Slice(2, 4)});
  return torch::cat({anchors - lt, anchors + rb}, -1);
}

torch::Tensor decodeKeypoints(const torch::Tensor& kp_raw, const torch::Tensor& anchors) {
  const auto B = kp_raw.size(0), A = kp_raw.size(1);
  auto kp = kp_raw.view({B, A, 9, 3});
  const auto xy = kp.index({"...", Slice(0, 2)}) * 2.0 + (anchors.view({1, A, 1, 2}) - 0.5);
  return torch::cat({xy, kp.index({"...", Slice(2, 3)})}, -1);
}

torch::Tensor rotationLoss(const torch::Tensor& R_pred, const torch::Tensor& R_gt, const torch::Tensor& sym,
                           torch::Tensor* R_nearest) {
  // Symmetric poses R_gt S_k (S_k in the model frame) are all correct: take the nearest.
  const auto R_sym = torch::matmul(R_gt.unsqueeze(1), sym);                       // (N, S, 3, 3)
  const auto d = geodesicDistance(R_pred.unsqueeze(1).expand_as(R_sym), R_sym);   // (N, S)
  auto [d_min, k_min] = d.min(1);
  if (R_nearest) {
    const auto idx = k_min.view({-1, 1, 1, 1}).expand({-1, 1, 3, 3});
    *R_nearest = R_sym.gather(1, idx).squeeze(1).detach();                        // (N, 3, 3)
  }
  return d_min;
}

torch::Tensor rawRotationLoss(const torch::Tensor& m, const torch::Tensor& R_target) {
  return (m.reshape({-1, 3, 3}) - R_target).pow(2).sum({-2, -1});
}

torch::Tensor keypointLoss(const torch::Tensor& pred_xy, const torch::Tensor& gt_xy, const torch::Tensor& v,
                           const torch::Tensor& area) {
  const auto diff = pred_xy - gt_xy;                                   // (N, 9, 2)
  const auto dist = torch::sqrt(diff.pow(2).sum(-1) + 1e-9);          // (N, 9)
  const auto scale = torch::sqrt(area + 1e-9).unsqueeze(-1);           // (N, 1)
  const auto nv = v.sum(-1);                                           // (N)
  const auto factor = torch::where(nv > 0, 9.0 / nv.clamp_min(1.0), torch::zeros_like(nv));
  return factor * (v * dist / scale).sum(-1);
}

LossResult computeLoss(const HeadOutput& out, const Targets& t, const LossOptions& o) {
  LossResult res;
  const auto B = out.box.size(0), A = out.box.size(1);
  const int reg_max = static_cast<int>(out.box.size(2) / 4);
  const auto dtype = out.box.dtype();
  const auto pred_ltrb = dflExpectation(out.box, reg_max);
  const auto pred_boxes = distToBox(pred_ltrb, out.anchors.unsqueeze(0));  // grid units
  const auto stride = out.strides;                                          // (A, 1)

  const auto t_assign = std::chrono::steady_clock::now();
  const Assignment as = taskAlignedAssign(out.cls.detach().sigmoid(), (pred_boxes.detach() * stride).to(dtype),
                                          out.anchors * stride, t.labels, t.boxes, t.mask, o.assigner);
  res.assign_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_assign).count();
  const auto fg = as.fg_mask;
  const std::int64_t npos = fg.sum().item<std::int64_t>();
  res.positives = npos;
  // Normalisers: this batch's, or the global batch's across data-parallel ranks (one small all-reduce, made on
  // every rank, also those without a positive).
  torch::Tensor tss = as.target_scores.sum().clamp_min(1.0);
  double n_pos = static_cast<double>(npos), n_images = static_cast<double>(B);
  if (o.reduce) {
    const auto t_reduce = std::chrono::steady_clock::now();
    const std::vector<double> g = o.reduce({as.target_scores.sum().item<double>(), n_pos, n_images});
    res.reduce_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_reduce).count();
    tss = torch::full({}, std::max(1.0, g[0]), out.cls.options());
    n_pos = g[1];
    n_images = g[2];
  }
  // The mean over this rank's positives, or its share of the mean over every rank's.
  auto meanOverPositives = [&](const torch::Tensor& per_element, double per_positive) {
    return o.reduce ? per_element.sum() / (n_pos * per_positive) : per_element.mean();
  };
  torch::Tensor bce_cls = torch::binary_cross_entropy_with_logits(out.cls, as.target_scores, {}, {}, at::Reduction::None);
  if (o.qfl_beta > 0) bce_cls = bce_cls * (as.target_scores - out.cls.sigmoid()).abs().pow(o.qfl_beta);
  const auto l_cls = bce_cls.sum() / tss;
  torch::Tensor l_box = torch::zeros({}, out.box.options()), l_dfl = l_box, l_rot = l_box, l_depth = l_box, l_kp = l_box,
                l_kobj = l_box, l_rot_raw = l_box;
  if (npos > 0) {
    // Box: CIoU and DFL, weighted by the soft class targets.
    const auto weight = as.target_scores.sum(-1).index({fg}).unsqueeze(-1);          // (N, 1)
    const auto stride_b = stride.unsqueeze(0).expand({B, A, 1}).index({fg});          // (N, 1)
    const auto anchors_b = out.anchors.unsqueeze(0).expand({B, A, 2}).index({fg});    // (N, 2)
    const auto tbox = as.target_boxes.index({fg}) / stride_b;                          // grid units
    const auto iou = ciou(pred_boxes.index({fg}), tbox);
    l_box = ((1.0 - iou).unsqueeze(-1) * weight).sum() / tss;
    const auto target_ltrb = torch::cat({anchors_b - tbox.index({Slice(), Slice(0, 2)}), tbox.index({Slice(), Slice(2, 4)}) - anchors_b}, -1)
                                 .clamp(0, reg_max - 1 - 0.01);
    const auto logits = out.box.index({fg}).view({-1, reg_max});
    const auto tl = target_ltrb.reshape({-1}).to(torch::kLong);
    const auto wl = (tl + 1).to(dtype) - target_ltrb.reshape({-1});
    const auto wr = 1.0 - wl;
    const auto ce_l = torch::nn::functional::cross_entropy(logits, tl, torch::nn::functional::CrossEntropyFuncOptions().reduction(torch::kNone));
    const auto ce_r = torch::nn::functional::cross_entropy(logits, tl + 1, torch::nn::functional::CrossEntropyFuncOptions().reduction(torch::kNone));
    const auto dfl = (ce_l * wl + ce_r * wr).view({-1, 4}).mean(-1, true);
    l_dfl = (dfl * weight).sum() / tss;

    // Pose parts: per positive anchor, against its assigned GT.
    const auto batch_idx = torch::arange(B, out.box.options().dtype(torch::kLong)).unsqueeze(1).expand({B, A}).index({fg});
    const auto gt_idx = as.target_gt_idx.index({fg});
    const auto R_gt = t.R.index({batch_idx, gt_idx});                     // (N, 3, 3)
    const auto m_rot = out.rot.index({fg});                                // (N, 9) the head's raw matrix
    const auto R_pred = svdToRotation(m_rot);
    torch::Tensor R_target = R_gt;                                         // the nearest correct rotation
    if (o.sym_min) {
      l_rot = meanOverPositives(rotationLoss(R_pred, R_gt, t.sym.index({batch_idx, gt_idx}), &R_target), 1);
    } else {
      l_rot = meanOverPositives(geodesicDistance(R_pred, R_gt), 1);
    }
    if (o.rot_raw > 0) l_rot_raw = meanOverPositives(rawRotationLoss(m_rot, R_target.to(m_rot.scalar_type())), 1);
    const auto sigma_gt = t.sigma.index({batch_idx, gt_idx});
    if (o.depth_bce) {
      // BCE on the logit against the soft target, less the target's own entropy (0 at a perfect fit). Its
      // gradient on the logit is sigma_pred - sigma_gt over the whole range, where SmoothL1 after the sigmoid
      // scales it by sigma (1 - sigma) and so barely moves objects near d_min and d_max.
      const auto y = sigma_gt.clamp(0.0, 1.0);
      const auto entropy = -(torch::xlogy(y, y) + torch::xlogy(1.0 - y, 1.0 - y));
      const auto per = torch::binary_cross_entropy_with_logits(out.depth.index({fg}), y, {}, {}, at::Reduction::None) - entropy;
      l_depth = meanOverPositives(per, 1);
    } else {
      const auto sigma_pred = torch::sigmoid(out.depth.index({fg}));
      // The reductions' own Mean on one process: the same floats as before data-parallel training existed.
      l_depth = o.reduce ? meanOverPositives(torch::smooth_l1_loss(sigma_pred, sigma_gt, at::Reduction::None, /*beta=*/1.0), 1)
                         : torch::smooth_l1_loss(sigma_pred, sigma_gt, at::Reduction::Mean, /*beta=*/1.0);
    }
    if (out.kp.defined()) {
      const auto kp_pred = decodeKeypoints(out.kp, out.anchors).index({fg});  // (N, 9, 3) grid units
      const auto kp_gt = t.kp.index({batch_idx, gt_idx});                     // (N, 9, 3) pixels
      const auto gt_xy = kp_gt.index({"...", Slice(0, 2)}) / stride_b.unsqueeze(-1);
      const auto vis = kp_gt.index({"...", 2});
      const auto v = (o.kp_inside ? vis >= 1 : vis >= 2).to(dtype);
      const auto wh = tbox.index({Slice(), Slice(2, 4)}) - tbox.index({Slice(), Slice(0, 2)});
      const auto area = wh.prod(-1);
      l_kp = meanOverPositives(keypointLoss(kp_pred.index({"...", Slice(0, 2)}), gt_xy, v, area), 1);
      l_kobj = o.reduce ? meanOverPositives(torch::binary_cross_entropy_with_logits(kp_pred.index({"...", 2}), (vis >= 2).to(dtype), {}, {},
                                                                                    at::Reduction::None), 9)
                        : torch::binary_cross_entropy_with_logits(kp_pred.index({"...", 2}), (vis >= 2).to(dtype));
    }
  }
  const std::array<torch::Tensor, 7> parts = {l_box, l_cls, l_dfl, l_rot, l_depth, l_kp, l_kobj};
  const std::array<double, 7> w = {o.box, o.cls, o.dfl, o.rot, o.depth, o.kp, o.kobj};
  torch::Tensor total = torch::zeros({}, out.box.options());
  for (size_t i = 0; i < parts.size(); ++i) {
    total = total + w[i] * parts[i];
    res.parts[i] = parts[i].item<double>();
  }
  // Not a logged part: train/rot stays the geodesic error, comparable across runs with and without it.
  if (o.rot_raw > 0) total = total + o.rot_raw * l_rot_raw;
  res.total = total * n_images;
  return res;
}

}  // namespace yk6d::trainer
