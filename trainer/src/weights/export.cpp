// ONNX export (GraphEmitter over onnx::ModelProto, libonnx), the exported file in OpenCV DNN, and loadNet
// (load_net.hpp): a trained network from either of its files, here because this file knows both formats (the
// checkpoint code does not include the export).
#include "yk6d/trainer/weights/export.hpp"
#include "yk6d/trainer/weights/load_net.hpp"

#include <onnx/checker.h>
#include <onnx/onnx_pb.h>

#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/dnn.hpp>

#include "yk6d/core/atomic_file.hpp"
#include "yk6d/trainer/network/graph.hpp"
#include "yk6d_version.hpp"

namespace fs = std::filesystem;

namespace yk6d::trainer {

namespace {

constexpr int kOpset = 12;  // Split's sizes and Softmax's axis as attributes; read by OpenCV 4.6 and newer runtimes

class OnnxEmitter : public GraphEmitter {
 public:
  explicit OnnxEmitter(onnx::GraphProto& graph) : g_(graph) {}

  Value input(const std::string& name, const std::vector<std::int64_t>& shape) {
    describe(g_.add_input(), name, shape);
    return {name, shape};
  }

  Value conv(const Value& x, const torch::Tensor& weight, const torch::Tensor& bias, int stride, int pad, int groups) override {
    const std::int64_t k = weight.size(2);
    auto* n = node("Conv", {x.name, floats(weight), floats(bias)});
    ints(n, "kernel_shape", {k, k});
    ints(n, "strides", {stride, stride});
    ints(n, "pads", {pad, pad, pad, pad});
    ints(n, "dilations", {1, 1});
    intAttr(n, "group", groups);
    const std::int64_t h = (x.shape[2] + 2 * pad - k) / stride + 1, w = (x.shape[3] + 2 * pad - k) / stride + 1;
    return out(n, {x.shape[0], weight.size(0), h, w});
  }
  Value silu(const Value& x) override {
    const Value s = out(node("Sigmoid", {x.name}), x.shape);
    return out(node("Mul", {x.name, s.name}), x.shape);
  }
  Value add(const Value& a, const Value& b) override { return out(node("Add", {a.name, b.name}), a.shape); }
  Value scale(const Value& x, double s) override {
    return out(node("Mul", {x.name, floats(torch::full({}, s, torch::kFloat))}), x.shape);
  }
  Value concat(const std::vector<Value>& xs, int axis) override {
    std::vector<std::string> names;
    std::vector<std::int64_t> shape = xs.at(0).shape;
    shape[static_cast<size_t>(axis)] = 0;
    for (const auto& x : xs) {
      names.push_back(x.name);
      shape[static_cast<size_t>(axis)] += x.shape[static_cast<size_t>(axis)];
    }
    auto* n = node("Concat", names);
    intAttr(n, "axis", axis);
    return out(n, shape);
  }
  std::vector<Value> split(const Value& x, int axis, const std::vector<std::int64_t>& sizes) override {
    auto* n = g_.add_node();
    n->set_op_type("Split");
    n->set_name("node" + std::to_string(g_.node_size()));
    n->add_input(x.name);
    intAttr(n, "axis", axis);
    ints(n, "split", sizes);
    std::vector<Value> outs;
    for (std::int64_t s : sizes) {
      Value v{fresh(), x.shape};
      v.shape[static_cast<size_t>(axis)] = s;
      n->add_output(v.name);
      outs.push_back(v);
    }
    return outs;
  }
  Value maxPool(const Value& x, int k, int stride, int pad) override {
    auto* n = node("MaxPool", {x.name});
    ints(n, "kernel_shape", {k, k});
    ints(n, "strides", {stride, stride});
    ints(n, "pads", {pad, pad, pad, pad});
    return out(n, {x.shape[0], x.shape[1], (x.shape[2] + 2 * pad - k) / stride + 1, (x.shape[3] + 2 * pad - k) / stride + 1});
  }
  Value upsampleNearest(const Value& x, int factor) override {
    const float f = static_cast<float>(factor);
    auto* n = node("Resize", {x.name, floats(torch::empty({0}, torch::kFloat)), floats(torch::tensor({1.0f, 1.0f, f, f}))});
    strAttr(n, "mode", "nearest");  // PyTorch's nearest: source index floor(dst / factor)
    strAttr(n, "coordinate_transformation_mode", "asymmetric");
    strAttr(n, "nearest_mode", "floor");
    return out(n, {x.shape[0], x.shape[1], x.shape[2] * factor, x.shape[3] * factor});
  }
  Value reshape(const Value& x, const std::vector<std::int64_t>& shape) override {
    return out(node("Reshape", {x.name, int64s(shape)}), shape);
  }
  Value transpose(const Value& x, const std::vector<std::int64_t>& perm) override {
    auto* n = node("Transpose", {x.name});
    ints(n, "perm", perm);
    std::vector<std::int64_t> shape;
    for (std::int64_t p : perm) shape.push_back(x.shape[static_cast<size_t>(p)]);
    return out(n, shape);
  }
  Value matmul(const Value& a, const Value& b) override {
    std::vector<std::int64_t> shape = a.shape;
    shape.back() = b.shape.back();
    if (a.shape.size() != 4) return out(node("MatMul", {a.name, b.name}), shape);
    // (1, h, n, k) x (1, h, k, m) as one 2D MatMul per head: OpenCV DNN 4.6 multiplies two computed 4D inputs
    // wrongly (the attention's q^T k and v attn^T), which near-uniform attention (a fresh network's) hides; the
    // demo's trained weights exported 0.57 off (tests: ExportMatrix).
    const std::int64_t h = a.shape[1], n = a.shape[2], k = a.shape[3], m = b.shape[3];
    const std::vector<std::int64_t> ones(static_cast<size_t>(h), 1);
    const std::vector<Value> as = h > 1 ? split(a, 1, ones) : std::vector<Value>{a}, bs = h > 1 ? split(b, 1, ones) : std::vector<Value>{b};
    std::vector<Value> ys;
    for (std::int64_t i = 0; i < h; ++i) {
      const Value y = out(node("MatMul", {reshape(as[i], {n, k}).name, reshape(bs[i], {k, m}).name}), {n, m});
      ys.push_back(reshape(y, {1, 1, n, m}));
    }
    return h > 1 ? concat(ys, 1) : ys[0];
  }
  Value softmax(const Value& x) override {
    auto* n = node("Softmax", {x.name});
    intAttr(n, "axis", static_cast<std::int64_t>(x.shape.size()) - 1);  // opset 12: the last axis alone when it is last
    return out(n, x.shape);
  }
  void output(const Value& x, const std::string& name) override {
    auto* n = node("Identity", {x.name});
    n->set_output(0, name);
    describe(g_.add_output(), name, x.shape);
  }

 private:
  std::string fresh() { return "t" + std::to_string(next_++); }
  onnx::NodeProto* node(const std::string& op, const std::vector<std::string>& inputs) {
    auto* n = g_.add_node();
    n->set_op_type(op);
    n->set_name("node" + std::to_string(g_.node_size()));
    for (const auto& i : inputs) n->add_input(i);
    n->add_output(fresh());
    return n;
  }
  static Value out(onnx::NodeProto* n, const std::vector<std::int64_t>& shape) { return {n->output(0), shape}; }
  std::string floats(const torch::Tensor& t_in) {
    const torch::Tensor t = t_in.detach().to(torch::kCPU, torch::kFloat).contiguous();
    auto* init = g_.add_initializer();
    init->set_name(fresh());
    init->set_data_type(onnx::TensorProto::FLOAT);
    for (std::int64_t d : t.sizes()) init->add_dims(d);
    if (t.numel() > 0)
      init->set_raw_data(std::string(reinterpret_cast<const char*>(t.data_ptr<float>()), static_cast<size_t>(t.numel()) * sizeof(float)));
    return init->name();
  }
  std::string int64s(const std::vector<std::int64_t>& v) {
    auto* init = g_.add_initializer();
    init->set_name(fresh());
    init->set_data_type(onnx::TensorProto::INT64);
    init->add_dims(static_cast<std::int64_t>(v.size()));
    for (std::int64_t x : v) init->add_int64_data(x);
    return init->name();
  }
  static void ints(onnx::NodeProto* n, const std::string& name, const std::vector<std::int64_t>& v) {
    auto* a = n->add_attribute();
    a->set_name(name);
    a->set_type(onnx::AttributeProto::INTS);
    for (std::int64_t x : v) a->add_ints(x);
  }
  static void intAttr(onnx::NodeProto* n, const std::string& name, std::int64_t v) {
    auto* a = n->add_attribute();
    a->set_name(name);
    a->set_type(onnx::AttributeProto::INT);
    a->set_i(v);
  }
  static void strAttr(onnx::NodeProto* n, const std::string& name, const std::string& v) {
    auto* a = n->add_attribute();
    a->set_name(name);
    a->set_type(onnx::AttributeProto::STRING);
    a->set_s(v);
  }
  static void describe(onnx::ValueInfoProto* vi, const std::string& name, const std::vector<std::int64_t>& shape) {
    vi->set_name(name);
    auto* tt = vi->mutable_type()->mutable_tensor_type();
    tt->set_elem_type(onnx::TensorProto::FLOAT);
    for (std::int64_t d : shape) tt->mutable_shape()->add_dim()->set_dim_value(d);
  }

  onnx::GraphProto& g_;
  int next_ = 0;
};

void meta(onnx::ModelProto& m, const std::string& key, const std::string& value) {
  auto* p = m.add_metadata_props();
  p->set_key(key);
  p->set_value(value);
}

}  // namespace

std::string defaultOnnxPath(const std::string& weights) { return fs::path(weights).replace_extension(".onnx").string(); }

Result<bool> exportOnnx(LoadedNet& net, const std::string& path, int imgsz_in) {
  if (!net.net) return makeError(path, "export needs a LibTorch checkpoint (.pt), not an ONNX file");
  const int imgsz = imgsz_in > 0 ? imgsz_in : net.meta.imgsz;
  if (imgsz < 64 || imgsz % kMaxStride != 0) return makeError("--imgsz " + std::to_string(imgsz) + ": need a multiple of 32, at least 64");
  onnx::ModelProto model;
  model.set_ir_version(7);  // ONNX 1.7+ reads it (opset 12)
  model.set_producer_name("yk6d");
  model.set_producer_version(kYk6dVersion);
  auto* opset = model.add_opset_import();
  opset->set_domain("");
  opset->set_version(kOpset);
  auto* graph = model.mutable_graph();
  graph->set_name(net.meta.model_name);
  OnnxEmitter g(*graph);
  HeadValues head;
  try {
    torch::NoGradGuard ng;
    const Value images = g.input(kOnnxInput, {1, 3, imgsz, imgsz});
    head = net.net->emit(g, images);
  } catch (const std::exception& e) {
    return makeError(path, std::string("cannot export: ") + e.what());
  }
  g.output(head.box, "box");
  g.output(head.cls, "cls");
  g.output(head.rot, "rot");
  g.output(head.depth, "depth");
  if (!head.kp.name.empty()) g.output(head.kp, "kp");

  nlohmann::ordered_json names = nlohmann::ordered_json::object(), ids = nlohmann::ordered_json::array();
  for (const auto& o : net.meta.objects.objects) {
    names[std::to_string(o.obj_id)] = o.name;
    ids.push_back(o.obj_id);
  }
  CheckpointMeta m = net.meta;
  m.imgsz = imgsz;
  m.rect = false;  // a static imgsz x imgsz input, whatever the training letterbox was
  m.results_csv.clear();  // training history: not needed to decode
  meta(model, "yk6d_version", kYk6dVersion);
  meta(model, "imgsz", std::to_string(imgsz));
  meta(model, "strides", nlohmann::json(std::vector<int>(std::begin(kStrides), std::end(kStrides))).dump());
  meta(model, "names", names.dump());
  meta(model, "obj_ids", ids.dump());
  meta(model, "d_min", std::to_string(m.coding.depth.d_min));
  meta(model, "d_max", std::to_string(m.coding.depth.d_max));
  meta(model, "rot_frame", toString(m.coding.rot_frame));
  meta(model, "depth_norm", toString(m.coding.depth_norm));
  meta(model, "f_ref", std::to_string(m.coding.f_ref));
  meta(model, "score_threshold", std::to_string(m.score_threshold));
  meta(model, "yk6d_meta", checkpointMetaYaml(m));
  try {
    onnx::checker::check_model(model);
  } catch (const std::exception& e) {
    return makeError(path, std::string("the exported graph fails onnx::checker: ") + e.what());
  }
  std::string bytes;
  if (!model.SerializeToString(&bytes)) return makeError(path, "cannot serialise the ONNX model");
  return writeTextAtomic(path, bytes);
}

// ------------------------------------------------------------------------------------------------ OpenCV DNN

struct OnnxNet::Impl {
  CheckpointMeta meta;
  cv::dnn::Net net;
  std::vector<std::string> outputs;
  int imgsz = 0;
};

OnnxNet::OnnxNet(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
OnnxNet::OnnxNet(OnnxNet&&) noexcept = default;
OnnxNet& OnnxNet::operator=(OnnxNet&&) noexcept = default;
OnnxNet::~OnnxNet() = default;

namespace {

// The file's model and its yk6d meta, checked: an export of this yk6d with a (1, 3, S, S) input.
Result<CheckpointMeta> parseOnnx(const std::string& path, onnx::ModelProto& model) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return makeError(path, "cannot read");
  if (!model.ParseFromIstream(&in)) return makeError(path, "not an ONNX file");
  std::optional<CheckpointMeta> meta;
  for (const auto& p : model.metadata_props())
    if (p.key() == "yk6d_meta") {
      auto m = parseCheckpointMeta(p.value(), path);
      if (!m) return Error{m.error()};
      meta = std::move(m).take();
    }
  if (!meta) return makeError(path, "no yk6d_meta in the ONNX metadata (not exported by yk6d export)");
  if (model.graph().input_size() < 1) return makeError(path, "the graph has no input");
  const auto& dims = model.graph().input(0).type().tensor_type().shape();
  if (dims.dim_size() != 4 || dims.dim(2).dim_value() != dims.dim(3).dim_value()) return makeError(path, "input is not (1, 3, S, S)");
  meta->imgsz = static_cast<int>(dims.dim(2).dim_value());
  return *meta;
}

}  // namespace

Result<CheckpointMeta> readOnnxMeta(const std::string& path) {
  onnx::ModelProto model;
  return parseOnnx(path, model);
}

Result<OnnxNet> OnnxNet::load(const std::string& path) {
  onnx::ModelProto model;
  auto meta = parseOnnx(path, model);
  if (!meta) return Error{meta.error()};
  auto impl = std::make_unique<Impl>();
  impl->meta = std::move(meta).take();
  impl->imgsz = impl->meta.imgsz;
  for (const auto& o : model.graph().output()) impl->outputs.push_back(o.name());
  try {
    impl->net = cv::dnn::readNetFromONNX(path);
    impl->net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    impl->net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  } catch (const cv::Exception& e) {
    return makeError(path, std::string("OpenCV DNN cannot read it: ") + e.what());
  }
  return OnnxNet(std::move(impl));
}

const CheckpointMeta& OnnxNet::meta() const { return impl_->meta; }
int OnnxNet::imgsz() const { return impl_->imgsz; }

HeadOutput OnnxNet::forward(const torch::Tensor& images_in) {
  const torch::Tensor images = images_in.to(torch::kCPU, torch::kFloat).contiguous();
  const std::int64_t B = images.size(0), S = images.size(2);
  if (S != impl_->imgsz || images.size(3) != S) throw Failure("OnnxNet: input must be " + std::to_string(impl_->imgsz) + " square");
  std::vector<std::vector<torch::Tensor>> per(impl_->outputs.size());
  for (std::int64_t b = 0; b < B; ++b) {
    const int sizes[4] = {1, 3, static_cast<int>(S), static_cast<int>(S)};
    const cv::Mat blob(4, sizes, CV_32F, images[b].data_ptr<float>());
    impl_->net.setInput(blob, kOnnxInput);
    std::vector<cv::Mat> outs;
    impl_->net.forward(outs, impl_->outputs);
    for (size_t k = 0; k < outs.size(); ++k) {
      cv::Mat& o = outs[k];
      std::vector<std::int64_t> shape(o.size.p, o.size.p + o.dims);
      per[k].push_back(torch::from_blob(o.ptr<float>(), shape, torch::kFloat).clone());
    }
  }
  HeadOutput h;
  for (size_t k = 0; k < impl_->outputs.size(); ++k) {
    torch::Tensor t = torch::cat(per[k], 0);
    const std::string& n = impl_->outputs[k];
    if (n == "box") h.box = t;
    else if (n == "cls") h.cls = t;
    else if (n == "rot") h.rot = t;
    else if (n == "depth") h.depth = t;
    else if (n == "kp") h.kp = t;
  }
  std::vector<std::pair<std::int64_t, std::int64_t>> hw;
  for (int s : kStrides) hw.emplace_back(S / s, S / s);
  std::tie(h.anchors, h.strides) = makeAnchors(hw, torch::TensorOptions().dtype(torch::kFloat));
  return h;
}

Result<double> exportDifference(LoadedNet& net, const std::string& onnx) {
  auto back = OnnxNet::load(onnx);
  if (!back) return Error{back.error()};
  torch::NoGradGuard ng;
  const int s = back->imgsz();
  const torch::Tensor x = torch::rand({1, 3, s, s}, torch::TensorOptions().dtype(torch::kFloat));
  const HeadOutput a = net.forward(x), b = back->forward(x);
  double max_diff = 0;
  const std::vector<std::pair<torch::Tensor, torch::Tensor>> pairs{{a.box, b.box}, {a.cls, b.cls}, {a.rot, b.rot}, {a.depth, b.depth}, {a.kp, b.kp}};
  for (const auto& [ta, tb] : pairs)
    if (ta.defined()) max_diff = std::max(max_diff, (ta - tb).abs().max().item<double>() / std::max(1.0, ta.abs().max().item<double>()));
  return max_diff;
}

// ------------------------------------------------------------------------------------------------ loadNet (load_net.hpp)
Result<CheckpointMeta> readNetMeta(const std::string& path) {
  return fs::path(path).extension() == ".onnx" ? readOnnxMeta(path) : readCheckpointMeta(path);
}

// LoadedNet's (checkpoint.hpp) forward lives here: it runs either format.
HeadOutput LoadedNet::forward(const torch::Tensor& images) {
  if (onnx) return onnx->forward(images);
  const auto device = net->parameters().front().device();
  HeadOutput out = net->forward(images.to(device));  // forward() lays the input out as the weights
  if (device.is_cuda()) {  // decoding runs on the CPU
    for (torch::Tensor* t : {&out.box, &out.cls, &out.rot, &out.depth, &out.kp, &out.anchors, &out.strides})
      if (t->defined()) *t = t->cpu();
  }
  return out;
}

Result<LoadedNet> loadNet(const std::string& path, const std::string& model_cfg) {
  if (fs::path(path).extension() == ".onnx") {
    if (!model_cfg.empty()) return makeError(path, "--model cannot rebuild an ONNX export");
    auto o = OnnxNet::load(path);
    if (!o) return Error{o.error()};
    LoadedNet ln;
    ln.onnx = std::make_shared<OnnxNet>(std::move(o).take());
    ln.meta = ln.onnx->meta();
    ln.meta.imgsz = ln.onnx->imgsz();
    return ln;
  }
  auto meta = readCheckpointMeta(path);
  if (!meta) return Error{meta.error()};
  LoadedNet ln;
  ln.meta = std::move(meta).take();
  ModelSpec spec;
  if (!model_cfg.empty()) {
    auto s = loadModelSpec(model_cfg, ln.meta.nc, "", ln.meta.keypoints ? 1 : 0);
    if (!s) return Error{s.error()};
    spec = std::move(s).take();
  } else {
    try {
      spec = specOf(ln.meta);
    } catch (const Failure& f) {
      return makeError(path, f.what());
    }
  }
  try {
    ln.net = Yk6dNet(spec);
  } catch (const std::exception& e) {
    return makeError(path, e.what());
  }
  if (auto r = loadWeights(path, ln.net, "model"); !r) return Error{r.error()};
  const bool cuda = torch::cuda::is_available();
  if (cuda) ln.net->to(torch::kCUDA);  // inference on the GPU when this LibTorch has one
  ln.setMemoryFormat(cuda ? torch::MemoryFormat::Contiguous : torch::MemoryFormat::ChannelsLast);
  return ln;
}

}  // namespace yk6d::trainer
