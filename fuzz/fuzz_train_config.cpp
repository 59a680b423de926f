// Fuzz target: the training config, as a YAML file and as key=value overrides (one per line).
#include "fuzz_util.hpp"
#include "yk6d/trainer/training/config.hpp"

#include <sstream>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace yk6d;
  const std::string text(reinterpret_cast<const char*>(data), size);
  const auto path = fuzz::writeScratch("train.yaml", text);
  fuzz::expectClean([&] { fuzz::checkResult(trainer::loadTrainConfig(std::vector<std::string>{path.string()}, {})); });
  std::vector<std::string> overrides;
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line) && overrides.size() < 64;) overrides.push_back(line);
  fuzz::expectClean([&] { fuzz::checkResult(trainer::loadTrainConfig(std::vector<std::string>{}, overrides)); });
  return 0;
}
