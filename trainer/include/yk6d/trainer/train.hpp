// Training on the generator's stream: runs/train/<name>/{args.yaml, results.csv, results.png, weights/last.pt,
// weights/best.pt, val_pred.jpg}. Checkpoints at every epoch end; --resume continues exactly from the last one.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"

namespace yk6d::trainer {

// configs/train.yaml as key -> value text (flat), plus generator overrides (gen.KEY=value without "gen.").
struct TrainConfig {
  std::map<std::string, std::string> values;
  std::vector<std::string> gen_overrides;

  std::string str(const std::string& key) const;
  double num(const std::string& key) const;
  int integer(const std::string& key) const;
  bool flag(const std::string& key) const;
  std::string yaml() const;  // args.yaml
};

// Defaults from the bundled configs/train.yaml, then `file` (if not empty), then key=value overrides.
Result<TrainConfig> loadTrainConfig(const std::string& file, const std::vector<std::string>& overrides);

struct TrainResult {
  std::string run_dir;
  int epochs_done = 0;
  double best_fitness = 0;
  double last_loss = 0;       // mean total loss (per image) of the last epoch
  std::vector<double> epoch_losses;  // mean total loss of each epoch run in this call
  // Validation of the last epoch.
  double add_s_01d = 0, rot_err_med_deg = 180, trans_err_med_mm = 0;
};

Result<TrainResult> train(const TrainConfig& cfg);
// Continues a run from its weights/last.pt; `overrides` may change keys that do not alter the run (epochs, time).
Result<TrainResult> resumeTraining(const std::string& last_pt, const std::vector<std::string>& overrides = {});

// PROJECT/NAME, or (unless exist_ok) PROJECT/NAME2, NAME3, ... when taken: Ultralytics' run folders.
std::string newRunDir(const std::string& project, const std::string& name, bool exist_ok = false);

// Sets the LibTorch thread counts once (0 = cores). LibTorch here defaults to one thread.
void setTorchThreads(int threads);

}  // namespace yk6d::trainer
