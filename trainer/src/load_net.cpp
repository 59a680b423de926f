// loadNet: a trained network from either of its files. The one place that knows both formats, so that the
// checkpoint code and the ONNX export need not include each other.
#include "yk6d/trainer/load_net.hpp"

#include <filesystem>

#include "yk6d/trainer/export.hpp"

namespace fs = std::filesystem;

namespace yk6d::trainer {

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
