// Fuzz target: yk6d's front end to OBJ/MTL models (units, re-centring, material and texture lookup). The input is
// the .obj text, optionally followed by a line "#--mtl--" and the text of model.mtl; the first byte picks the unit.
#include "fuzz_util.hpp"
#include "yk6d/model/model.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace yk6d;
  if (size < 1) return 0;
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  const std::string marker = "\n#--mtl--\n";
  const size_t cut = text.find(marker);
  fuzz::writeScratch("model.mtl", cut == std::string::npos ? std::string() : text.substr(cut + marker.size()));
  const auto obj = fuzz::writeScratch("model.obj", text.substr(0, cut));
  model::LoadOptions opts;
  switch (data[0] % 4) {
    case 1: opts.unit = model::Unit::Millimetre; break;
    case 2: opts.unit = model::Unit::Metre; break;
    case 3: opts.recentre = false; break;
    default: break;  // the unit guessed from the size
  }
  fuzz::expectClean([&] { fuzz::checkResult(model::loadModel(obj.string(), opts)); });
  return 0;
}
