// yk6d annotate: a BOP split with ground truth from a user's own photos of the object standing on a board.
#include <filesystem>

#include "commands.hpp"
#include "yk6d/calib/annotate.hpp"
#include "yk6d/generator/check_labels.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/model/assets.hpp"
#include "yk6d/trainer/inference/infer.hpp"
#include "yk6d/trainer/weights/load_net.hpp"

namespace yk6d::app {

namespace {

// Prints a pose as an --object-pose string.
void printObjectPose(const char* what, const geometry::Pose& T_m2b) {
  std::printf("  %s as --object-pose: %s\n", what, calib::formatObjectPose(T_m2b).c_str());
}

// --weights: the network's estimate in every photo with the board, robustly averaged in the board frame, then
// refined by render-and-compare over all photos at once (unless `refine` is false).
geometry::Pose objectFromWeights(const std::string& weights, const std::string& model, const calib::BoardSpec& board, const calib::Calibration& cal,
                                 const calib::BoardViews& views, bool refine) {
  trainer::LoadedNet ln = trainer::loadNet(weights).take();
  trainer::InferOptions io;
  io.decode.conf = checkpointConf(weights, -1);
  std::vector<std::optional<geometry::Pose>> T_m2c(views.photos.size());
  std::vector<geometry::Pose> T_b2c;
  std::vector<cv::Mat> photos;
  for (size_t i = 0; i < views.photos.size(); ++i) {
    if (!views.photos[i].used) continue;
    T_b2c.push_back(views.photos[i].board.T_b2c);
    photos.push_back(views.undistorted[i]);
    const auto dets = trainer::predictImage(ln, views.undistorted[i], cal.camera, io).take();
    const auto best = std::max_element(dets.begin(), dets.end(), [](const auto& a, const auto& b) { return a.score < b.score; });
    if (best != dets.end()) T_m2c[i] = best->pose;
  }
  const std::vector<geometry::Pose> in_board = calib::estimatesInBoardFrame(views, T_m2c);
  const calib::PoseMean mean = calib::robustMeanPose(in_board).take();
  std::printf("annotate: the object on the board from %d of %zu photos' estimates (%d kept; spread %.1f deg, %.1f mm)\n", mean.total, photos.size(),
              mean.kept, mean.spread_deg, mean.spread_m * 1e3);
  printObjectPose("the robust mean", mean.T_m2b);
  if (!refine) return mean.T_m2b;
  const model::Model m = model::loadModelByNameOrPath(model).take();
  const calib::RefineReport ref = calib::refineObjectOnBoard(m, board, cal.camera, photos, T_b2c, mean.T_m2b).take();
  const double turn = geometry::radToDeg(geometry::geodesicAngle(ref.T_m2b.R_m2c, mean.T_m2b.R_m2c));
  std::printf("  refined by render-and-compare: outline cost %.2f -> %.2f px in %d evaluations (moved %.2f deg, %.1f mm)\n", ref.cost_before, ref.cost_after,
              ref.evaluations, turn, (ref.T_m2b.t_m2c - mean.T_m2b.t_m2c).norm() * 1e3);
  printObjectPose("refined", ref.T_m2b);
  return ref.T_m2b;
}

}  // namespace

void registerAnnotate(CLI::App& app) {
  auto* cmd = app.add_subcommand("annotate", "Label photos of an object standing on a ChArUco board: a BOP split with poses and masks (docs/real-data.md)");
  struct Opts {
    std::string images, board, camera, model, out, object_pose, weights, split = "train_real";
    int obj_id = 1, max_frames = 300;
    bool no_check = false, no_refine = false;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--images", o->images, "Folder of photos, or a video file (as shot: camera.json undistorts them)")->required();
  cmd->add_option("--board", o->board, "board.yaml from `yk6d board`, or charuco:CxR:SQUARE_MM:MARKER_MM:DICT")->required();
  cmd->add_option("--camera", o->camera, "camera.json from `yk6d calibrate`")->required();
  cmd->add_option("--model", o->model, "The object's mesh (or a bundled name)")->required();
  cmd->add_option("--out", o->out, "Dataset folder: writes OUT/models and OUT/<split>/000000/...")->required();
  auto* pose_opt = cmd->add_option("--object-pose", o->object_pose, "The object on the board: \"R(9, row-major) t(3, mm)\", model -> board frame (docs/conventions.md)");
  auto* weights_opt = cmd->add_option("--weights", o->weights, "Instead of --object-pose: a yk6d checkpoint trained on the object; its estimates, "
                                                               "robustly averaged in the board frame, then refined over all photos by render-and-compare");
  pose_opt->excludes(weights_opt);
  cmd->add_option("--split", o->split, "Split folder name")->capture_default_str();
  cmd->add_option("--obj-id", o->obj_id, "BOP object id")->capture_default_str()->check(CLI::Range(1, 65535));
  cmd->add_option("--max-frames", o->max_frames, "A video: frames taken evenly over the clip (0: all)")->capture_default_str();
  cmd->add_flag("--no-check", o->no_check, "Skip check-labels on the result");
  cmd->add_flag("--no-refine", o->no_refine, "--weights: keep the estimates' robust mean (no render-and-compare; for an object whose outline the photos do not show well)")
      ->needs(weights_opt);
  cmd->callback([o]() {
    const calib::BoardSpec board = calib::parseBoard(o->board).take();
    const calib::Calibration cal = calib::readCameraJson(o->camera).take();
    if (o->object_pose.empty() == o->weights.empty()) throw Failure("annotate: give the object's place on the board, --object-pose or --weights");
    const std::optional<geometry::Pose> given = o->object_pose.empty() ? std::nullopt : std::optional(calib::parseObjectPose(o->object_pose).take());
    const std::vector<calib::Frame> frames = calib::readFrames(o->images, o->max_frames).take();
    calib::AnnotateOptions opts;
    opts.split = o->split;
    opts.obj_id = o->obj_id;
    calib::BoardViews views = calib::locateBoards(board, cal, frames, opts).take();
    const geometry::Pose T_m2b = given ? *given : objectFromWeights(o->weights, o->model, board, cal, views, !o->no_refine);
    const calib::AnnotateReport rep = calib::writeAnnotated(std::move(views), cal, o->model, T_m2b, o->out, opts).take();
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
