#include <CLI/CLI.hpp>

#include <algorithm>
#include <cstdio>
#include <exception>
#include <malloc.h>
#include <string>
#include <unistd.h>

#include "commands.hpp"
#include "yk6d/core/result.hpp"
#include "yk6d/trainer/training/distributed.hpp"
#include "yk6d_version.hpp"

namespace {

// Training renders its stream on threads beside LibTorch's OpenMP threads, on the same cores. libgomp's default
// wait policy spins at every barrier and so takes cores from the renderer; PASSIVE gave 11-25% more images/s
// on 2 cores (docs/experiments.md, "Training step cost"). libgomp reads the variable when it is loaded, before
// main(), so a training command runs itself again once with it set. A value the user set is kept. predict too:
// there the video decoder's threads share the cores, and with spinning barriers one frame in ten took 150-210 ms
// instead of 13 (bench predict: 15-22 frames/s against 56-61 with PASSIVE; docs/experiments.md).
// Both also spin a little (GOMP_SPINCOUNT 3000, a few microseconds) before a thread sleeps: enough to bridge
// the gaps between one pass's parallel regions, too short to take a core from the decoder or the renderer
// between them. predict at 640: pure PASSIVE made the network 54 ms against 34 (bench predict). Training, once
// OpenBLAS's own spinning pool was off (keepBlasOnCallingThread): the fixed cost per step 0.091-0.096 s
// against 0.066, batch 16 37.2-38.3 images/s against 38.9-39.5 (bench train; docs/experiments.md).
void passiveOpenMpForTraining(char** argv) {
  if (std::getenv("OMP_WAIT_POLICY")) return;
  const std::string a1 = argv[1] ? argv[1] : "", a2 = argv[1] && argv[2] ? argv[2] : "";
  const bool predicting = a1 == "predict" || (a1 == "bench" && a2 == "predict");
  if (a1 != "train" && a1 != "launch" && !predicting && !(a1 == "bench" && a2 == "train")) return;
  ::setenv("OMP_WAIT_POLICY", "PASSIVE", /*overwrite=*/1);
  if (!std::getenv("GOMP_SPINCOUNT")) ::setenv("GOMP_SPINCOUNT", "3000", /*overwrite=*/1);
  // OpenBLAS then never starts its pool (keepBlasOnCallingThread stops one that runs; this saves its start).
  if (!std::getenv("OPENBLAS_NUM_THREADS")) ::setenv("OPENBLAS_NUM_THREADS", "1", /*overwrite=*/1);
  ::execv("/proc/self/exe", argv);  // returns only on failure: go on with the default policy
  ::unsetenv("OMP_WAIT_POLICY");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1) passiveOpenMpForTraining(argv);
  // Frames are a few MB each; without this glibc maps and unmaps every one, and the page faults cost ~20%
  // of the generator's throughput.
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  CLI::App app{"yk6d: synthetic data and single-stage 6D pose estimation (Yolo-Key-6D)"};
  app.require_subcommand(1);
  // Build features scripts can test for (scripts/test-slurm.sh, tests/cli_launch_test.sh) without starting a run.
  app.set_version_flag("--version", std::string("yk6d ") + kYk6dVersion + " (data-parallel: " + (yk6d::trainer::distributedAvailable() ? "gloo" : "none") + ")");
  yk6d::app::registerInfo(app);
  yk6d::app::registerRender(app);
  yk6d::app::registerGenerate(app);
  yk6d::app::registerCheckLabels(app);
  yk6d::app::registerEval(app);
  yk6d::app::registerTrain(app);
  yk6d::app::registerPredict(app);
  yk6d::app::registerExport(app);
  yk6d::app::registerLaunch(app);
  yk6d::app::registerBoard(app);
  yk6d::app::registerCalibrate(app);
  yk6d::app::registerAnnotate(app);
  yk6d::app::registerBench(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version
    // One line, like every other error (app.exit() would add "Run with --help for more information.").
    std::string msg = e.what();
    std::replace(msg.begin(), msg.end(), '\n', ' ');
    std::fprintf(stderr, "error: %s\n", msg.c_str());
    return 2;
  } catch (const yk6d::app::ExitCode& e) {
    return e.code;
  } catch (const yk6d::Failure& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    // Library exceptions (LibTorch's carry a backtrace) are cut to their first line: errors are one line.
    std::string msg = e.what();
    msg = msg.substr(0, msg.find('\n'));
    std::fprintf(stderr, "error: %s\n", msg.c_str());
    return 2;
  }
  return 0;
}
