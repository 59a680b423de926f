// Fuzz target: --camera, as a string (fx,fy,cx,cy,width,height) and as a camera.json file.
#include "fuzz_util.hpp"
#include "yk6d/generator/bop.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace yk6d;
  const std::string text(reinterpret_cast<const char*>(data), size);
  if (text.find('/') == std::string::npos)  // a path could name any file on this machine
    fuzz::expectClean([&] { fuzz::checkResult(generator::bop::parseCameraSpec(text)); });
  const auto path = fuzz::writeScratch("camera.json", text);
  fuzz::expectClean([&] { fuzz::checkResult(generator::bop::parseCameraSpec(path.string())); });
  return 0;
}
