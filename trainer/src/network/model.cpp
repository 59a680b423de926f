// YOLO11 building blocks (as Ultralytics' nn/modules), the YAML parser (as its parse_model) and the 6D head.
#include "yk6d/trainer/network/model.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <numeric>
#include <sstream>

#include "models_dir.hpp"

namespace yk6d::trainer {

namespace F = torch::nn::functional;

namespace {

constexpr int kMaxClasses = 1000;  // objects per network

// Multiply-adds of convolutions are summed here while summarize() runs a forward pass.
thread_local double* g_macs = nullptr;

int makeDivisible(double x, int divisor) { return static_cast<int>(std::ceil(x / divisor)) * divisor; }

// Conv2d + BatchNorm + SiLU (Ultralytics Conv); `plain` = a bare Conv2d with bias (the heads' last layers).
struct ConvImpl : torch::nn::Module {
  ConvImpl(int c1, int c2, int k = 1, int s = 1, int g = 1, bool act = true, bool plain = false) : act_(act && !plain), k_(k), s_(s), g_(g) {
    conv = register_module("conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(c1, c2, k)
                                                         .stride(s)
                                                         .padding(k / 2)
                                                         .groups(g)
                                                         .bias(plain)));
    if (!plain) bn = register_module("bn", torch::nn::BatchNorm2d(torch::nn::BatchNormOptions(c2).eps(1e-3).momentum(0.03)));
  }
  torch::Tensor forward(const torch::Tensor& x) {
    if (fused_w_.defined()) {  // inference: BatchNorm folded in (fuse()); SiLU in place, no second buffer
      torch::Tensor y = torch::conv2d(x, fused_w_, fused_b_, s_, k_ / 2, 1, g_);
      return act_ ? torch::silu_(y) : y;
    }
    torch::Tensor y = conv->forward(x);
    if (g_macs) {
      const auto& w = conv->weight;
      *g_macs += static_cast<double>(w.numel()) * y.size(2) * y.size(3) * y.size(0);
    }
    if (bn) y = bn->forward(y);
    return act_ ? torch::silu(y) : y;
  }
  // The convolution with BatchNorm (eval statistics) folded in: w' = w g / sqrt(var + eps), b' = beta - mean g / sqrt(var + eps).
  std::pair<torch::Tensor, torch::Tensor> folded() const {
    torch::NoGradGuard ng;
    torch::Tensor w = conv->weight.detach().to(torch::kCPU, torch::kDouble), b;
    if (bn) {
      const auto gain = bn->weight.detach().to(torch::kCPU, torch::kDouble) /
                        torch::sqrt(bn->running_var.to(torch::kCPU, torch::kDouble) + bn->options.eps());
      w = w * gain.view({-1, 1, 1, 1});
      b = bn->bias.detach().to(torch::kCPU, torch::kDouble) - bn->running_mean.to(torch::kCPU, torch::kDouble) * gain;
    } else {
      b = conv->bias.detach().to(torch::kCPU, torch::kDouble);
    }
    return {w.to(torch::kFloat).contiguous(), b.to(torch::kFloat).contiguous()};
  }
  // Folds BatchNorm into the convolution for inference; the parameters (and checkpoints) stay as they are.
  void fuse() {
    const auto [w, b] = folded();
    fused_w_ = w.to(conv->weight.options()).contiguous(conv->weight.suggest_memory_format());  // keeps channels-last
    fused_b_ = b.to(conv->weight.options());
  }
  Value emit(GraphEmitter& g, const Value& x) const {
    const auto [w, b] = folded();
    const Value y = g.conv(x, w, b, s_, k_ / 2, g_);
    return act_ ? g.silu(y) : y;
  }
  bool act_;
  int k_, s_, g_;
  torch::Tensor fused_w_, fused_b_;  // set by fuse()
  torch::nn::Conv2d conv{nullptr};
  torch::nn::BatchNorm2d bn{nullptr};
};
TORCH_MODULE(Conv);

Conv dwConv(int c1, int c2, int k) { return Conv(c1, c2, k, 1, std::gcd(c1, c2)); }

struct BottleneckImpl : torch::nn::Module {
  BottleneckImpl(int c1, int c2, bool shortcut, int g, int k1, int k2, double e) : add(shortcut && c1 == c2) {
    const int c_ = static_cast<int>(c2 * e);
    cv1 = register_module("cv1", Conv(c1, c_, k1, 1));
    cv2 = register_module("cv2", Conv(c_, c2, k2, 1, g));
  }
  torch::Tensor forward(const torch::Tensor& x) {
    auto y = cv2->forward(cv1->forward(x));
    return add ? x + y : y;
  }
  Value emit(GraphEmitter& g, const Value& x) const {
    const Value y = cv2->emit(g, cv1->emit(g, x));
    return add ? g.add(x, y) : y;
  }
  bool add;
  Conv cv1{nullptr}, cv2{nullptr};
};
TORCH_MODULE(Bottleneck);

// CSP bottleneck with 3 convolutions and kernel k (C3k).
struct C3kImpl : torch::nn::Module {
  C3kImpl(int c1, int c2, int n, bool shortcut, int g, double e = 0.5, int k = 3) {
    const int c_ = static_cast<int>(c2 * e);
    cv1 = register_module("cv1", Conv(c1, c_, 1, 1));
    cv2 = register_module("cv2", Conv(c1, c_, 1, 1));
    cv3 = register_module("cv3", Conv(2 * c_, c2, 1));
    m = register_module("m", torch::nn::Sequential());
    for (int i = 0; i < n; ++i) m->push_back(Bottleneck(c_, c_, shortcut, g, k, k, 1.0));
  }
  torch::Tensor forward(const torch::Tensor& x) {
    return cv3->forward(torch::cat({m->forward(cv1->forward(x)), cv2->forward(x)}, 1));
  }
  Value emit(GraphEmitter& g, const Value& x) const {
    Value y = cv1->emit(g, x);
    for (const auto& block : *m) y = block.ptr()->as<BottleneckImpl>()->emit(g, y);  // Sequential: AnyModule
    return cv3->emit(g, g.concat({y, cv2->emit(g, x)}, 1));
  }
  Conv cv1{nullptr}, cv2{nullptr}, cv3{nullptr};
  torch::nn::Sequential m{nullptr};
};
TORCH_MODULE(C3k);

// C2f with C3k (c3k = true) or Bottleneck blocks.
struct C3k2Impl : torch::nn::Module {
  C3k2Impl(int c1, int c2, int n, bool c3k, double e, int g = 1, bool shortcut = true) {
    c = static_cast<int>(c2 * e);
    cv1 = register_module("cv1", Conv(c1, 2 * c, 1, 1));
    cv2 = register_module("cv2", Conv((2 + n) * c, c2, 1));
    m = register_module("m", torch::nn::ModuleList());
    for (int i = 0; i < n; ++i) {
      if (c3k) m->push_back(C3k(c, c, 2, shortcut, g));
      else m->push_back(Bottleneck(c, c, shortcut, g, 3, 3, 0.5));
    }
  }
  torch::Tensor forward(const torch::Tensor& x) {
    auto chunks = cv1->forward(x).chunk(2, 1);
    std::vector<torch::Tensor> y(chunks.begin(), chunks.end());
    for (const auto& block : *m) {
      if (auto b = block->as<BottleneckImpl>()) y.push_back(b->forward(y.back()));
      else y.push_back(block->as<C3kImpl>()->forward(y.back()));
    }
    return cv2->forward(torch::cat(y, 1));
  }
  Value emit(GraphEmitter& g, const Value& x) const {
    std::vector<Value> y = g.split(cv1->emit(g, x), 1, {c, c});
    for (const auto& block : *m) {
      if (auto b = block->as<BottleneckImpl>()) y.push_back(b->emit(g, y.back()));
      else y.push_back(block->as<C3kImpl>()->emit(g, y.back()));
    }
    return cv2->emit(g, g.concat(y, 1));
  }
  int c = 0;
  Conv cv1{nullptr}, cv2{nullptr};
  torch::nn::ModuleList m{nullptr};
};
TORCH_MODULE(C3k2);

struct SPPFImpl : torch::nn::Module {
  SPPFImpl(int c1, int c2, int k) : k_(k) {
    const int c_ = c1 / 2;
    cv1 = register_module("cv1", Conv(c1, c_, 1, 1));
    cv2 = register_module("cv2", Conv(c_ * 4, c2, 1, 1));
  }
  torch::Tensor forward(const torch::Tensor& x) {
    std::vector<torch::Tensor> y{cv1->forward(x)};
    for (int i = 0; i < 3; ++i) y.push_back(F::max_pool2d(y.back(), F::MaxPool2dFuncOptions(k_).stride(1).padding(k_ / 2)));
    return cv2->forward(torch::cat(y, 1));
  }
  Value emit(GraphEmitter& g, const Value& x) const {
    std::vector<Value> y{cv1->emit(g, x)};
    for (int i = 0; i < 3; ++i) y.push_back(g.maxPool(y.back(), k_, 1, k_ / 2));
    return cv2->emit(g, g.concat(y, 1));
  }
  int k_;
  Conv cv1{nullptr}, cv2{nullptr};
};
TORCH_MODULE(SPPF);

// Multi-head self-attention over the feature map with a depth-wise positional encoding (Ultralytics Attention).
struct AttentionImpl : torch::nn::Module {
  AttentionImpl(int dim, int num_heads, double attn_ratio) : heads(num_heads) {
    head_dim = dim / num_heads;
    key_dim = static_cast<int>(head_dim * attn_ratio);
    scale = std::pow(static_cast<double>(key_dim), -0.5);
    const int h = dim + key_dim * num_heads * 2;
    qkv = register_module("qkv", Conv(dim, h, 1, 1, 1, /*act=*/false));
    proj = register_module("proj", Conv(dim, dim, 1, 1, 1, /*act=*/false));
    pe = register_module("pe", Conv(dim, dim, 3, 1, dim, /*act=*/false));
  }
  torch::Tensor forward(const torch::Tensor& x) {
    const auto B = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3), N = H * W;
    auto parts = qkv->forward(x).view({B, heads, key_dim * 2 + head_dim, N}).split_with_sizes({key_dim, key_dim, head_dim}, 2);
    const auto& q = parts[0];
    const auto& k = parts[1];
    const auto& v = parts[2];
    auto attn = (torch::matmul(q.transpose(-2, -1), k) * scale).softmax(-1);
    auto y = torch::matmul(v, attn.transpose(-2, -1)).view({B, C, H, W}) + pe->forward(v.reshape({B, C, H, W}));
    return proj->forward(y);
  }
  Value emit(GraphEmitter& g, const Value& x) const {
    const std::int64_t C = x.shape[1], H = x.shape[2], W = x.shape[3], N = H * W;
    const Value qkv_flat = g.reshape(qkv->emit(g, x), {1, heads, key_dim * 2 + head_dim, N});
    const std::vector<Value> parts = g.split(qkv_flat, 2, {key_dim, key_dim, head_dim});
    const Value attn = g.softmax(g.scale(g.matmul(g.transpose(parts[0], {0, 1, 3, 2}), parts[1]), scale));
    const Value y = g.reshape(g.matmul(parts[2], g.transpose(attn, {0, 1, 3, 2})), {1, C, H, W});
    return proj->emit(g, g.add(y, pe->emit(g, g.reshape(parts[2], {1, C, H, W}))));
  }
  int heads, head_dim = 0, key_dim = 0;
  double scale = 1.0;
  Conv qkv{nullptr}, proj{nullptr}, pe{nullptr};
};
TORCH_MODULE(Attention);

struct PSABlockImpl : torch::nn::Module {
  PSABlockImpl(int c, double attn_ratio, int num_heads) {
    attn = register_module("attn", Attention(c, num_heads, attn_ratio));
    ffn1 = register_module("ffn1", Conv(c, c * 2, 1));
    ffn2 = register_module("ffn2", Conv(c * 2, c, 1, 1, 1, /*act=*/false));
  }
  torch::Tensor forward(torch::Tensor x) {
    x = x + attn->forward(x);
    return x + ffn2->forward(ffn1->forward(x));
  }
  Value emit(GraphEmitter& g, const Value& x_in) const {
    const Value x = g.add(x_in, attn->emit(g, x_in));
    return g.add(x, ffn2->emit(g, ffn1->emit(g, x)));
  }
  Attention attn{nullptr};
  Conv ffn1{nullptr}, ffn2{nullptr};
};
TORCH_MODULE(PSABlock);

struct C2PSAImpl : torch::nn::Module {
  C2PSAImpl(int c1, int c2, int n, double e = 0.5) {
    if (c1 != c2) throw Failure("C2PSA needs equal input and output channels");
    c = static_cast<int>(c1 * e);
    cv1 = register_module("cv1", Conv(c1, 2 * c, 1, 1));
    cv2 = register_module("cv2", Conv(2 * c, c1, 1));
    m = register_module("m", torch::nn::ModuleList());
    for (int i = 0; i < n; ++i) m->push_back(PSABlock(c, 0.5, std::max(1, c / 64)));
  }
  torch::Tensor forward(const torch::Tensor& x) {
    auto ab = cv1->forward(x).split_with_sizes({c, c}, 1);
    auto b = ab[1];
    for (const auto& block : *m) b = block->as<PSABlockImpl>()->forward(b);
    return cv2->forward(torch::cat({ab[0], b}, 1));
  }
  Value emit(GraphEmitter& g, const Value& x) const {
    const std::vector<Value> ab = g.split(cv1->emit(g, x), 1, {c, c});
    Value b = ab[1];
    for (const auto& block : *m) b = block->as<PSABlockImpl>()->emit(g, b);
    return cv2->emit(g, g.concat({ab[0], b}, 1));
  }
  int c = 0;
  Conv cv1{nullptr}, cv2{nullptr};
  torch::nn::ModuleList m{nullptr};
};
TORCH_MODULE(C2PSA);

// Three convolutions ending in `out` channels: the per-level branch of every regression head.
torch::nn::Sequential branch(int c_in, int c_mid, int out) {
  return torch::nn::Sequential(Conv(c_in, c_mid, 3), Conv(c_mid, c_mid, 3), Conv(c_mid, out, 1, 1, 1, false, /*plain=*/true));
}

Conv lastConv(const torch::nn::Sequential& s) { return Conv(std::dynamic_pointer_cast<ConvImpl>(s->ptr(s->size() - 1))); }

}  // namespace

// ------------------------------------------------------------------------------------------------ layers

// One YAML row: takes the outputs of its `from` layers.
class LayerImpl : public torch::nn::Module {
 public:
  virtual ~LayerImpl() = default;
  virtual torch::Tensor forward(const std::vector<torch::Tensor>& xs) = 0;
  virtual Value emit(GraphEmitter& g, const std::vector<Value>& xs) const = 0;
};

namespace {

template <typename M>
class Wrap : public LayerImpl {
 public:
  explicit Wrap(M m) : m_(register_module("m", m)) {}
  torch::Tensor forward(const std::vector<torch::Tensor>& xs) override { return m_->forward(xs.at(0)); }
  Value emit(GraphEmitter& g, const std::vector<Value>& xs) const override { return m_->emit(g, xs.at(0)); }

 private:
  M m_;
};

class ConcatLayer : public LayerImpl {
 public:
  explicit ConcatLayer(int dim) : dim_(dim) {}
  torch::Tensor forward(const std::vector<torch::Tensor>& xs) override { return torch::cat(xs, dim_); }
  Value emit(GraphEmitter& g, const std::vector<Value>& xs) const override { return g.concat(xs, dim_); }

 private:
  int dim_;
};

class UpsampleLayer : public LayerImpl {
 public:
  explicit UpsampleLayer(double factor) : factor_(factor) {}
  torch::Tensor forward(const std::vector<torch::Tensor>& xs) override {
    return F::interpolate(xs.at(0), F::InterpolateFuncOptions()
                                        .scale_factor(std::vector<double>{factor_, factor_})
                                        .mode(torch::kNearest));
  }
  Value emit(GraphEmitter& g, const std::vector<Value>& xs) const override {
    if (factor_ != std::round(factor_) || factor_ < 1) throw Failure("export: Upsample needs an integer factor");
    return g.upsampleNearest(xs.at(0), static_cast<int>(factor_));
  }

 private:
  double factor_;
};

}  // namespace

// The 6D head: per level a box branch (4 reg_max), a class branch (nc), rotation (9), depth (1) and keypoints (27).
class Pose6DHead : public LayerImpl {
 public:
  Pose6DHead(int nc, int reg_max, bool keypoints, int rot_ch, int depth_ch, const std::vector<int>& ch) : kp_(keypoints) {
    const int c2 = std::max({16, ch[0] / 4, reg_max * 4});
    const int c3 = std::max(ch[0], std::min(nc, 100));
    const int c_kp = std::max(ch[0] / 4, 27);
    const int c_rot = rot_ch > 0 ? rot_ch : std::max(ch[0] / 4, 9);
    const int c_depth = depth_ch > 0 ? depth_ch : std::max(ch[0] / 4, 1);
    for (size_t l = 0; l < ch.size(); ++l) {
      const int x = ch[l];
      const std::string s = std::to_string(l);
      box_.push_back(register_module("box" + s, branch(x, c2, 4 * reg_max)));
      cls_.push_back(register_module("cls" + s, torch::nn::Sequential(dwConv(x, x, 3), Conv(x, c3, 1), dwConv(c3, c3, 3), Conv(c3, c3, 1),
                                                                       Conv(c3, nc, 1, 1, 1, false, /*plain=*/true))));
      rot_.push_back(register_module("rot" + s, branch(x, c_rot, 9)));
      depth_.push_back(register_module("depth" + s, branch(x, c_depth, 1)));
      if (kp_) kpt_.push_back(register_module("kp" + s, branch(x, c_kp, 27)));
      // Ultralytics' bias init: box sides start at 1 grid unit, objects are rare; rotation starts at identity.
      torch::NoGradGuard ng;
      lastConv(box_.back())->conv->bias.fill_(1.0);
      lastConv(cls_.back())->conv->bias.fill_(std::log(5.0 / nc / std::pow(640.0 / kStrides[l], 2)));
      auto rb = lastConv(rot_.back())->conv->bias;
      rb.zero_();
      rb.index_put_({torch::tensor({0, 4, 8})}, 1.0);
      lastConv(rot_.back())->conv->weight.mul_(0.1);
      lastConv(depth_.back())->conv->bias.zero_();
    }
  }

  // Hidden width of a branch ("box", "rot", "depth", "kp"): its first convolution's outputs; 0 when absent.
  int width(const std::string& branch) const {
    const std::vector<torch::nn::Sequential>* seqs = branch == "box" ? &box_ : branch == "rot" ? &rot_ : branch == "depth" ? &depth_ : &kpt_;
    if (seqs->empty()) return 0;
    return static_cast<int>(std::dynamic_pointer_cast<ConvImpl>(seqs->front()->ptr(0))->conv->weight.size(0));
  }

  torch::Tensor forward(const std::vector<torch::Tensor>&) override { throw Failure("Pose6DHead: use run()"); }
  Value emit(GraphEmitter&, const std::vector<Value>&) const override { throw Failure("Pose6DHead: use emitHead()"); }

  // As run(): per kind, each level's (1, C, H W) concatenated over the anchors and transposed to (1, A, C).
  HeadValues emitHead(GraphEmitter& g, const std::vector<Value>& xs) const {
    auto kind = [&](const std::vector<torch::nn::Sequential>& seqs) {
      std::vector<Value> flat;
      for (size_t l = 0; l < xs.size(); ++l) {
        Value y = xs[l];
        for (const auto& m : *seqs[l]) y = m.ptr()->as<ConvImpl>()->emit(g, y);
        flat.push_back(g.reshape(y, {1, y.shape[1], y.shape[2] * y.shape[3]}));
      }
      return g.transpose(g.concat(flat, 2), {0, 2, 1});
    };
    HeadValues h;
    h.box = kind(box_);
    h.cls = kind(cls_);
    h.rot = kind(rot_);
    h.depth = kind(depth_);
    if (kp_) h.kp = kind(kpt_);
    return h;
  }

  // Inference, after every Conv's fuse(): per level, the first 3x3 convolutions of the box, rotation, depth
  // and keypoint branches read the same input, so they run as one convolution with their filters stacked
  // (one pass over the input and one call instead of four); run() splits its output by channels.
  void fuseStems() {
    stems_.clear();
    for (size_t l = 0; l < box_.size(); ++l) {
      Stem st;
      std::vector<torch::Tensor> w, b;
      for (auto* seqs : branchesWithStem()) {
        const auto first = std::dynamic_pointer_cast<ConvImpl>((*seqs)[l]->ptr(0));
        if (!first || !first->fused_w_.defined() || first->k_ != 3 || first->s_ != 1 || first->g_ != 1 || !first->act_) return;
        w.push_back(first->fused_w_);
        b.push_back(first->fused_b_);
        st.widths.push_back(first->fused_w_.size(0));
      }
      const auto format = w.front().suggest_memory_format();
      st.w = torch::cat(w, 0).contiguous(format);
      st.b = torch::cat(b, 0);
      stems_.push_back(std::move(st));
    }
  }

  HeadOutput run(const std::vector<torch::Tensor>& xs) {
    std::vector<torch::Tensor> box, cls, rot, depth, kp;
    for (size_t l = 0; l < xs.size(); ++l) {
      const auto B = xs[l].size(0), H = xs[l].size(2), W = xs[l].size(3);
      auto flat = [&](torch::nn::Sequential& s) { return s->forward(xs[l]).view({B, -1, H * W}); };
      cls.push_back(flat(cls_[l]));
      if (!stems_.empty()) {
        const Stem& st = stems_[l];
        torch::Tensor y = torch::conv2d(xs[l], st.w, st.b, 1, 1);
        torch::silu_(y);
        const auto format = y.suggest_memory_format();
        std::int64_t at = 0;
        std::vector<torch::Tensor*> outs{&box.emplace_back(), &rot.emplace_back(), &depth.emplace_back()};
        if (kp_) outs.push_back(&kp.emplace_back());
        const auto seqs = branchesWithStem();
        for (size_t k = 0; k < seqs.size(); ++k) {
          torch::Tensor z = y.narrow(1, at, st.widths[k]).contiguous(format);
          at += st.widths[k];
          const auto& seq = (*seqs[k])[l];
          for (size_t m = 1; m < seq->size(); ++m) z = seq->ptr(m)->as<ConvImpl>()->forward(z);
          *outs[k] = z.view({B, -1, H * W});
        }
        continue;
      }
      box.push_back(flat(box_[l]));
      rot.push_back(flat(rot_[l]));
      depth.push_back(flat(depth_[l]));
      if (kp_) kp.push_back(flat(kpt_[l]));
    }
    std::vector<std::pair<std::int64_t, std::int64_t>> hw;
    for (const auto& x : xs) hw.emplace_back(x.size(2), x.size(3));
    auto [anchor_t, stride_t] = makeAnchors(hw, torch::TensorOptions().dtype(xs[0].dtype()).device(xs[0].device()));
    HeadOutput o;
    auto cat = [](std::vector<torch::Tensor>& v) { return torch::cat(v, 2).permute({0, 2, 1}).contiguous(); };
    o.box = cat(box);
    o.cls = cat(cls);
    o.rot = cat(rot);
    o.depth = cat(depth);
    if (kp_) o.kp = cat(kp);
    o.anchors = anchor_t;
    o.strides = stride_t;
    return o;
  }

 private:
  // The branches whose first layer is a plain 3x3 Conv on the level's input, in fuseStems()' order.
  std::vector<std::vector<torch::nn::Sequential>*> branchesWithStem() {
    std::vector<std::vector<torch::nn::Sequential>*> v{&box_, &rot_, &depth_};
    if (kp_) v.push_back(&kpt_);
    return v;
  }
  struct Stem {
    torch::Tensor w, b;                // stacked folded filters (sum of widths, C_in, 3, 3) and biases
    std::vector<std::int64_t> widths;  // output channels of each branch's first conv
  };

  bool kp_;
  std::vector<torch::nn::Sequential> box_, cls_, rot_, depth_, kpt_;
  std::vector<Stem> stems_;  // per level, set by fuseStems()
};

// ------------------------------------------------------------------------------------------------ YAML

std::string bundledModelsDir() {
  if (const char* env = std::getenv("YK6D_CONFIGS")) return std::string(env) + "/models";
  return kYk6dModelsDir;
}

Result<ModelSpec> parseModelSpec(const std::string& yaml_text, const std::string& name, const std::string& scale_in,
                                 int nc, int keypoints) {
  ModelSpec spec;
  spec.name = name;
  spec.yaml_text = yaml_text;
  try {
    const YAML::Node root = YAML::Load(yaml_text);
    if (!root["backbone"] || !root["head"]) return makeError(name + ": model YAML needs 'backbone' and 'head'");
    spec.nc = root["nc"] ? root["nc"].as<int>() : 1;
    if (nc > 0) spec.nc = nc;
    spec.keypoints = root["kpt"] ? root["kpt"].as<bool>() : true;
    if (keypoints >= 0) spec.keypoints = keypoints != 0;
    spec.reg_max = root["reg_max"] ? root["reg_max"].as<int>() : 16;
    spec.rot_ch = root["rot_ch"] ? root["rot_ch"].as<int>() : 0;
    spec.depth_ch = root["depth_ch"] ? root["depth_ch"].as<int>() : 0;
    std::string scale = scale_in;
    const YAML::Node scales = root["scales"];
    if (scales) {
      if (scale.empty()) scale = scales.begin()->first.as<std::string>();
      if (!scales[scale]) return makeError(name + ": no scale '" + scale + "' in the model YAML");
      const auto v = scales[scale].as<std::vector<double>>();
      if (v.size() != 3) return makeError(name + ": scale '" + scale + "' must be [depth, width, max_channels]");
      spec.depth_multiple = v[0];
      spec.width_multiple = v[1];
      if (!(v[2] >= 8 && v[2] <= 4096)) return makeError(name + ": scale '" + scale + "': max_channels must be in 8..4096");
      spec.max_channels = static_cast<int>(v[2]);
    }
    spec.scale = scale;
  } catch (const YAML::Exception& e) {
    return makeError(name + ": " + e.what());
  }
  // Bounds that keep a typo from building a network no machine can hold.
  if (spec.nc < 1 || spec.nc > kMaxClasses) return makeError(name + ": nc must be in 1.." + std::to_string(kMaxClasses));
  if (spec.reg_max < 1 || spec.reg_max > 64) return makeError(name + ": reg_max must be in 1..64");
  if (spec.rot_ch < 0 || spec.rot_ch > 1024) return makeError(name + ": rot_ch must be in 0..1024 (0 = automatic)");
  if (spec.depth_ch < 0 || spec.depth_ch > 1024) return makeError(name + ": depth_ch must be in 0..1024 (0 = automatic)");
  if (!(spec.depth_multiple > 0 && spec.depth_multiple <= 4) || !(spec.width_multiple > 0 && spec.width_multiple <= 4))
    return makeError(name + ": scale '" + spec.scale + "': depth and width multiples must be in (0, 4]");
  if (spec.max_channels < 8 || spec.max_channels > 4096)
    return makeError(name + ": scale '" + spec.scale + "': max_channels must be in 8..4096");
  return spec;
}

Result<ModelSpec> withHeadWidth(const ModelSpec& spec, const std::string& key, int channels) {
  if (key != "rot_ch" && key != "depth_ch") return makeError(spec.name + ": no head width '" + key + "' (rot_ch, depth_ch)");
  // A line edit rather than YAML::Emitter, so the carried text keeps the file's comments and flow-style layers.
  std::istringstream in(spec.yaml_text);
  std::string out, line;
  bool replaced = false;
  const std::string entry = key + ": " + std::to_string(channels) + "  # train key " + key;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) {
      line = entry;
      replaced = true;
    }
    out += line + "\n";
  }
  if (!replaced) out = entry + "\n" + out;
  auto patched = parseModelSpec(out, spec.name, spec.scale, spec.nc, spec.keypoints ? 1 : 0);
  if (patched) patched.value().source = spec.source;
  return patched;
}

Result<ModelSpec> withRotationWidth(const ModelSpec& spec, int rot_ch) { return withHeadWidth(spec, "rot_ch", rot_ch); }

Result<ModelSpec> loadModelSpec(const std::string& cfg, int nc, const std::string& scale, int keypoints) {
  std::string path = cfg;
  auto exists = [](const std::string& p) { return std::ifstream(p).good(); };
  std::string base = cfg.substr(cfg.find_last_of('/') + 1);
  if (base.size() > 5 && base.substr(base.size() - 5) == ".yaml") base = base.substr(0, base.size() - 5);
  std::string sc = scale;
  // yk6d11n(.yaml) -> yk6d11.yaml with scale n, as Ultralytics' guess_model_scale.
  std::string unscaled = base;
  if (base.size() == 7 && base.rfind("yk6d11", 0) == 0) {
    if (sc.empty()) sc = base.substr(6, 1);
    unscaled = "yk6d11";
  }
  if (!exists(path)) {
    const std::string dir = cfg.find('/') == std::string::npos ? bundledModelsDir() : cfg.substr(0, cfg.find_last_of('/'));
    for (const std::string& c : {dir + "/" + base + ".yaml", dir + "/" + unscaled + ".yaml"}) {
      if (exists(c)) {
        path = c;
        break;
      }
    }
  }
  std::ifstream in(path);
  if (!in) return makeError(cfg + ": no such model config (bundled: " + bundledModelsDir() + ")");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string name = unscaled + sc;
  auto spec = parseModelSpec(ss.str(), name, sc, nc, keypoints);
  if (!spec) return makeError(path, spec.error());
  spec.value().source = path;
  return spec;
}

// ------------------------------------------------------------------------------------------------ network

Yk6dNetImpl::Yk6dNetImpl(const ModelSpec& spec) : spec_(spec) {
  try {
    build();
  } catch (const YAML::Exception& e) {
    throw Failure((spec.source.empty() ? spec.name : spec.source) + ": " + e.what());
  }
}

void Yk6dNetImpl::build() {
  const ModelSpec& spec = spec_;
  const YAML::Node root = YAML::Load(spec.yaml_text);
  std::vector<YAML::Node> rows;
  for (const auto& n : root["backbone"]) rows.push_back(n);
  for (const auto& n : root["head"]) rows.push_back(n);
  std::vector<int> ch;  // output channels of each layer
  const std::string where = spec.source.empty() ? spec.name : spec.source;
  auto fail = [&](size_t i, const std::string& what) { throw Failure(where + ": layer " + std::to_string(i) + ": " + what); };
  if (rows.size() > 256) throw Failure(where + ": more than 256 layers");
  // An integer argument within [lo, hi], or a one-line error naming the layer.
  auto intArg = [&](size_t i, const YAML::Node& args, size_t k, int fallback, int lo, int hi, const char* what) {
    const int v = args.size() > k ? args[k].as<int>() : fallback;
    if (v < lo || v > hi) fail(i, std::string(what) + " must be in " + std::to_string(lo) + ".." + std::to_string(hi));
    return v;
  };
  for (size_t i = 0; i < rows.size(); ++i) {
    const YAML::Node& row = rows[i];
    if (!row.IsSequence() || row.size() != 4) fail(i, "expected [from, repeats, module, args]");
    LayerInfo li;
    if (row[0].IsSequence()) li.from = row[0].as<std::vector<int>>();
    else li.from = {row[0].as<int>()};
    for (int& f : li.from) {
      if (i == 0) {
        if (f != -1) fail(i, "the first layer takes the image (from -1)");
        f = 0;
        continue;
      }
      if (f < 0) f += static_cast<int>(i);
      if (f < 0 || f >= static_cast<int>(i)) fail(i, "bad 'from' index");
    }
    int n = row[1].as<int>();
    if (n < 1 || n > 64) fail(i, "repeats must be in 1..64");
    if (n > 1) n = std::max(static_cast<int>(std::lround(n * spec.depth_multiple)), 1);
    li.repeats = n;
    li.module = row[2].as<std::string>();
    if (li.module.rfind("nn.", 0) == 0) li.module = li.module.substr(3);
    const YAML::Node args = row[3];
    if (!args.IsSequence()) fail(i, "args must be a list");
    std::stringstream as;
    as << YAML::Dump(args);
    li.args = as.str();
    std::replace(li.args.begin(), li.args.end(), '\n', ' ');
    auto c_in = [&](int idx) { return i == 0 ? 3 : ch.at(static_cast<size_t>(li.from[static_cast<size_t>(idx)])); };
    auto width = [&](int c2) { return makeDivisible(std::min(c2, spec.max_channels) * spec.width_multiple, 8); };
    const bool big = spec.scale == "m" || spec.scale == "l" || spec.scale == "x";
    std::shared_ptr<LayerImpl> layer;
    int c2 = 0;
    auto channels = [&]() { return width(intArg(i, args, 0, 0, 1, 1 << 16, "channels")); };
    if (li.module == "Conv") {
      c2 = channels();
      const int k = intArg(i, args, 1, 1, 1, 15, "kernel");
      const int s = intArg(i, args, 2, 1, 1, 4, "stride");
      layer = std::make_shared<Wrap<Conv>>(Conv(c_in(0), c2, k, s));
    } else if (li.module == "C3k2") {
      c2 = channels();
      bool c3k = args.size() > 1 ? args[1].as<bool>() : false;
      if (big) c3k = true;
      const double e = args.size() > 2 ? args[2].as<double>() : 0.5;
      if (!(e > 0 && e <= 1) || static_cast<int>(c2 * e) < 2) fail(i, "expansion must be in (0, 1] and leave two channels");
      layer = std::make_shared<Wrap<C3k2>>(C3k2(c_in(0), c2, n, c3k, e));
    } else if (li.module == "SPPF") {
      c2 = channels();
      const int k = intArg(i, args, 1, 5, 1, 15, "kernel");
      if (k % 2 == 0) fail(i, "SPPF kernel must be odd");
      layer = std::make_shared<Wrap<SPPF>>(SPPF(c_in(0), c2, k));
    } else if (li.module == "C2PSA") {
      c2 = channels();
      layer = std::make_shared<Wrap<C2PSA>>(C2PSA(c_in(0), c2, n));
    } else if (li.module == "Upsample") {
      c2 = c_in(0);
      const double scale = args.size() > 1 ? args[1].as<double>() : 0.0;
      if (!(scale == 2 || scale == 4)) fail(i, "Upsample scale must be 2 or 4");
      layer = std::make_shared<UpsampleLayer>(scale);
    } else if (li.module == "Concat") {
      c2 = 0;
      for (size_t k = 0; k < li.from.size(); ++k) c2 += c_in(static_cast<int>(k));
      if (intArg(i, args, 0, 1, 1, 1, "Concat dimension") != 1) fail(i, "Concat joins channels (dimension 1)");
      layer = std::make_shared<ConcatLayer>(1);
    } else if (li.module == "Pose6D") {
      if (li.from.size() != 3) fail(i, "Pose6D takes three levels (P3, P4, P5)");
      std::vector<int> chs;
      for (int k = 0; k < 3; ++k) chs.push_back(c_in(k));
      layer = std::make_shared<Pose6DHead>(spec.nc, spec.reg_max, spec.keypoints, spec.rot_ch, spec.depth_ch, chs);
      if (i + 1 != rows.size()) fail(i, "Pose6D must be the last layer");
    } else {
      fail(i, "unknown module '" + li.module + "'");
    }
    if (li.module != "Concat" && li.module != "Pose6D" && li.from.size() != 1) fail(i, li.module + " takes one input");
    layers_.push_back(register_module(std::to_string(i), layer));
    info_.push_back(li);
    ch.push_back(c2);
  }
  if (info_.empty() || info_.back().module != "Pose6D") throw Failure(where + ": the last layer must be Pose6D");
  keep_.assign(layers_.size(), false);
  for (size_t i = 1; i < info_.size(); ++i)
    for (int f : info_[i].from) keep_[static_cast<size_t>(f)] = true;
}

HeadOutput Yk6dNetImpl::forward(const torch::Tensor& images) {
  const torch::Tensor x = images.contiguous(memory_format_);  // a no-op when the caller laid it out so
  std::vector<torch::Tensor> outs(layers_.size());  // kept only where a later layer reads them
  for (size_t i = 0; i + 1 < layers_.size(); ++i) {
    std::vector<torch::Tensor> in;
    for (int f : info_[i].from) in.push_back(i == 0 ? x : outs[static_cast<size_t>(f)]);
    auto y = layers_[i]->forward(in);
    if (keep_[i]) outs[i] = std::move(y);
  }
  std::vector<torch::Tensor> levels;
  for (int f : info_.back().from) levels.push_back(outs[static_cast<size_t>(f)]);
  return std::static_pointer_cast<Pose6DHead>(layers_.back())->run(levels);
}

void Yk6dNetImpl::setMemoryFormat(torch::MemoryFormat format) {
  memory_format_ = format;
  torch::NoGradGuard ng;
  for (auto& p : parameters())
    if (p.dim() == 4) p.set_data(p.contiguous(format));  // the same values; an optimiser built after this follows
}

torch::MemoryFormat memoryFormatFor(const std::string& setting, const torch::Device& device) {
  const bool channels_last = setting == "channels-last" || (setting == "auto" && device.is_cpu());
  return channels_last ? torch::MemoryFormat::ChannelsLast : torch::MemoryFormat::Contiguous;
}

std::string weightLayout(Yk6dNet& net) {
  for (const auto& p : net->parameters())
    if (p.dim() == 4 && p.size(2) > 1)  // a 1x1 kernel is contiguous in both layouts
      return !p.is_contiguous() && p.is_contiguous(torch::MemoryFormat::ChannelsLast) ? "channels-last" : "contiguous";
  return "contiguous";
}

void Yk6dNetImpl::fuse() {
  eval();
  for (const auto& m : modules(/*include_self=*/false))
    if (auto* c = m->as<ConvImpl>()) c->fuse();
  std::static_pointer_cast<Pose6DHead>(layers_.back())->fuseStems();
}

int Yk6dNetImpl::headWidth(const std::string& branch) const {
  return std::static_pointer_cast<Pose6DHead>(layers_.back())->width(branch);
}

HeadValues Yk6dNetImpl::emit(GraphEmitter& g, const Value& images) const {
  std::vector<Value> outs(layers_.size());
  for (size_t i = 0; i + 1 < layers_.size(); ++i) {
    std::vector<Value> in;
    for (int f : info_[i].from) in.push_back(i == 0 ? images : outs[static_cast<size_t>(f)]);
    outs[i] = layers_[i]->emit(g, in);
  }
  std::vector<Value> levels;
  for (int f : info_.back().from) levels.push_back(outs[static_cast<size_t>(f)]);
  return std::static_pointer_cast<Pose6DHead>(layers_.back())->emitHead(g, levels);
}

std::pair<torch::Tensor, torch::Tensor> makeAnchors(const std::vector<std::pair<std::int64_t, std::int64_t>>& level_hw,
                                                    const torch::TensorOptions& opts) {
  std::vector<torch::Tensor> anchors, strides;
  for (size_t l = 0; l < level_hw.size(); ++l) {
    const auto [H, W] = level_hw[l];
    auto sx = torch::arange(W, opts) + 0.5;
    auto sy = torch::arange(H, opts) + 0.5;
    auto grid = torch::meshgrid({sy, sx}, "ij");
    anchors.push_back(torch::stack({grid[1].reshape(-1), grid[0].reshape(-1)}, 1));
    strides.push_back(torch::full({H * W, 1}, static_cast<double>(kStrides[l]), opts));
  }
  return {torch::cat(anchors, 0), torch::cat(strides, 0)};
}

std::string Yk6dNetImpl::describe() const {
  std::ostringstream os;
  char buf[256];
  std::snprintf(buf, sizeof buf, "%4s %12s %3s %10s  %-10s %s\n", "", "from", "n", "params", "module", "arguments");
  os << buf;
  for (size_t i = 0; i < layers_.size(); ++i) {
    std::int64_t p = 0;
    for (const auto& t : layers_[i]->parameters()) p += t.numel();
    std::string from;
    for (int f : info_[i].from) from += (from.empty() ? "" : ",") + std::to_string(f);
    std::snprintf(buf, sizeof buf, "%4zu %12s %3d %10lld  %-10s %s\n", i, from.c_str(), info_[i].repeats,
                  static_cast<long long>(p), info_[i].module.c_str(), info_[i].args.c_str());
    os << buf;
  }
  return os.str();
}

ModelSummary summarize(Yk6dNet& net, int imgsz) {
  ModelSummary s;
  for (const auto& p : net->parameters()) {
    s.parameters += p.numel();
    if (p.requires_grad()) s.gradients += p.numel();
  }
  s.layers = static_cast<int>(net->modules(/*include_self=*/false).size());
  const bool was_training = net->is_training();
  net->eval();
  double macs = 0;
  {
    torch::NoGradGuard ng;
    g_macs = &macs;
    try {
      net->forward(torch::zeros({1, 3, imgsz, imgsz}, net->parameters().front().options()));
    } catch (...) {
      g_macs = nullptr;
      throw;
    }
    g_macs = nullptr;
  }
  net->train(was_training);
  s.gflops = 2.0 * macs / 1e9;
  return s;
}

}  // namespace yk6d::trainer
