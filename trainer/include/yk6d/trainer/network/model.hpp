// The Yolo-Key-6D network: YOLO11 backbone + PAN neck built from a YAML in the Ultralytics style, and the 6D
// head on P3-P5 (box DFL + class, rotation 9D, depth sigma, 9 keypoints).
//
//   ModelSpec spec = loadModelSpec("yk6d11n.yaml", /*nc=*/1).take();
//   Yk6dNet net(spec);
//   HeadOutput out = net->forward(images);   // images: (B, 3, H, W) float RGB in [0, 1], H, W multiples of 32
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"
#include "yk6d/trainer/network/graph.hpp"
#include "yk6d/trainer/network/strides.hpp"

namespace yk6d::trainer {

// A parsed model YAML with one scale chosen.
struct ModelSpec {
  std::string name;          // e.g. "yk6d11n"
  std::string yaml_text;     // the YAML as read (stored in checkpoints)
  std::string source;        // the file it came from ("" when rebuilt from a checkpoint), for error messages
  std::string scale;         // n, s, m ...
  double depth_multiple = 1.0, width_multiple = 1.0;
  int max_channels = 1024;
  int nc = 1;                // classes
  bool keypoints = true;     // keypoint head on
  int reg_max = 16;          // DFL bins
  int rot_ch = 0;            // rotation branch's hidden channels (0 = max(P3 channels / 4, 9), as depth and keypoints)
  int depth_ch = 0;          // depth (sigma) branch's hidden channels (0 = max(P3 channels / 4, 1): 16 for scale n)
};

// `cfg`: a YAML path, or a bundled name ("yk6d11n", "yk6d11s.yaml"); the scale letter follows "yk6d11" in the
// file name, or `scale` when given. `nc` > 0 overrides the YAML's nc; `keypoints` (0/1) overrides kpt.
Result<ModelSpec> loadModelSpec(const std::string& cfg, int nc = 0, const std::string& scale = "", int keypoints = -1);
// The same from YAML text (checkpoints carry it).
Result<ModelSpec> parseModelSpec(const std::string& yaml_text, const std::string& name, const std::string& scale,
                                 int nc = 0, int keypoints = -1);
// `spec` with the rotation branch `rot_ch` wide: its YAML text's rot_ch line is rewritten (or added), so checkpoints,
// which carry the text, rebuild the same network. Train key rot_ch (configs/train.yaml).
Result<ModelSpec> withRotationWidth(const ModelSpec& spec, int rot_ch);
// The same for any head branch width key of the model YAML: "rot_ch" or "depth_ch" (train keys of the same names).
Result<ModelSpec> withHeadWidth(const ModelSpec& spec, const std::string& key, int channels);

// Raw head outputs, anchors flattened over P3, P4, P5 (A = sum of H_l W_l).
struct HeadOutput {
  torch::Tensor box;      // (B, A, 4 reg_max) DFL logits of the distances to the box sides (left, top, right, bottom)
  torch::Tensor cls;      // (B, A, nc) class logits
  torch::Tensor rot;      // (B, A, 9) rotation, row-major 3x3 before the SVD projection
  torch::Tensor depth;    // (B, A, 1) sigma logit (sigma = sigmoid)
  torch::Tensor kp;       // (B, A, 27) keypoints: per keypoint dx, dy (grid units / 2 from the cell) and
                          // visibility logit; undefined when the keypoint head is off
  torch::Tensor anchors;  // (A, 2) cell centres in grid units (x + 0.5, y + 0.5)
  torch::Tensor strides;  // (A, 1) pixels per grid unit
};

class LayerImpl;

// Anchor centres (A, 2; grid units, x + 0.5, y + 0.5) and strides (A, 1) of levels with these (H, W), P3 first.
std::pair<torch::Tensor, torch::Tensor> makeAnchors(const std::vector<std::pair<std::int64_t, std::int64_t>>& level_hw,
                                                    const torch::TensorOptions& opts);

class Yk6dNetImpl : public torch::nn::Module {
 public:
  explicit Yk6dNetImpl(const ModelSpec& spec);
  HeadOutput forward(const torch::Tensor& images);
  // Lays the convolution weights out in `format` and makes forward() hand the first layer its input so.
  // Channels-last is what oneDNN's NHWC kernels read on the CPU, without a reorder around every convolution
  // (docs/deploy.md; training and inference). Outputs equal the contiguous layout's to float rounding.
  void setMemoryFormat(torch::MemoryFormat format);
  torch::MemoryFormat memoryFormat() const { return memory_format_; }
  // Inference only: eval mode, every convolution runs with its BatchNorm folded in, and per level the head
  // branches' first convolutions run as one (the parameters, and so checkpoints, are left alone). Training
  // after fuse() would not update what runs.
  void fuse();
  // The same network as plain operators (BatchNorm folded, eval statistics) for a static input `images`
  // (1, 3, S, S): what the ONNX export writes.
  HeadValues emit(GraphEmitter& g, const Value& images) const;
  const ModelSpec& spec() const { return spec_; }
  // Hidden channels of a head branch ("box", "rot", "depth", "kp") as built (rot_ch / depth_ch resolved); 0 when absent.
  int headWidth(const std::string& branch) const;
  // One line per layer: index, from, repeats, params, module, args (as Ultralytics prints it).
  std::string describe() const;

 private:
  struct LayerInfo {
    std::vector<int> from;
    int repeats = 1;
    std::string module, args;
  };
  void build();  // layers from spec_.yaml_text (YAML errors become Failure naming the config)
  ModelSpec spec_;
  std::vector<std::shared_ptr<LayerImpl>> layers_;
  std::vector<LayerInfo> info_;
  std::vector<bool> keep_;  // outputs referenced by later layers
  torch::MemoryFormat memory_format_ = torch::MemoryFormat::Contiguous;
};
TORCH_MODULE(Yk6dNet);

// The layout a memory_format setting asks for on `device`: "auto" (channels-last on the CPU, contiguous on a
// GPU), "channels-last" or "contiguous" (train's key, bench infer's --memory-format).
torch::MemoryFormat memoryFormatFor(const std::string& setting, const torch::Device& device);
// "channels-last" when the network's first spatial convolution weight really is NHWC, else "contiguous".
std::string weightLayout(Yk6dNet& net);

struct ModelSummary {
  std::int64_t parameters = 0;
  std::int64_t gradients = 0;   // trainable parameters
  int layers = 0;
  double gflops = 0;            // 2 x multiply-adds of every convolution at imgsz x imgsz (as Ultralytics)
};
ModelSummary summarize(Yk6dNet& net, int imgsz = 640);

// The bundled configs/models folder (compiled in) or $YK6D_CONFIGS/models.
std::string bundledModelsDir();

}  // namespace yk6d::trainer
