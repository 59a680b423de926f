// A run's network: from the model YAML and the run's width keys, or, when fine-tuning, from the checkpoint it
// starts from (the architecture keys the run does not give take the checkpoint's values).
#pragma once

#include <string>
#include <vector>

#include "yk6d/core/result.hpp"
#include "yk6d/trainer/network/model.hpp"
#include "yk6d/trainer/training/config.hpp"
#include "yk6d/trainer/weights/checkpoint.hpp"

namespace yk6d::trainer {

// Fine-tuning's network (`weights=W`), as Ultralytics' `model=best.pt`: every architecture key the run does not
// give (TrainConfig::given) takes W's value, so the run builds W's network and reads its heads as W did. A key
// given with another value than W's is an error naming both, unless weights_strict=false: then the given value
// stands and the tensors that no longer fit start afresh (loadWeightsForFineTuning).
inline constexpr const char* kArchitectureKeys[] = {"model", "rot_ch", "depth_ch", "kpt", "rot_frame", "depth_norm", "f_ref", "rect"};
struct CheckpointArchitecture {
  TrainConfig cfg;               // the run's config with W's values in the keys it did not give
  bool model_from_checkpoint = true;  // build the network from W's model YAML (false: `model` given, another network)
  std::vector<std::string> adopted, kept;  // "rot_ch 64" taken from W; "rot_ch 16 (W: 64)" given and kept (weights_strict=false)
  std::string summary() const;   // the one line train prints
};
Result<CheckpointArchitecture> adoptCheckpointArchitecture(const TrainConfig& cfg, const CheckpointMeta& ckpt, const std::string& path);
// The network a run builds for `nc` classes: the model YAML carried by `from` (a fine-tuning start or the
// checkpoint a run resumes) or cfg.model, then cfg's kpt, rot_ch and depth_ch.
Result<ModelSpec> runModelSpec(const TrainConfig& cfg, int nc, const CheckpointMeta* from = nullptr);

}  // namespace yk6d::trainer
