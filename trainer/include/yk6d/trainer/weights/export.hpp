// ONNX export of a trained network (up to the raw head outputs; decoding stays in C++, decode.hpp) and the
// same file run through OpenCV's DNN module. Tensors, shapes and metadata: docs/deploy.md.
#pragma once

#include <memory>
#include <string>

#include "yk6d/core/result.hpp"
#include "yk6d/trainer/weights/checkpoint.hpp"

namespace yk6d::trainer {

// Input and output names of the exported graph.
inline constexpr const char* kOnnxInput = "images";  // (1, 3, S, S) float, RGB in [0, 1], letterboxed (grey 114)
inline constexpr const char* kOnnxOutputs[] = {"box", "cls", "rot", "depth", "kp"};  // (1, A, 64 | nc | 9 | 1 | 27)

// Writes `net` (BatchNorm folded, eval statistics) for a static input of imgsz x imgsz (0: the training size),
// ONNX opset 12, checked with onnx::checker, atomically. metadata_props: yk6d_version, imgsz, strides, names
// (JSON obj_id -> name), obj_ids, d_min / d_max (m), rot_frame, depth_norm, f_ref, score_threshold, and
// yk6d_meta (the checkpoint's meta YAML, which decoding reads back).
Result<bool> exportOnnx(LoadedNet& net, const std::string& path, int imgsz = 0);

// `net` in LibTorch against the export at `onnx` in OpenCV DNN on one random input: the largest difference of
// any output relative to that output's largest value (trained logits run to tens). `export` refuses over 1e-3.
Result<double> exportDifference(LoadedNet& net, const std::string& onnx);

// An export's checkpoint meta (its yk6d_meta; imgsz the static input side) without loading the network.
Result<CheckpointMeta> readOnnxMeta(const std::string& path);

// The default path of the export: the weights' path with .onnx for its extension (as Ultralytics).
std::string defaultOnnxPath(const std::string& weights);

// An exported file in OpenCV DNN: forward() gives the same HeadOutput as Yk6dNet::forward (anchors and
// strides rebuilt for the input size).
class OnnxNet {
 public:
  static Result<OnnxNet> load(const std::string& path);
  const CheckpointMeta& meta() const;
  int imgsz() const;  // the static input side
  HeadOutput forward(const torch::Tensor& images);  // (B, 3, S, S): one DNN call per image

  OnnxNet(OnnxNet&&) noexcept;
  OnnxNet& operator=(OnnxNet&&) noexcept;
  ~OnnxNet();

 private:
  struct Impl;
  explicit OnnxNet(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace yk6d::trainer
