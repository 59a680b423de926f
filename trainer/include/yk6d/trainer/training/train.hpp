// Training: runs/train/<name>/{args.yaml, results.csv, results.png, weights/{init,last,best}.pt, val_pred.jpg}.
// Checkpoints at every epoch end; --resume continues exactly from the last one. The data is a weighted mix of
// the generator's stream and BOP splits (sources.hpp); validation scores with scorePoses (evaluate.hpp).
#pragma once

#include <string>
#include <vector>

#include "yk6d/core/memory.hpp"
#include "yk6d/core/result.hpp"
#include "yk6d/trainer/training/config.hpp"
#include "yk6d/eval/evaluate.hpp"

namespace yk6d::trainer {

struct TrainResult {
  std::string run_dir;
  int epochs_done = 0;
  double best_fitness = 0;
  double first_loss = 0;             // total loss of this call's first step (before it changed the weights)
  std::string memory_format;         // the trained convolution weights' layout: "channels-last" or "contiguous"
  double last_loss = 0;              // mean total loss (per image) of the last epoch
  std::vector<double> epoch_losses;  // mean total loss of each epoch run in this call
  // Validation of the last epoch.
  double add_s_01d = 0, rot_err_med_deg = 180, trans_err_med_mm = 0;
  eval::EvalReport val;
  // Where this call's training steps spent their time (seconds; bench train). data: waiting for samples
  // (prefetched on loader threads); targets: letterbox + labels (makeBatch); loss includes assignment.
  struct StepTimes {
    double data = 0, targets = 0, forward = 0, assignment = 0, loss = 0, backward = 0;
    double optimizer = 0;  // the gradient clip, the optimiser step and the EMA update
    double allreduce = 0;  // data-parallel: the collectives (normalisers, loss, gradients), inside loss and backward
    std::int64_t steps = 0, images = 0;
    double total() const { return data + targets + forward + loss + backward + optimizer; }
  } times;
  MemoryTrace memory;  // resident memory after 1000 training images and at the end (soak: bench train)
};

// Test hooks: faults and traces a test asks for. The CLI fills them from YK6D_FAULT_NAN_LOSS_AT and
// YK6D_STEP_LOSSES (trainHooksFromEnvironment), so that shell tests and data-parallel ranks can set them too.
struct TrainHooks {
  std::int64_t nan_loss_at = -1;  // this iteration's loss is made NaN: how a run's clean stop is tested (-1: never)
  std::string step_losses;        // rank 0 appends each step's total loss to this file ("": none)
};
TrainHooks trainHooksFromEnvironment();

Result<TrainResult> train(const TrainConfig& cfg, const TrainHooks& hooks = {});
// Continues a run from its weights/last.pt; `overrides` may change keys that do not alter the run (epochs, time).
Result<TrainResult> resumeTraining(const std::string& last_pt, const std::vector<std::string>& overrides = {},
                                   const TrainHooks& hooks = {});

// PROJECT/NAME, or (unless exist_ok) PROJECT/NAME2, NAME3, ... when taken: Ultralytics' run folders.
std::string newRunDir(const std::string& project, const std::string& name, bool exist_ok = false);

}  // namespace yk6d::trainer
