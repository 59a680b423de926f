// Subcommand registration. Each register function adds one subcommand to the app and sets its callback;
// callbacks throw yk6d::Failure on bad input, which main() turns into "error: ..." and exit code 2.
#pragma once

#include <CLI/CLI.hpp>

namespace yk6d::app {

void registerInfo(CLI::App& app);
void registerRender(CLI::App& app);
void registerBench(CLI::App& app);
void registerGenerate(CLI::App& app);
void registerCheckLabels(CLI::App& app);
void registerEval(CLI::App& app);

// Thrown by a subcommand that ran to the end but whose verdict is negative (check-labels found bad labels):
// main() exits with `code` and prints nothing more (the command has printed its report).
struct ExitCode {
  int code = 1;
};

}  // namespace yk6d::app
