// Subcommand registration. Each register function adds one subcommand to the app and sets its callback;
// callbacks throw yk6d::Failure on bad input, which main() turns into "error: ..." and exit code 2.
#pragma once

#include <CLI/CLI.hpp>

namespace yk6d::app {

void registerInfo(CLI::App& app);
void registerRender(CLI::App& app);
void registerBench(CLI::App& app);
void registerGenerate(CLI::App& app);

}  // namespace yk6d::app
