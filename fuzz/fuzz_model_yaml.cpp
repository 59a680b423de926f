// Fuzz target: the network's model YAML (configs/models/*.yaml): the spec, then the layers built from it when
// the network is small enough to build in a moment.
#include "fuzz_util.hpp"
#include "yk6d/trainer/network/model.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace yk6d;
  const std::string text(reinterpret_cast<const char*>(data), size);
  fuzz::expectClean([&] {
    auto spec = trainer::parseModelSpec(text, "fuzz.yaml", "");
    fuzz::checkResult(spec);
    if (!spec || spec->max_channels * spec->width_multiple > 128) return;
    trainer::Yk6dNet net(spec.value());
  });
  return 0;
}
