// Opening a trained network: a checkpoint (.pt) or its ONNX export (.onnx, run in OpenCV DNN).
#pragma once

#include <string>

#include "yk6d/core/result.hpp"
#include "yk6d/trainer/weights/checkpoint.hpp"

namespace yk6d::trainer {

// The network and its metadata from `path`; `model_cfg` rebuilds a checkpoint's network from another config
// (not possible for an ONNX export). Inference on the GPU when this LibTorch has one, else channels-last.
Result<LoadedNet> loadNet(const std::string& path, const std::string& model_cfg = "");
// The metadata of either file (readCheckpointMeta reads a .pt only).
Result<CheckpointMeta> readNetMeta(const std::string& path);

}  // namespace yk6d::trainer
