// Flat parameters: the tensors of one group (parameters with or without weight decay, or buffers) and their
// gradients as views into one contiguous buffer each, so that the optimiser, the EMA, the gradient-norm clip and
// the zeroing cost a handful of vectorised operations per step instead of one per tensor (PyTorch's foreach /
// fused AdamW, Apex's multi-tensor apply, FSDP's flat parameters). Checkpoints keep torch::optim's format: the
// optimiser's per-parameter states are views into the flat moments.
#pragma once

#include <torch/torch.h>

#include <vector>

namespace yk6d::trainer {

class FlatGroup {
 public:
  FlatGroup() = default;
  // Moves `tensors` (dense, one dtype and device, any strides: channels-last stays channels-last) into one
  // buffer: their data become views into it, values kept. with_grad: each one's .grad a view into a zeroed
  // gradient buffer too (autograd then accumulates into it in place).
  FlatGroup(std::vector<torch::Tensor> tensors, bool with_grad);

  const torch::Tensor& data() const { return data_; }  // 1-D
  const torch::Tensor& grad() const { return grad_; }  // 1-D, undefined without gradients
  const std::vector<torch::Tensor>& tensors() const { return tensors_; }
  bool empty() const { return tensors_.empty(); }
  // Tensor i's part of `flat` (a buffer shaped like data(), the optimiser's moments), laid out as the tensor.
  torch::Tensor viewOf(const torch::Tensor& flat, size_t i) const;

 private:
  std::vector<torch::Tensor> tensors_;
  std::vector<std::int64_t> offsets_;
  torch::Tensor data_, grad_;
};

// AdamW (or Nesterov SGD) over flat groups, with torch::optim::AdamW's (SGD's) arithmetic and its state for
// checkpoints: `opt`'s param groups give each group's lr and weight decay (setLr keeps working) and its
// per-parameter states are views into the flat moments, so save and load are unchanged.
class FlatOptimizer {
 public:
  // groups[k] holds exactly the parameters of opt.param_groups()[k], in order. Adopts whatever state `opt`
  // holds (a resumed last.pt): its moments are copied into the flat buffers, which then back the states.
  FlatOptimizer(torch::optim::Optimizer& opt, std::vector<FlatGroup*> groups, bool sgd);
  void step();
  void zeroGrad();
  // Scales the gradients so that their global 2-norm is at most max_norm (clip_grad_norm_'s rule); returns
  // the norm before.
  double clipGradNorm(double max_norm);

 private:
  torch::optim::Optimizer& opt_;
  std::vector<FlatGroup*> groups_;
  bool sgd_;
  std::vector<torch::Tensor> m_, v_;  // per group: AdamW's exp_avg / exp_avg_sq, SGD's momentum buffer (m_)
  std::int64_t step_ = 0;
};

}  // namespace yk6d::trainer
