// The inference benchmark (`yk6d bench infer`): per input size, the median ms per image of the letterbox and
// input tensor, the network and the heads' decode (DFL, SVD, sigma -> t, NMS) on a 640 x 480 image, with
// predict's rect letterbox and with the square one; and the same network exported to ONNX in OpenCV DNN.
#pragma once

#include <string>
#include <vector>

#include "yk6d/trainer/load_net.hpp"

namespace yk6d::trainer {

// An untrained network of `model_cfg` with one 10 cm cube as its object: what the benches time without weights.
LoadedNet untrainedBenchNet(const std::string& model_cfg);

struct BenchInferOptions {
  std::vector<int> imgsz{640, 320};  // input sides, multiples of 32
  int batch = 1;                     // images per forward pass
  int iters = 20;                    // timed passes, after 3 warm-up passes
  bool onnx = true;                  // also the ONNX export in OpenCV DNN (square input)
  torch::MemoryFormat format = torch::MemoryFormat::ChannelsLast;  // the input's layout (the weights' is set by the caller)
};

struct BenchInferRun {
  int imgsz = 0;
  std::string input, square_input;  // W x H of the network's input: rect (predict's) and square (training's, ONNX's)
  double preprocess_ms = 0, network_ms = 0, postprocess_ms = 0, total_ms = 0;  // rect input, per image
  double square_network_ms = 0, square_total_ms = 0;
  double opencv_dnn_network_ms = -1;  // < 0: not timed
};

// Times `net` as it stands (device, layout and BatchNorm folding are the caller's).
std::vector<BenchInferRun> benchInfer(LoadedNet& net, const BenchInferOptions& opts);

}  // namespace yk6d::trainer
