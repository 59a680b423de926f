// Pose evaluation on a BOP split: ADD(-S) at 0.1 diameter, 2D projection at 5 px, 5 cm 5 deg, median rotation
// and translation errors. Independent of the network (no LibTorch): it scores any method's BOP results CSV.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"
#include "yk6d/geometry/pose.hpp"

namespace yk6d::trainer {

// One row of a BOP results CSV: scene_id,im_id,obj_id,score,R,t,time (R row-major, 9 numbers separated by
// spaces; t in mm, 3 numbers). In memory t is in metres.
struct PoseEstimate {
  int scene_id = 0, im_id = 0, obj_id = 0;
  double score = 1.0;
  geometry::Pose pose;
  double time_s = -1;
};

// Reads a BOP results CSV (header line optional). A malformed row is an error naming the file and line.
Result<std::vector<PoseEstimate>> readBopResultsCsv(const std::string& path);

struct ObjectMetrics {
  int obj_id = 0;
  std::string name;             // "obj_000001"
  int count = 0;                // GT instances scored
  double add_s_01d = 0;         // fraction with ADD (ADD-S if the object has symmetries) < 0.1 diameter
  double proj2d_5px = 0;        // fraction with mean 2D projection error < 5 px
  double cm5deg5 = 0;           // fraction with translation < 5 cm and rotation < 5 deg
  double rot_err_med_deg = 0;   // median geodesic rotation error (missing estimates count as 180 deg)
  double trans_err_med_mm = 0;  // median translation error (missing estimates count as infinite)
};

struct EvalReport {
  std::vector<ObjectMetrics> objects;
  ObjectMetrics mean;           // mean over objects of each metric (count = total instances)
  int missing = 0;              // GT instances without an estimate (scored as wrong)
};

struct EvalOptions {
  std::string split;            // split folder under the dataset; "" = the only split with scene folders
  double visib_min = 0.0;       // GT instances with a smaller visib_fract are skipped (when it is known)
};

// Scores estimates against the split's ground truth. For each GT instance the estimates of its object in its
// image are matched greedily by score (highest first) to the GT instance with the lowest ADD(-S).
Result<EvalReport> evaluate(const std::string& dataset_dir, const std::vector<PoseEstimate>& estimates,
                            const EvalOptions& opts = {});

// Median (mean of the two middle values for an even count; 0 for none).
double median(std::vector<double> values);

// The split folder: DATASET/split, or (split empty) the only folder of the dataset holding scene folders.
Result<std::string> findSplit(const std::string& dataset_dir, const std::string& split);

std::string formatReport(const EvalReport& r);
// {"objects": [{obj_id, name, count, add_s_01d, proj2d_5px, cm5deg5, rot_err_med_deg, trans_err_med_mm}, ...],
//  "mean": {same metric keys}}
std::string reportJson(const EvalReport& r);

}  // namespace yk6d::trainer
