#include <CLI/CLI.hpp>

#include <algorithm>
#include <cstdio>
#include <exception>
#include <malloc.h>
#include <string>

#include "commands.hpp"
#include "yk6d/core/result.hpp"
#include "yk6d/trainer/distributed.hpp"
#include "yk6d_version.hpp"

int main(int argc, char** argv) {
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
