// Pose evaluation on a BOP split: ADD(-S) at 0.1 diameter, 2D projection at 5 px, 5 cm 5 deg, median rotation
// and translation errors. Independent of the network (no LibTorch): it scores any method's BOP results CSV.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "yk6d/core/result.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/geometry/box.hpp"
#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/metrics.hpp"
#include "yk6d/geometry/pose.hpp"
#include "yk6d/model/model.hpp"

namespace yk6d::eval {

// One row of a BOP results CSV: scene_id,im_id,obj_id,score,R,t,time (R row-major, 9 numbers separated by
// spaces; t in mm, 3 numbers). In memory t is in metres.
struct PoseEstimate {
  int scene_id = 0, im_id = 0, obj_id = 0;
  double score = 1.0;
  geometry::Pose pose;
  double time_s = -1;
  Eigen::Vector4d box{NAN, NAN, NAN, NAN};  // detected 2D box x0, y0, x1, y1 (pixel edges) when known (not in the CSV)
};

// One ground-truth instance to score.
struct GtPose {
  int scene_id = 0, im_id = 0, obj_id = 0;
  geometry::Pose pose;
  geometry::PinholeCamera camera;
  Eigen::Vector4d box_visib{NAN, NAN, NAN, NAN};  // visible 2D box x0, y0, x1, y1 (pixel edges) when known
};

// What scoring needs of an object: its model points (the frame the GT poses refer to), diameter and symmetries
// (then ADD-S, nearest neighbour, as LINEMOD's protocol scores eggbox and glue, and every other figure modulo
// symmetry: see scorePoses).
class ScoringModel {
 public:
  ScoringModel(std::string name, std::vector<Eigen::Vector3d> pts_model, double diameter, geometry::Symmetries symmetries);
  double addError(const geometry::Pose& est, const geometry::Pose& gt) const;  // metres
  const std::vector<Eigen::Vector3d>& points() const { return pts_; }
  double diameter() const { return diameter_; }
  bool symmetric() const { return !sym_.empty(); }
  const geometry::Symmetries& symmetries() const { return sym_; }
  // Identity, then the symmetry transforms, continuous ones sampled at 1% of the diameter (bop_toolkit's step).
  const std::vector<geometry::Pose>& transforms() const { return transforms_; }
  // The model points' axis-aligned 2D box (x0, y0, x1, y1) seen at `pose` through `camera` (its 3D box's corners).
  Eigen::Vector4d projectedBox(const geometry::Pose& pose, const geometry::PinholeCamera& camera) const;
  const std::string& name() const { return name_; }
  void setName(std::string n) { name_ = std::move(n); }

 private:
  std::string name_;
  std::vector<Eigen::Vector3d> pts_;
  double diameter_;
  geometry::Symmetries sym_;
  std::vector<geometry::Pose> transforms_;
  geometry::Box3 box_;  // of the points, model frame, metres
  std::shared_ptr<geometry::AddSScorer> adds_;
};

// Reads a BOP results CSV (header line optional). A malformed row is an error naming the file and line.
Result<std::vector<PoseEstimate>> readBopResultsCsv(const std::string& path);
// Writes estimates in the same form (R row-major, t in mm, 9 significant digits), atomically.
Result<bool> writeBopResultsCsv(const std::string& path, const std::vector<PoseEstimate>& estimates);

struct ObjectMetrics {
  int obj_id = 0;
  std::string name;             // "obj_000001"
  int count = 0;                // GT instances scored
  double add_s_01d = 0;         // fraction with ADD (ADD-S if the object has symmetries) < 0.1 diameter
  double proj2d_5px = 0;        // fraction with mean 2D projection error < 5 px
  double cm5deg5 = 0;           // fraction with translation < 5 cm and rotation < 5 deg
  double rot_err_med_deg = 0;   // median geodesic rotation error (missing estimates count as 180 deg)
  double trans_err_med_mm = 0;  // median translation error (missing estimates count as infinite)
  double det_iou50 = -1;        // fraction whose estimate's box overlaps the visible box by IoU >= 0.5 (-1: no boxes)
  double mssd_recall = 0;       // BOP's AR_MSSD (max 3D distance modulo symmetry, thresholds 0.05..0.5 d)
  double mspd_recall = 0;       // BOP's AR_MSPD (max 2D distance modulo symmetry, thresholds 5..50 px x w / 640)
};

// False positives on labelled images (BOP's and COCO's precision): estimates at score >= conf that match no GT
// instance of their object. Matching, best score first: an estimate takes the unmatched GT instance of its
// object whose box overlaps its own by IoU >= 0.5, both boxes projected from the poses (the model's 3D box
// through the image's camera), so that any method's results CSV is counted the same way. GT instances of any
// visibility count: finding a barely visible object is no false positive.
struct FalsePositiveStats {
  double conf = 0.25;           // estimates from this score count
  int images = 0;               // images looked at
  int detections = 0;           // estimates at score >= conf
  int false_positives = 0;      // of which match no GT instance
  int images_with_fp = 0;       // images with at least one false positive
  double perImage() const { return images ? static_cast<double>(false_positives) / images : 0.0; }
};

// Score calibration on labelled images: the threshold that keeps `keep` of the true detections (each scored GT
// instance's best estimate matched as above), and the false positives at that threshold (against every instance).
struct ScoreCalibration {
  double keep = 0.99;           // fraction of true detections kept
  double threshold = 0;         // score threshold (0 when nothing was detected)
  int true_detections = 0;      // GT instances with a matching estimate at any score
  int gt_instances = 0;
  FalsePositiveStats at_threshold;
};

// Score statistics of a folder of photos known to show none of the objects (`eval --negatives`).
struct NegativeStats {
  std::string folder;
  double conf = 0.25;
  int images = 0;
  int images_with_detection = 0;          // images with any detection at score >= conf
  std::vector<double> max_scores;         // per image, the highest detection score (0 without any)
  std::vector<std::string> names;         // per image, its file name (parallel to max_scores)
  double fraction() const { return images ? static_cast<double>(images_with_detection) / images : 0.0; }
  // The images with a detection at score >= conf, highest score first (ties by name): what to look at.
  std::vector<std::pair<std::string, double>> firing() const;
};

struct EvalReport {
  std::vector<ObjectMetrics> objects;
  ObjectMetrics mean;           // mean over objects of each metric (count = total instances)
  int missing = 0;              // GT instances without an estimate (scored as wrong)
  double kp_err_med_px = -1;    // validation only: the keypoint head's median 2D error against the canonical keypoints
  std::optional<FalsePositiveStats> false_positives;  // on the scored images, when counted
  std::optional<ScoreCalibration> calibration;        // the 99% threshold (validation; eval with fp_conf)
  std::optional<NegativeStats> negatives;             // eval --negatives
};

struct EvalOptions {
  std::string split;            // split folder under the dataset; "" = the only split with scene folders
  double visib_min = 0.0;       // GT instances with a smaller visib_fract are skipped (when it is known)
  std::vector<int> objects;     // obj_ids to score; empty = every object with GT
  std::vector<std::pair<int, int>> images;  // (scene_id, im_id) to score; empty = every image
  double fp_conf = -1;          // >= 0: also count false positives from this score (EvalReport::false_positives)
  double calib_visib = 0.5;     // the calibration keeps 99% of the detections of instances at least this visible
};

// The one scoring protocol (LINEMOD's), shared by `yk6d eval` and validation during training. Per image and
// object, the estimates are taken by score, highest first, and each is matched to the unmatched GT instance of
// that object with the lowest ADD(-S) until every instance has one: with one instance per object, the
// best-scoring estimate is scored, however unsure. ADD for objects without symmetries, ADD-S (nearest
// neighbour) for symmetric ones; correct below 0.1 diameter. A GT instance without an estimate counts as
// wrong (180 deg, infinite translation). For symmetric objects every figure is taken modulo symmetry: rotation
// and translation errors (and 5 cm 5 deg) against the equivalent GT pose closest to the estimate, 2D 5 px with
// the smallest mean projection distance over the symmetry transforms (as BOP's MSPD takes the smallest maximum);
// objects without symmetries are scored on the raw poses. The mean row averages the objects' figures. Every GT obj_id needs a
// model; estimates of objects without GT in their image are false positives and not scored here.
Result<EvalReport> scorePoses(const std::vector<GtPose>& gts, const std::vector<PoseEstimate>& estimates,
                              const std::map<int, const ScoringModel*>& models);

// False positives among `estimates` on `images` (scene_id, im_id; estimates of other images are ignored).
// `gts`: every GT instance of those images; `models`: of every object in gts.
FalsePositiveStats countFalsePositives(const std::vector<GtPose>& gts, const std::vector<PoseEstimate>& estimates,
                                       const std::vector<std::pair<int, int>>& images,
                                       const std::map<int, const ScoringModel*>& models, double conf);
// The calibration of ScoreCalibration: `gts` the instances to keep found (visible enough), `gts_any_visib` every
// instance of the images (for the false positives).
ScoreCalibration calibrateScores(const std::vector<GtPose>& gts, const std::vector<GtPose>& gts_any_visib,
                                 const std::vector<PoseEstimate>& estimates,
                                 const std::vector<std::pair<int, int>>& images,
                                 const std::map<int, const ScoringModel*>& models, double keep = 0.99);
// The fraction and distribution of NegativeStats from per-image highest scores; `names` are the images' paths
// or file names, in the same order (only their file names are kept).
NegativeStats negativeStats(std::string folder, const std::vector<std::string>& names, std::vector<double> max_scores, double conf);

// Scores estimates against the split's ground truth with scorePoses (models from DATASET/models), and, with
// fp_conf >= 0, counts false positives from that score on every scored image and calibrates the scores
// (EvalReport::calibration).
Result<EvalReport> evaluate(const std::string& dataset_dir, const std::vector<PoseEstimate>& estimates,
                            const EvalOptions& opts = {});

// DIR/obj_XXXXXX.ply in its file's own frame (BOP's poses refer to it), metres.
Result<model::Model> loadBopModel(const std::string& models_dir, int obj_id);
// The model of one object as scoring uses it: DIR/obj_XXXXXX.ply in its own frame, with `info`'s diameter and
// symmetries (its entry of DIR/models_info.json).
Result<ScoringModel> loadScoringModel(const std::string& models_dir, int obj_id, const generator::bop::ModelInfo& info);
// The box depth's support points of that model (geometry::supportPoints of its vertices, model frame, metres):
// training on a BOP folder and `eval --depth box` on one both take them from here.
Result<std::vector<Eigen::Vector3d>> loadSupportPoints(const std::string& models_dir, int obj_id, const generator::bop::ModelInfo& info);

// The split folder: DATASET/split, or (split empty) the only folder of the dataset holding scene folders.
Result<std::string> findSplit(const std::string& dataset_dir, const std::string& split);

std::string formatReport(const EvalReport& r);
// One line: the fraction of object-free photos with a detection, and their highest scores.
std::string formatNegatives(const NegativeStats& n);
// {"objects": [{obj_id, name, count, add_s_01d, proj2d_5px, cm5deg5, rot_err_med_deg, trans_err_med_mm}, ...],
//  "mean": {same metric keys},
//  "false_positives": {conf, images, detections, false_positives, per_image, images_with_fp,
//                      "calibration": {keep, threshold, true_detections, gt_instances, false_positives, per_image},
//                      "negatives": {folder, conf, images, images_with_detection, fraction, max_score_median, max_score_max,
//                                    max_score_histogram (10 bins of 0.1)}}}  (each part when measured)
std::string reportJson(const EvalReport& r);

}  // namespace yk6d::eval
