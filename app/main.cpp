#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>

#include "commands.hpp"
#include "yk6d/core/result.hpp"

int main(int argc, char** argv) {
  CLI::App app{"yk6d: synthetic data and single-stage 6D pose estimation (Yolo-Key-6D)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "yk6d 0.1.0");
  yk6d::app::registerInfo(app);
  yk6d::app::registerRender(app);
  yk6d::app::registerBench(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  } catch (const yk6d::Failure& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  }
  return 0;
}
