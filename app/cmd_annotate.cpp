// yk6d annotate: a BOP split with ground truth from a user's own photos of the object standing on a board.
#include <filesystem>

#include "commands.hpp"
#include "yk6d/calib/annotate.hpp"
#include "yk6d/generator/check_labels.hpp"
#include "yk6d/geometry/so3.hpp"

namespace yk6d::app {

void registerAnnotate(CLI::App& app) {
  auto* cmd = app.add_subcommand("annotate", "Label photos of an object standing on a ChArUco board: a BOP split with poses and masks (docs/real-data.md)");
  struct Opts {
    std::string images, board, camera, model, out, object_pose, split = "train_real";
    int obj_id = 1, max_frames = 300;
    bool no_check = false;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--images", o->images, "Folder of photos, or a video file (as shot: camera.json undistorts them)")->required();
  cmd->add_option("--board", o->board, "board.yaml from `yk6d board`, or charuco:CxR:SQUARE_MM:MARKER_MM:DICT")->required();
  cmd->add_option("--camera", o->camera, "camera.json from `yk6d calibrate`")->required();
  cmd->add_option("--model", o->model, "The object's mesh (or a bundled name)")->required();
  cmd->add_option("--out", o->out, "Dataset folder: writes OUT/models and OUT/<split>/000000/...")->required();
  cmd->add_option("--object-pose", o->object_pose, "The object on the board: \"R(9, row-major) t(3, mm)\", model -> board frame (docs/conventions.md)")
      ->required();
  cmd->add_option("--split", o->split, "Split folder name")->capture_default_str();
  cmd->add_option("--obj-id", o->obj_id, "BOP object id")->capture_default_str()->check(CLI::Range(1, 65535));
  cmd->add_option("--max-frames", o->max_frames, "A video: frames taken evenly over the clip (0: all)")->capture_default_str();
  cmd->add_flag("--no-check", o->no_check, "Skip check-labels on the result");
  cmd->callback([o]() {
    const calib::BoardSpec board = calib::parseBoard(o->board).take();
    const calib::Calibration cal = calib::readCameraJson(o->camera).take();
    const geometry::Pose T_m2b = calib::parseObjectPose(o->object_pose).take();
    const std::vector<calib::Frame> frames = calib::readFrames(o->images, o->max_frames).take();
    calib::AnnotateOptions opts;
    opts.split = o->split;
    opts.obj_id = o->obj_id;
    const calib::AnnotateReport rep = calib::annotate(board, cal, frames, o->model, T_m2b, o->out, opts).take();
    int skipped = 0;
    for (const auto& p : rep.photos)
      if (!p.used) {
        ++skipped;
        std::printf("  skipped %s: %s\n", p.name.c_str(), p.reason.c_str());
      }
    std::printf("annotate: %d of %zu photos labelled, %d skipped -> %s\n", rep.written(), rep.photos.size(), skipped, rep.split_dir.c_str());
    const std::string sheet = (std::filesystem::path(o->out) / "annotate_overlays.jpg").string();
    std::printf("  overlays: %s\n", calib::annotateOverlays(rep.split_dir, sheet).take().c_str());
    if (o->no_check) return;
    generator::CheckLabelsOptions c;
    const generator::CheckLabelsReport check = generator::checkLabels(o->out, c).take();
    std::fputs(generator::formatReport(check, c).c_str(), stdout);
    if (!check.passed) throw ExitCode{1};
  });
}

}  // namespace yk6d::app
