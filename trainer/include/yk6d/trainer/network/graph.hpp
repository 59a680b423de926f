// The network described as a static graph of plain operators, for export (ONNX: trainer/weights/export.hpp). Each
// module of model.cpp emits the operators its forward() runs, with BatchNorm folded into the convolutions,
// into a GraphEmitter; shapes are static (batch 1, one input size), so every Value carries its shape.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <torch/torch.h>

namespace yk6d::trainer {

struct Value {
  std::string name;                // the tensor's name in the graph
  std::vector<std::int64_t> shape;  // static shape
};

class GraphEmitter {
 public:
  virtual ~GraphEmitter() = default;
  // 2D convolution, NCHW: weight (c2, c1 / groups, k, k) and bias (c2), float.
  virtual Value conv(const Value& x, const torch::Tensor& weight, const torch::Tensor& bias, int stride, int pad, int groups) = 0;
  virtual Value silu(const Value& x) = 0;  // x sigmoid(x)
  virtual Value add(const Value& a, const Value& b) = 0;
  virtual Value scale(const Value& x, double s) = 0;  // x s
  virtual Value concat(const std::vector<Value>& xs, int axis) = 0;
  virtual std::vector<Value> split(const Value& x, int axis, const std::vector<std::int64_t>& sizes) = 0;
  virtual Value maxPool(const Value& x, int k, int stride, int pad) = 0;
  virtual Value upsampleNearest(const Value& x, int factor) = 0;
  virtual Value reshape(const Value& x, const std::vector<std::int64_t>& shape) = 0;  // a full static shape
  virtual Value transpose(const Value& x, const std::vector<std::int64_t>& perm) = 0;
  virtual Value matmul(const Value& a, const Value& b) = 0;  // batched over the leading axes
  virtual Value softmax(const Value& x) = 0;                 // over the last axis
  // Names a value as a graph output.
  virtual void output(const Value& x, const std::string& name) = 0;
};

// The head's outputs as the graph ends them: (1, A, C) per kind, anchors over P3, P4, P5 as HeadOutput.
struct HeadValues {
  Value box, cls, rot, depth, kp;  // kp.name empty without the keypoint head
};

}  // namespace yk6d::trainer
