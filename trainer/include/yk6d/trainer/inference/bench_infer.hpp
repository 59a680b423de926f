// The inference benchmark (`yk6d bench infer`): per input size, the median ms per image of the letterbox and
// input tensor, the network and the heads' decode (DFL, SVD, sigma -> t, NMS) on a 640 x 480 image, with
// predict's rect letterbox and with the square one; and the same network exported to ONNX in OpenCV DNN.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "yk6d/core/result.hpp"
#include "yk6d/trainer/weights/load_net.hpp"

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

// Moves `net` to `device` (auto: CUDA when this LibTorch has it and a GPU is visible, else cpu; or cpu, cuda)
// in eval mode and `memory_format` (auto, contiguous, channels-last), BatchNorm folded when `fold`. An error
// when cuda is asked for and there is none.
struct BenchPlacement {
  std::string device;          // "cpu", "cuda"
  torch::MemoryFormat format;  // the weights' layout, which the input should share (BenchInferOptions::format)
};
Result<BenchPlacement> placeBenchNet(LoadedNet& net, const std::string& device, const std::string& memory_format, bool fold);

// The network alone on `bgr` letterboxed as predict does (rect when the checkpoint was trained so): the median
// ms of `iters` passes after 3 warm-up ones. `input` gets the tensor's W x H.
double networkMs(LoadedNet& net, const cv::Mat& bgr, int imgsz, int iters, std::string* input = nullptr);

// The machine's float GEMM rate (GFLOP/s): 1024 x 1024 matmuls for about `seconds`, one loop on each of
// torchThreads() threads at once.
double gemmPeakGflops(double seconds);

}  // namespace yk6d::trainer
