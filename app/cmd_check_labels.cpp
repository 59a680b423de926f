// yk6d check-labels DIR: validates the label geometry of a BOP dataset (ours or any other) by rendering.
#include <cstdio>
#include <fstream>
#include <memory>

#include "commands.hpp"
#include "yk6d/core/atomic_file.hpp"
#include "yk6d/core/progress.hpp"
#include "yk6d/generator/check_labels.hpp"
#include "yk6d/geometry/conventions.hpp"

namespace yk6d::app {

void registerCheckLabels(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "check-labels",
      "Check a BOP dataset's labels by rendering each GT pose: masks (IoU), scene_gt_info, keypoints, units. "
      "Exit code 1 when a check fails");
  struct Opts {
    std::string dir, json;
    bool quiet = false;
    double visib_tol_mm = 15, visib_certain_mm = 1, kp_tol_mm = 10;
    generator::CheckLabelsOptions c;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("DIR", o->dir, "Dataset root (with models/ and the split folders)")->required();
  cmd->add_option("--json", o->json, "Also write the summary as JSON to this file");
  cmd->add_option("--split", o->c.splits, "Split folder to check (repeatable; default: every folder with scenes)")
      ->type_size(1)
      ->allow_extra_args(false);
  cmd->add_option("--max-images", o->c.max_images, "Check at most N images, spread evenly (0 = all)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  cmd->add_option("--min-iou", o->c.min_iou, "Least IoU of a stored mask with the rendered one")
      ->capture_default_str()->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--min-pass", o->c.min_pass_fraction, "Fraction of instances that must pass every check")
      ->capture_default_str()->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--min-mask-px", o->c.min_mask_px, "Score IoU only for masks with at least this many pixels")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  cmd->add_option("--max-kp-error", o->c.max_keypoint_error_px, "Largest keypoint re-projection error (pixels)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  cmd->add_option("--max-visib-fract-error", o->c.max_visib_fract_error, "Largest visib_fract error vs the masks")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  cmd->add_option("--max-px-count-error", o->c.max_px_count_error, "Largest px_count_* error vs the masks (pixels)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  cmd->add_option("--visib-depth-tol", o->visib_tol_mm,
                  "Depth image nearer than the model by more than this (mm) = occluded (BOP's delta)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  cmd->add_option("--visib-depth-certain", o->visib_certain_mm,
                  "Depth image nearer than the model by less than this (mm) = visible; in between: not scored")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  cmd->add_option("--kp-occlusion-tol", o->kp_tol_mm, "Keypoint occlusion tolerance of the writer (mm)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  cmd->add_flag("--quiet", o->quiet, "No progress on stderr");
  cmd->callback([o]() {
    generator::CheckLabelsOptions c = o->c;
    c.visib_depth_tolerance_m = o->visib_tol_mm * geometry::kMetresPerMillimetre;
    c.visib_depth_certain_m = o->visib_certain_mm * geometry::kMetresPerMillimetre;
    c.keypoint_occlusion_tolerance_m = o->kp_tol_mm * geometry::kMetresPerMillimetre;
    std::unique_ptr<ProgressBar> bar;
    if (!o->quiet)
      c.progress = [&bar](int done, int total) {
        if (done == 0) bar = std::make_unique<ProgressBar>("check-labels", total, "img");
        else bar->tick();
        if (done == total) bar->finish();
      };
    const generator::CheckLabelsReport rep = generator::checkLabels(o->dir, c).take();
    std::fputs(generator::formatReport(rep, c).c_str(), stdout);
    if (!o->json.empty()) {
      writeTextAtomic(o->json, generator::reportJson(rep, c) + "\n").take();
    }
    std::fflush(stdout);
    if (!rep.passed) throw ExitCode{1};
  });
}

}  // namespace yk6d::app
