// yk6d_board_shots: photos of a model standing on a ChArUco board, as a user walking round it would take them
// (board_scene.hpp: rendered, distorted, blurred, noisy), with the truth beside them. For the annotate
// experiments (docs/experiments.md, scripts/experiments/annotate_weights.sh); not a test.
//   yk6d_board_shots --out DIR [--model PATH] [--views 24] [--seed 5] [--turn -50]
// DIR/shots/*.png, DIR/camera.json (the true K and distortion), DIR/board.yaml, DIR/truth.txt (the object on
// the board as an --object-pose string: R row-major, t in mm).
#include <CLI/CLI.hpp>

#include <opencv2/imgcodecs.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "board_scene.hpp"
#include "yk6d/calib/annotate.hpp"
#include "yk6d/model/assets.hpp"

namespace fs = std::filesystem;
namespace t = yk6d::test;

int main(int argc, char** argv) {
  CLI::App app{"Photos of a model standing on a ChArUco board, with their truth"};
  std::string out, model = std::string(YK6D_ASSETS_DIR) + "/models/woodToy/woodToy.obj";
  int views = 24;
  unsigned seed = 5;
  double turn_deg = -50;
  app.add_option("--out", out, "Output folder")->required();
  app.add_option("--model", model, "Mesh of the object (upright: +y up)")->capture_default_str();
  app.add_option("--views", views, "Photos")->capture_default_str()->check(CLI::Range(1, 1000));
  app.add_option("--seed", seed, "Camera poses, light and noise")->capture_default_str();
  app.add_option("--turn", turn_deg, "The object's turn about the board normal (degrees)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  const auto object = yk6d::model::loadModel(model);
  if (!object) {
    std::fprintf(stderr, "error: %s\n", object.error().c_str());
    return 2;
  }
  const t::c::BoardSpec board = t::charuco();
  const t::g::Pose T_m2b = t::standingOnTheBoard(*object, turn_deg, /*x=*/0.13, /*y=*/0.10);
  const t::Scene s = t::renderScene(views, seed, board, &*object, T_m2b, t::aroundTheObject(views, seed, T_m2b));
  fs::create_directories(fs::path(out) / "shots");
  for (const auto& f : s.frames) cv::imwrite((fs::path(out) / "shots" / f.name).string(), f.bgr);
  if (!t::c::writeCameraJson(t::trueCalibration(s), (fs::path(out) / "camera.json").string()) ||
      !t::c::writeBoardYaml(board, (fs::path(out) / "board.yaml").string())) {
    std::fprintf(stderr, "error: %s: cannot write camera.json or board.yaml\n", out.c_str());
    return 2;
  }
  std::ofstream(fs::path(out) / "truth.txt") << t::c::formatObjectPose(T_m2b) << "\n";
  std::printf("board_shots: %d photos of %s in %s/shots (truth.txt, camera.json, board.yaml)\n", views, model.c_str(), out.c_str());
  return 0;
}
