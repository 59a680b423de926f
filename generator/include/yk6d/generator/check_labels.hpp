// check-labels: validates the label geometry of any BOP dataset by rendering every GT instance with its GT
// pose and K and comparing with what the files say.
//
//  * mask/        vs the instance rendered alone (amodal silhouette), IoU
//  * mask_visib/  vs all GT instances rendered together (instance ids); where a depth image exists, pixels
//                 whose depth is nearer than the model by more than visib_depth_tolerance_m count as occluded
//                 too, as bop_toolkit does, so occluders without labels (distractors, clutter) are allowed for;
//                 pixels nearer by between visib_depth_certain_m and that are not scored (a rendered visible
//                 mask calls a touching occluder occluding, bop_toolkit's rule calls it visible)
//  * scene_gt_info.json  px_count_* and visib_fract vs the mask files' pixel counts, bboxes vs the masks
//  * scene_gt_kp.json    keypoints re-projected from the GT pose and the models_info.json box; visibility
//                        flags vs the image bounds and (with depth) the depth at the keypoint
//  * units        cam_t_m2c in mm (not metres), models_info.json diameters and boxes vs the PLYs,
//                 depth PNG x depth_scale vs the rendered depth
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"

namespace yk6d::generator {

struct CheckLabelsOptions {
  std::vector<std::string> splits;  // split folder names; empty: every folder of the dataset with scene folders
  int max_images = 0;               // 0: all; else this many images, spread evenly over the splits and scenes

  // An instance fails when any of its checks fails; the dataset passes when at least min_pass_fraction of
  // its instances pass and no dataset-wide check (units, models) fails.
  double min_iou = 0.95;                  // rendered vs stored mask, for mask/ and mask_visib/
  double min_pass_fraction = 0.99;
  int min_mask_px = 50;                   // IoU scored only when one of the two masks has this many pixels
  int max_px_count_error = 0;             // scene_gt_info.json px_count_* vs the mask files (pixels)
  double max_visib_fract_error = 0.01;    // visib_fract vs mask_visib / mask pixel counts
  int max_bbox_error_px = 1;              // bbox_* vs the masks' boxes, both in bop_toolkit's convention (pixels)
  double max_keypoint_error_px = 0.01;    // scene_gt_kp.json vs re-projection
  double visib_depth_tolerance_m = 0.015; // BOP's delta: depth image nearer than the model by more = occluded
  double visib_depth_certain_m = 0.001;   // nearer by less = the model itself (exceeds depth PNG quantisation)
  double keypoint_occlusion_tolerance_m = 0.010;  // the writer's (labels.hpp)
  double max_model_rel_error = 0.01;      // models_info.json diameter and box vs the PLY, relative to the diameter
  double max_depth_scale_error = 0.05;    // median depth image / rendered depth must be within 1 +- this

  std::string device;  // renderer device preference; "" = the renderer's default ($YK6D_VK_DEVICE, else auto)
  std::function<void(int done, int total)> progress;  // called with done = 0 before the first image, then after each
};

struct ObjectCheck {
  int obj_id = 0;
  int instances = 0;
  int mask_scored = 0, visib_scored = 0;    // instances whose IoU was scored (see min_mask_px)
  // Unknown (nullopt) when there was nothing to compare: no mask scored, no scene_gt_info.json or masks, no
  // scene_gt_kp.json.
  std::optional<double> iou_mask_mean, iou_mask_min;
  std::optional<double> iou_visib_mean, iou_visib_min;
  std::optional<double> visib_fract_max_error;
  std::optional<int> px_count_max_error;
  std::optional<double> keypoint_max_error_px;
  int failures = 0;                         // instances that failed any check
};

struct CheckLabelsReport {
  std::string dataset_dir;
  std::vector<std::string> splits;
  int images = 0, images_total = 0;         // checked, and in the splits
  int instances = 0, failed_instances = 0;
  std::vector<ObjectCheck> objects;         // by obj_id
  std::vector<std::string> problems;        // dataset-wide failures (units, models); each fails the dataset
  std::vector<std::string> examples;        // the first failing instances, and why
  std::vector<std::string> notes;           // what could not be checked, and why
  double median_translation_mm = 0;         // of |cam_t_m2c| over all instances, as in the files
  std::optional<double> depth_ratio;        // median depth image / rendered depth over visible pixels; none without depth
  bool passed = false;
};

// Checks DATASET_DIR (the folder with models/ and the split folders). Bad input (missing folders, unreadable
// or malformed files, objects without a model) is an Error; failed checks are a report with passed = false.
Result<CheckLabelsReport> checkLabels(const std::string& dataset_dir, const CheckLabelsOptions& opts = {});

// Per-object table and verdict, as the CLI prints it.
std::string formatReport(const CheckLabelsReport& report, const CheckLabelsOptions& opts);
// The same as JSON (report, thresholds and per-object numbers).
std::string reportJson(const CheckLabelsReport& report, const CheckLabelsOptions& opts);

}  // namespace yk6d::generator
