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
void registerExport(CLI::App& app);
void registerLaunch(CLI::App& app);  // local data-parallel ranks
void registerBoard(CLI::App& app);
void registerCalibrate(CLI::App& app);
void registerAnnotate(CLI::App& app);

// The bench subcommands outside cmd_bench.cpp (render, generate): each in cmd_bench_<name>.cpp, bench data
// beside bench train.
void registerBenchInfer(CLI::App& bench);
void registerBenchData(CLI::App& bench);
void registerBenchTrain(CLI::App& bench);
void registerBenchPredict(CLI::App& bench);
}  // namespace yk6d::app

namespace yk6d::trainer {
struct LoadedNet;
}

namespace yk6d::app {
// `yk6d info --model CFG`: the network's layers, parameters and GFLOPs (cmd_train.cpp).
void printNetworkInfo(const std::string& cfg, int imgsz, int nc, bool json);
// --square / --rect: the letterbox asked for, or unset (the checkpoint's) when neither flag is given.
inline std::optional<bool> letterboxChoice(bool square, bool rect) { return square || rect ? std::optional<bool>(rect) : std::nullopt; }
// The detection threshold when --conf is not given (conf < 0): the checkpoint's calibrated one, else 0.25.
double checkpointConf(const std::string& weights, double conf);

// Thrown by a subcommand that ran to the end but whose verdict is negative (check-labels found bad labels):
// main() exits with `code` and prints nothing more (the command has printed its report).
struct ExitCode {
  int code = 1;
};

}  // namespace yk6d::app
