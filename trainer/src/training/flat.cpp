// Flat parameter groups and the optimiser over them (flat.hpp).
#include "yk6d/trainer/training/flat.hpp"

#include <c10/util/string_utils.h>

#include <cmath>
#include <stdexcept>

namespace yk6d::trainer {

FlatGroup::FlatGroup(std::vector<torch::Tensor> tensors, bool with_grad) : tensors_(std::move(tensors)) {
  torch::NoGradGuard ng;
  if (tensors_.empty()) return;
  std::int64_t total = 0;
  for (const auto& t : tensors_) {
    if (!t.is_non_overlapping_and_dense() || t.dtype() != tensors_[0].dtype() || t.device() != tensors_[0].device())
      throw std::invalid_argument("FlatGroup: tensors must be dense, of one dtype and on one device");
    offsets_.push_back(total);
    total += t.numel();
  }
  data_ = torch::empty({total}, tensors_[0].options().requires_grad(false));
  if (with_grad) grad_ = torch::zeros({total}, tensors_[0].options().requires_grad(false));
  for (size_t i = 0; i < tensors_.size(); ++i) {
    torch::Tensor view = viewOf(data_, i);
    view.copy_(tensors_[i]);
    tensors_[i].set_data(view);  // the same tensor (autograd, optimiser keys), now backed by the buffer
    if (with_grad) tensors_[i].mutable_grad() = viewOf(grad_, i);
  }
}

torch::Tensor FlatGroup::viewOf(const torch::Tensor& flat, size_t i) const {
  // A dense tensor of any strides spans exactly numel elements from its first: its part of the buffer.
  return flat.as_strided(tensors_[i].sizes(), tensors_[i].strides(), flat.storage_offset() + offsets_[i]);
}

namespace {
std::string stateKey(const torch::Tensor& p) { return c10::guts::to_string(p.unsafeGetTensorImpl()); }
}  // namespace

FlatOptimizer::FlatOptimizer(torch::optim::Optimizer& opt, std::vector<FlatGroup*> groups, bool sgd)
    : opt_(opt), groups_(std::move(groups)), sgd_(sgd) {
  torch::NoGradGuard ng;
  auto& pgs = opt_.param_groups();
  if (pgs.size() != groups_.size()) throw std::invalid_argument("FlatOptimizer: one flat group per param group");
  auto& state = opt_.state();
  for (size_t k = 0; k < groups_.size(); ++k) {
    const FlatGroup& g = *groups_[k];
    if (pgs[k].params().size() != g.tensors().size()) throw std::invalid_argument("FlatOptimizer: a group's parameters differ");
    torch::Tensor m = g.empty() ? torch::Tensor() : torch::zeros_like(g.data()), v = sgd_ || g.empty() ? torch::Tensor() : torch::zeros_like(g.data());
    // A resumed state (any layout: an older checkpoint, another memory format) is copied in, then replaced by
    // views into the flat moments, so that a save writes what the flat step updates.
    for (size_t i = 0; i < g.tensors().size(); ++i) {
      const torch::Tensor& p = g.tensors()[i];
      if (!p.is_same(pgs[k].params()[i])) throw std::invalid_argument("FlatOptimizer: a group's parameters differ in order");
      const auto it = state.find(stateKey(p));
      if (sgd_) {
        auto s = std::make_unique<torch::optim::SGDParamState>();
        if (it != state.end())
          if (auto* old = dynamic_cast<torch::optim::SGDParamState*>(it->second.get()); old && old->momentum_buffer().defined())
            g.viewOf(m, i).copy_(old->momentum_buffer());
        s->momentum_buffer(g.viewOf(m, i));
        state[stateKey(p)] = std::move(s);
      } else {
        auto s = std::make_unique<torch::optim::AdamWParamState>();
        if (it != state.end())
          if (auto* old = dynamic_cast<torch::optim::AdamWParamState*>(it->second.get())) {
            if (old->exp_avg().defined()) g.viewOf(m, i).copy_(old->exp_avg());
            if (old->exp_avg_sq().defined()) g.viewOf(v, i).copy_(old->exp_avg_sq());
            step_ = std::max(step_, old->step());
          }
        s->exp_avg(g.viewOf(m, i));
        s->exp_avg_sq(g.viewOf(v, i));
        state[stateKey(p)] = std::move(s);
      }
    }
    m_.push_back(m);
    v_.push_back(v);
  }
  if (!sgd_)
    for (auto& [key, s] : state)
      if (auto* a = dynamic_cast<torch::optim::AdamWParamState*>(s.get())) a->step(step_);
}

void FlatOptimizer::zeroGrad() {
  for (FlatGroup* g : groups_)
    if (!g->empty()) g->grad().zero_();
}

double FlatOptimizer::clipGradNorm(double max_norm) {
  torch::NoGradGuard ng;
  std::vector<torch::Tensor> norms;
  for (FlatGroup* g : groups_)
    if (!g->empty()) norms.push_back(g->grad().norm());
  if (norms.empty()) return 0;
  const double total = torch::stack(norms).norm().item<double>();
  const double coef = max_norm / (total + 1e-6);  // torch::nn::utils::clip_grad_norm_'s rule
  if (coef < 1)
    for (FlatGroup* g : groups_)
      if (!g->empty()) g->grad().mul_(coef);
  return total;
}

void FlatOptimizer::step() {
  torch::NoGradGuard ng;
  auto& pgs = opt_.param_groups();
  ++step_;
  for (size_t k = 0; k < groups_.size(); ++k) {
    FlatGroup& g = *groups_[k];
    if (g.empty()) continue;
    torch::Tensor p = g.data(), grad = g.grad();
    if (sgd_) {  // torch::optim::SGD: d = g + wd p; buf = mu buf + d (buf starts at d); d += mu buf (Nesterov); p -= lr d
      const auto& o = static_cast<const torch::optim::SGDOptions&>(pgs[k].options());
      torch::Tensor d = o.weight_decay() != 0 ? grad.add(p, o.weight_decay()) : grad;
      m_[k].mul_(o.momentum()).add_(d, 1 - o.dampening());
      d = o.nesterov() ? d.add(m_[k], o.momentum()) : m_[k];
      p.add_(d, -o.lr());
    } else {  // torch::optim::AdamW, amsgrad off
      const auto& o = static_cast<const torch::optim::AdamWOptions&>(pgs[k].options());
      if (o.weight_decay() != 0) p.mul_(1 - o.lr() * o.weight_decay());
      const double beta1 = std::get<0>(o.betas()), beta2 = std::get<1>(o.betas());
      const double bc1 = 1 - std::pow(beta1, static_cast<double>(step_)), bc2 = 1 - std::pow(beta2, static_cast<double>(step_));
      m_[k].mul_(beta1).add_(grad, 1 - beta1);
      v_[k].mul_(beta2).addcmul_(grad, grad, 1 - beta2);
      const torch::Tensor denom = (v_[k].sqrt() / std::sqrt(bc2)).add_(o.eps());
      p.addcdiv_(m_[k], denom, -o.lr() / bc1);
    }
  }
  if (!sgd_)  // the checkpoint's per-parameter step counts
    for (auto& [key, s] : opt_.state())
      if (auto* a = dynamic_cast<torch::optim::AdamWParamState*>(s.get())) a->step(step_);
}

}  // namespace yk6d::trainer
