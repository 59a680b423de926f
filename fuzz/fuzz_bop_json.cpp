// Fuzz target: the BOP JSON readers. The first byte picks the file the rest replaces in a small valid dataset
// (scene_gt, scene_camera, scene_gt_info, scene_gt_kp, models_info, camera.json); the reader then reads it all.
#include "fuzz_util.hpp"
#include "yk6d/generator/bop.hpp"

#include <array>

namespace {

struct File {
  const char* path;  // in the scratch dataset
  const char* valid;
};

// One image, one instance of object 1; keypoints near the image centre.
const std::array<File, 6> kFiles = {{
    {"test/000000/scene_gt.json", R"({"0": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 500], "obj_id": 1}]})"},
    {"test/000000/scene_camera.json", R"({"0": {"cam_K": [500, 0, 80, 0, 500, 60, 0, 0, 1], "depth_scale": 0.1}})"},
    {"test/000000/scene_gt_info.json",
     R"({"0": [{"bbox_obj": [70, 50, 20, 20], "bbox_visib": [70, 50, 20, 20], "px_count_all": 400, "px_count_valid": 400, "px_count_visib": 400, "visib_fract": 1.0}]})"},
    {"test/000000/scene_gt_kp.json",
     R"({"0": [{"obj_id": 1, "kp": [[70, 50, 2], [90, 50, 2], [70, 70, 2], [90, 70, 2], [71, 51, 2], [89, 51, 2], [71, 69, 2], [89, 69, 2], [80, 60, 2]]}]})"},
    {"models/models_info.json",
     R"({"1": {"diameter": 34.6, "min_x": -10, "min_y": -10, "min_z": -10, "size_x": 20, "size_y": 20, "size_z": 20, "symmetries_continuous": [{"axis": [0, 1, 0], "offset": [0, 0, 0]}], "symmetries_discrete": [[1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]]}})"},
    {"camera.json", R"({"cx": 80, "cy": 60, "depth_scale": 0.1, "fx": 500, "fy": 500, "height": 120, "width": 160})"},
}};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace yk6d;
  if (size < 1) return 0;
  const size_t which = data[0] % kFiles.size();
  for (size_t i = 0; i < kFiles.size(); ++i)
    fuzz::writeScratch(kFiles[i].path, i == which ? std::string(reinterpret_cast<const char*>(data) + 1, size - 1) : kFiles[i].valid);
  fuzz::expectClean([&] {
    auto reader = generator::bop::Reader::open((fuzz::scratch() / "test").string());
    fuzz::checkResult(reader);
    if (!reader) return;
    for (int id : reader->sceneIds()) fuzz::checkResult(reader->scene(id));
  });
  fuzz::expectClean([&] { fuzz::checkResult(generator::bop::readModelsInfo((fuzz::scratch() / "models/models_info.json").string())); });
  fuzz::expectClean([&] { fuzz::checkResult(generator::bop::parseCameraSpec((fuzz::scratch() / "camera.json").string())); });
  return 0;
}
