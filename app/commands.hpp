// Subcommand registration. Each register function adds one subcommand to the app and sets its callback;
// callbacks throw yk6d::Failure on bad input, which main() turns into "error: ..." and exit code 2.
#pragma once

#include <CLI/CLI.hpp>
#include <optional>

namespace yk6d::app {

void registerInfo(CLI::App& app);
void registerRender(CLI::App& app);
void registerBench(CLI::App& app);
void registerGenerate(CLI::App& app);
void registerCheckLabels(CLI::App& app);
void registerEval(CLI::App& app);
void registerTrain(CLI::App& app);
void registerPredict(CLI::App& app);
void registerExport(CLI::App& app);  // cmd_train.cpp
void registerLaunch(CLI::App& app);  // local data-parallel ranks
void registerBoard(CLI::App& app);
void registerCalibrate(CLI::App& app);
void registerAnnotate(CLI::App& app);

// `yk6d bench infer`: network forward latency and images/s (cmd_train.cpp).
void registerBenchNetwork(CLI::App& bench);
void registerBenchData(CLI::App& bench);
void registerBenchTrain(CLI::App& bench);
void registerBenchPredict(CLI::App& bench);  // cmd_bench_predict.cpp
}  // namespace yk6d::app

namespace yk6d::trainer {
struct LoadedNet;
}

namespace yk6d::app {
// `yk6d info --model CFG`: the network's layers, parameters and GFLOPs (cmd_train.cpp, which owns LibTorch).
void printNetworkInfo(const std::string& cfg, int imgsz, int nc, bool json);
// `yk6d eval --weights`: runs the network on the split and returns the BOP results CSV it wrote.
// Runs the network on the split, writes results.csv into out_dir; *obj_ids = the objects the network knows.
std::string predictToCsv(const std::string& weights, const std::string& data, const std::string& split, const std::string& model_cfg,
                         double conf, int imgsz, const std::string& out_dir, int overlays, const std::vector<std::pair<int, int>>& images,
                         std::vector<int>* obj_ids, const std::string& pose = "head", std::optional<bool> rect = {});
// --square / --rect: the letterbox asked for, or unset (the checkpoint's) when neither flag is given.
inline std::optional<bool> letterboxChoice(bool square, bool rect) { return square || rect ? std::optional<bool>(rect) : std::nullopt; }
// The detection threshold when --conf is not given (conf < 0): the checkpoint's calibrated one, else 0.25.
double checkpointConf(const std::string& weights, double conf);
// `yk6d eval --negatives DIR`: the highest detection score on each of DIR's photos (0 without any).
std::vector<double> negativeMaxScores(const std::string& weights, const std::vector<std::string>& images, const std::string& model_cfg, int imgsz,
                                      std::optional<bool> rect = {});

// Thrown by a subcommand that ran to the end but whose verdict is negative (check-labels found bad labels):
// main() exits with `code` and prints nothing more (the command has printed its report).
struct ExitCode {
  int code = 1;
};

}  // namespace yk6d::app
