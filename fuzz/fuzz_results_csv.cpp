// Fuzz target: BOP results CSV (scene_id,im_id,obj_id,score,R,t,time), as read by yk6d eval.
#include "fuzz_util.hpp"
#include "yk6d/eval/evaluate.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace yk6d;
  const auto path = fuzz::writeScratch("results.csv", std::string(reinterpret_cast<const char*>(data), size));
  fuzz::expectClean([&] { fuzz::checkResult(eval::readBopResultsCsv(path.string())); });
  return 0;
}
