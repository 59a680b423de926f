// yk6d train, `info --model` (the network's layers and GFLOPs) and the checkpoint's detection threshold.
#include <nlohmann/json.hpp>

#include <cstdio>
#include <iostream>

#include "commands.hpp"
#include "yk6d/trainer/inference/threads.hpp"
#include "yk6d/trainer/weights/checkpoint.hpp"
#include "yk6d/trainer/weights/load_net.hpp"
#include "yk6d/trainer/network/model.hpp"
#include "yk6d/trainer/training/train.hpp"

namespace yk6d::app {

void printNetworkInfo(const std::string& cfg, int imgsz, int nc, bool json) {
  if (imgsz < 32 || imgsz % trainer::kMaxStride) throw Failure("--imgsz must be a positive multiple of 32");
  if (nc < 1) throw Failure("--nc must be at least 1");
  const trainer::ModelSpec spec = trainer::loadModelSpec(cfg, nc).take();
  trainer::Yk6dNet net(spec);
  const trainer::ModelSummary s = trainer::summarize(net, imgsz);
  if (json) {
    nlohmann::json j{{"name", spec.name},      {"scale", spec.scale}, {"nc", spec.nc},          {"keypoints", spec.keypoints},
                     {"parameters", s.parameters}, {"gradients", s.gradients}, {"layers", s.layers}, {"gflops", s.gflops},
                     {"imgsz", imgsz}};
    std::cout << j.dump(2) << "\n";
    return;
  }
  std::cout << net->describe();
  std::printf("%s summary: %d layers, %lld parameters, %lld gradients, %.1f GFLOPs at %dx%d (nc %d, keypoint head %s)\n", spec.name.c_str(), s.layers,
              static_cast<long long>(s.parameters), static_cast<long long>(s.gradients), s.gflops, imgsz, imgsz, spec.nc,
              spec.keypoints ? "on" : "off");
}

double checkpointConf(const std::string& weights, double conf) {
  if (conf >= 0) return conf;
  return trainer::runScoreThreshold(trainer::readNetMeta(weights).take());
}

void registerTrain(CLI::App& app) {
  auto* cmd = app.add_subcommand("train", "Train Yolo-Key-6D on the generator's stream and/or BOP datasets (runs/train/<name>/)");
  struct Opts {
    std::vector<std::string> overrides, configs;
    std::string resume;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("OVERRIDES", o->overrides, "key=value settings (configs/train.yaml; generator keys as gen.KEY=value)");
  cmd->add_option("--config", o->configs, "Train config YAML (keys of configs/train.yaml); repeat to merge several in order (dataset, recipe)")
      ->allow_extra_args(false);  // one file per --config; what follows is an override
  cmd->add_option("--resume", o->resume, "Continue a run from its weights/last.pt (OVERRIDES may change epochs and time)");
  cmd->callback([o]() {
    trainer::TrainResult r;
    if (!o->resume.empty()) {
      if (!o->configs.empty()) throw Failure("train: --resume takes the run's own config; drop --config");
      r = trainer::resumeTraining(o->resume, o->overrides, trainer::trainHooksFromEnvironment()).take();
    } else {
      const trainer::TrainConfig cfg = trainer::loadTrainConfig(o->configs, o->overrides).take();
      trainer::setTorchThreads(cfg.threads);
      r = trainer::train(cfg, trainer::trainHooksFromEnvironment()).take();
    }
    if (!r.run_dir.empty())  // data-parallel: rank 0's
      std::printf("train: %d epochs done, best fitness %.4f, results in %s (weights/best.pt, weights/last.pt, results.csv, results.png)\n",
                  r.epochs_done, r.best_fitness, r.run_dir.c_str());
  });
}

}  // namespace yk6d::app
