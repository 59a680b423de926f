// Checkpoints: the network (and, for training, its EMA and optimiser) plus what is needed to rebuild and use it
// (model YAML, objects, depth range, input size). Written to a temporary file and renamed: never half-written.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"
#include "yk6d/trainer/network/data.hpp"
#include "yk6d/trainer/network/model.hpp"

namespace yk6d::trainer {

// The checkpoint layout this yk6d writes. Bump it when a change means an older yk6d would misread a new file;
// a file with a higher format is refused with both versions named rather than loaded wrongly.
constexpr int kCheckpointFormat = 1;

struct CheckpointMeta {
  int format = kCheckpointFormat;
  std::string yk6d_version;  // the writer's; set when saved (checkpoints before 0.1.0 carry none)
  std::string model_name, model_yaml, scale;
  int nc = 1;
  bool keypoints = true;
  ObjectTable objects;           // class index -> object
  PoseCoding coding;             // rotation frame, sigma <-> t_z
  int imgsz = 640;
  bool rect = false;             // trained on the rect letterbox (BatchOptions::rect); older checkpoints: square
  int epoch = 0;                 // completed epochs
  std::int64_t iteration = 0;    // completed optimiser steps
  int global_batch = 0;          // images per optimiser step over all ranks (batch x world); 0 = unknown (older files)
  std::int64_t ema_updates = 0;
  double best_fitness = -1;
  double score_threshold = -1;   // the score keeping 99% of true detections (predict's default conf); -1 = unknown
  std::string score_calibration; // where score_threshold was measured: "validation (...)" or "calibration (...)"; "" = unknown
  std::string train_args;        // the training config (YAML)
  std::string results_csv;       // results.csv up to this epoch
  std::string run_dir;
};

ModelSpec specOf(const CheckpointMeta& meta);
// Writes the network half of `meta` (model_name, model_yaml, scale, nc, keypoints): specOf then rebuilds spec's network.
void describeNetwork(CheckpointMeta& meta, const ModelSpec& spec);

// The detection threshold a run uses: `conf` when one is given (>= 0), else the checkpoint's calibrated
// score_threshold, else 0.25 (Ultralytics' predict default). predict, eval and the C++ API share it.
inline double runScoreThreshold(const CheckpointMeta& meta, double conf = -1) {
  if (conf >= 0) return conf;
  return meta.score_threshold >= 0 ? meta.score_threshold : 0.25;
}

// `ema` and `optimizer` may be null (best.pt keeps only the EMA weights, as "model").
Result<bool> saveCheckpoint(const std::string& path, const CheckpointMeta& meta, Yk6dNet& model, Yk6dNet* ema,
                            torch::optim::Optimizer* optimizer);

// A .pt checkpoint's meta (readNetMeta, load_net.hpp, also reads a yk6d export's .onnx).
Result<CheckpointMeta> readCheckpointMeta(const std::string& path);
// The meta as the checkpoint stores it (YAML), and back; `path` names the source in errors. The ONNX export
// carries the same text in its metadata.
std::string checkpointMetaYaml(const CheckpointMeta& meta);
Result<CheckpointMeta> parseCheckpointMeta(const std::string& text, const std::string& path);

// Loads the "model" weights into `net`; an error names the first parameter whose name or shape differs.
Result<bool> loadWeights(const std::string& path, Yk6dNet& net, const std::string& which = "model");
Result<bool> loadOptimizer(const std::string& path, torch::optim::Optimizer& optimizer);
// True for last.pt (weights + EMA + optimiser), false for best.pt / init.pt or an unreadable file.
bool hasOptimizerState(const std::string& path);

// Fine-tuning (`weights=`): loads the checkpoint's "model" weights into `net`, whose classes are `objects`.
// Classes are matched by obj_id (class rows are reordered to this run's order). A checkpoint of another
// network (scale, keypoint head) or another class set is an error naming the file, unless strict is false:
// then the class rows of objects the checkpoint lacks, and every tensor whose shape differs, keep their fresh
// initialisation, and `notes` says what was re-initialised. With keep_classes false the class sets need not
// match: every class row keeps its fresh initialisation (the checkpoint's obj_ids name other objects).
struct WeightTransfer {
  int copied = 0;          // tensors copied as they are
  int reordered = 0;       // class tensors whose rows were matched by obj_id
  int reinitialised = 0;   // tensors (or class rows) left at their initial values
  std::vector<std::string> notes;
};
Result<WeightTransfer> loadWeightsForFineTuning(const std::string& path, Yk6dNet& net, const ObjectTable& objects, bool strict,
                                                bool keep_classes = true);

// A network ready for inference from a checkpoint (eval mode; on the GPU when this LibTorch has CUDA and one is visible). `model_cfg` non-empty rebuilds from that config
// instead of the one stored (a mismatch is then an error).
// A file ending in .onnx (yk6d export) runs in OpenCV DNN instead, with the same decoding.
class OnnxNet;
struct LoadedNet {
  CheckpointMeta meta;
  Yk6dNet net{nullptr};           // LibTorch (a .pt checkpoint)
  std::shared_ptr<OnnxNet> onnx;  // or OpenCV DNN (an .onnx export); meta.imgsz is its static input size
  // Raw head outputs for letterboxed images (B, 3, S, S) on the CPU.
  HeadOutput forward(const torch::Tensor& images);
  // Re-lays the weights out in `format` (Yk6dNetImpl::setMemoryFormat; loadNet picks channels-last on the CPU,
  // contiguous on a GPU) and, with `fold`, folds BatchNorm again (LibTorch networks; a no-op for ONNX). fold = false keeps BatchNorm separate, as in training (bench infer --no-fuse).
  void setMemoryFormat(torch::MemoryFormat format, bool fold = true);
};
// loadNet (a .pt or an .onnx file): load_net.hpp.

}  // namespace yk6d::trainer
