#include "yk6d/eval/evaluate.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <stdexcept>

#include "yk6d/core/atomic_file.hpp"
#include "yk6d/core/csv.hpp"
#include "yk6d/core/stats.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/geometry/box_depth.hpp"
#include "yk6d/geometry/metrics.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/model/model.hpp"

namespace yk6d::eval {

namespace fs = std::filesystem;
namespace bop = generator::bop;

namespace {

// Space-separated numbers (the R and t cells of a BOP results CSV), exactly n of them, all finite.
bool parseNumbers(const std::string& s, size_t n, std::vector<double>& out) {
  std::istringstream in(s);
  std::string tok;
  out.clear();
  while (in >> tok) {
    double v;
    if (!csv::parseNumber(tok, v) || !std::isfinite(v)) return false;
    out.push_back(v);
  }
  return out.size() == n;
}

}  // namespace

// The split to score: the named one, or the only folder of the dataset that holds scene folders.
Result<std::string> findSplit(const std::string& dataset_dir, const std::string& split) {
  std::error_code ec;
  if (!fs::is_directory(dataset_dir, ec)) return makeError(dataset_dir, "dataset folder does not exist");
  if (!split.empty()) return (fs::path(dataset_dir) / split).string();
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator(dataset_dir, ec)) {
    if (!e.is_directory() || e.path().filename() == "models") continue;
    for (const auto& s : fs::directory_iterator(e.path(), ec))
      if (fs::exists(s.path() / "scene_gt.json")) {
        found.push_back(e.path().string());
        break;
      }
  }
  if (found.empty()) return makeError(dataset_dir, "no split folder with scenes (scene_gt.json) found");
  if (found.size() > 1) return makeError(dataset_dir, "several splits; choose one with --split");
  return found.front();
}

Result<bool> writeBopResultsCsv(const std::string& path, const std::vector<PoseEstimate>& estimates) {
  std::ostringstream out;
  out << "scene_id,im_id,obj_id,score,R,t,time\n" << std::setprecision(9);
  for (const auto& e : estimates) {
    out << e.scene_id << "," << e.im_id << "," << e.obj_id << "," << e.score << ",";
    for (int i = 0; i < 9; ++i) out << (i ? " " : "") << e.pose.R_m2c(i / 3, i % 3);
    out << ",";
    for (int i = 0; i < 3; ++i) out << (i ? " " : "") << e.pose.t_m2c[i] * 1000.0;
    out << "," << e.time_s << "\n";
  }
  return writeTextAtomic(path, out.str());
}

Result<std::vector<PoseEstimate>> readBopResultsCsv(const std::string& path) {
  auto rows = csv::readFile(path);
  if (!rows) return makeError(path, "cannot open results file");
  std::vector<PoseEstimate> out;
  std::vector<double> nums;
  for (const csv::Row& row : *rows) {
    const auto& f = row.cells;
    if (row.line_no == 1 && f[0] == "scene_id") continue;  // header
    auto bad = [&](const std::string& why) { return makeError(path + ":" + std::to_string(row.line_no), why); };
    if (f.size() != 7) return bad("expected 7 fields scene_id,im_id,obj_id,score,R,t,time, got " + std::to_string(f.size()));
    PoseEstimate e;
    if (!csv::parseInt(f[0], e.scene_id) || !csv::parseInt(f[1], e.im_id) || !csv::parseInt(f[2], e.obj_id))
      return bad("scene_id, im_id and obj_id must be integers");
    if (!csv::parseNumber(f[3], e.score) || !std::isfinite(e.score)) return bad("score is not a finite number");
    if (!parseNumbers(f[4], 9, nums)) return bad("R must be 9 numbers separated by spaces (row-major)");
    for (int i = 0; i < 9; ++i) e.pose.R_m2c(i / 3, i % 3) = nums[static_cast<size_t>(i)];
    if (!parseNumbers(f[5], 3, nums)) return bad("t must be 3 numbers separated by spaces (mm)");
    e.pose.t_m2c = Eigen::Vector3d(nums[0], nums[1], nums[2]) * 1e-3;
    if (!csv::parseNumber(f[6], e.time_s) || !std::isfinite(e.time_s)) return bad("time is not a number");
    out.push_back(e);
  }
  return out;
}

ScoringModel::ScoringModel(std::string name, std::vector<Eigen::Vector3d> pts_model, double diameter, geometry::Symmetries symmetries)
    : name_(std::move(name)), pts_(std::move(pts_model)), diameter_(diameter), sym_(std::move(symmetries)) {
  transforms_ = sym_.transforms(0.5 * diameter_, 0.01 * diameter_);
  box_ = geometry::Box3::fromPoints(pts_);
  if (!sym_.empty()) adds_ = std::make_shared<geometry::AddSScorer>(pts_);
}

Eigen::Vector4d ScoringModel::projectedBox(const geometry::Pose& pose, const geometry::PinholeCamera& camera) const {
  Eigen::Vector4d b(INFINITY, INFINITY, -INFINITY, -INFINITY);
  for (const Eigen::Vector3d& p_model : box_.corners()) {
    const Eigen::Vector3d p_cam = pose.apply(p_model);
    if (p_cam.z() <= 1e-6) continue;  // a corner behind the camera: the box is what lies in front
    const Eigen::Vector2d uv = camera.project(p_cam);
    b = Eigen::Vector4d(std::min(b[0], uv.x()), std::min(b[1], uv.y()), std::max(b[2], uv.x()), std::max(b[3], uv.y()));
  }
  if (!(b[0] < b[2])) return Eigen::Vector4d::Constant(NAN);
  return b;
}

double ScoringModel::addError(const geometry::Pose& est, const geometry::Pose& gt) const {
  return adds_ ? adds_->error(est, gt) : geometry::addError(pts_, est, gt);
}

Result<std::vector<Eigen::Vector3d>> loadSupportPoints(const std::string& models_dir, int obj_id, const bop::ModelInfo& info) {
  auto sm = loadScoringModel(models_dir, obj_id, info);
  if (!sm) return Error{sm.error()};
  return geometry::supportPoints(sm->points());
}

Result<model::Model> loadBopModel(const std::string& models_dir, int obj_id) {
  char name[32];
  std::snprintf(name, sizeof name, "obj_%06d.ply", obj_id);
  model::LoadOptions lo;
  lo.recentre = false;  // GT poses refer to the PLY's own frame
  lo.load_textures = false;
  return model::loadModel((fs::path(models_dir) / name).string(), lo);
}

Result<ScoringModel> loadScoringModel(const std::string& models_dir, int obj_id, const bop::ModelInfo& info) {
  auto m = loadBopModel(models_dir, obj_id);
  if (!m) return Error{m.error()};
  char name[32];
  std::snprintf(name, sizeof name, "obj_%06d", obj_id);
  return ScoringModel(name, m->points(), info.diameter, info.symmetries);
}


Result<EvalReport> scorePoses(const std::vector<GtPose>& gts, const std::vector<PoseEstimate>& estimates,
                              const std::map<int, const ScoringModel*>& models) {
  // Estimates by (scene, image, object), best score first.
  std::map<std::tuple<int, int, int>, std::vector<const PoseEstimate*>> by_key;
  for (const auto& e : estimates) by_key[{e.scene_id, e.im_id, e.obj_id}].push_back(&e);
  for (auto& [k, v] : by_key)
    std::stable_sort(v.begin(), v.end(), [](const PoseEstimate* a, const PoseEstimate* b) { return a->score > b->score; });
  // GT instances by the same key, in input order.
  std::map<std::tuple<int, int, int>, std::vector<const GtPose*>> gt_by_key;
  for (const auto& g : gts) gt_by_key[{g.scene_id, g.im_id, g.obj_id}].push_back(&g);

  struct Errors {
    std::vector<double> add_ok, proj_ok, cm_ok, rot_deg, trans_mm, det, mssd, mspd;
  };
  std::map<int, Errors> per_obj;
  EvalReport report;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  for (const auto& [key, list] : gt_by_key) {
    const int obj_id = std::get<2>(key);
    const auto mit = models.find(obj_id);
    if (mit == models.end() || !mit->second) return makeError("scoring: no model for object " + std::to_string(obj_id));
    const ScoringModel& m = *mit->second;
    std::vector<const PoseEstimate*> matched(list.size(), nullptr);
    auto it = by_key.find(key);
    if (it != by_key.end()) {
      for (const PoseEstimate* e : it->second) {
        int best = -1;
        double best_err = kInf;
        for (size_t g = 0; g < list.size(); ++g) {
          if (matched[g]) continue;
          const double err = m.addError(e->pose, list[g]->pose);
          if (best < 0 || err < best_err) {
            best_err = err;
            best = static_cast<int>(g);
          }
        }
        if (best < 0) break;
        matched[static_cast<size_t>(best)] = e;
      }
    }
    Errors& er = per_obj[obj_id];
    for (size_t g = 0; g < list.size(); ++g) {
      const GtPose& gt = *list[g];
      if (!matched[g]) {
        ++report.missing;
        er.add_ok.push_back(0);
        er.proj_ok.push_back(0);
        er.cm_ok.push_back(0);
        er.rot_deg.push_back(180.0);
        er.trans_mm.push_back(kInf);
        er.mssd.push_back(0);
        er.mspd.push_back(0);
        if (std::isfinite(gt.box_visib[0])) er.det.push_back(0);
        continue;
      }
      const PoseEstimate& est = *matched[g];
      // The GT equivalent closest to the estimate (the GT pose itself without symmetries).
      const geometry::Pose gt_eq = geometry::closestEquivalent(gt.pose, m.symmetries(), est.pose.R_m2c);
      er.add_ok.push_back(geometry::addCorrect(m.addError(est.pose, gt.pose), m.diameter(), 0.1) ? 1 : 0);
      er.proj_ok.push_back(geometry::projectionErrorSymmetric(m.points(), est.pose, gt.pose, gt.camera, m.transforms()) < 5.0 ? 1 : 0);
      er.cm_ok.push_back(geometry::cm5deg5Correct(est.pose, gt_eq) ? 1 : 0);
      er.rot_deg.push_back(geometry::radToDeg(geometry::rotationErrorRad(est.pose, gt_eq)));
      er.trans_mm.push_back(geometry::translationError(est.pose, gt_eq) * 1e3);
      er.mssd.push_back(geometry::mssdRecall(geometry::mssdError(m.points(), est.pose, gt.pose, m.transforms()), m.diameter()));
      er.mspd.push_back(geometry::mspdRecall(geometry::mspdError(m.points(), est.pose, gt.pose, gt.camera, m.transforms()), gt.camera.width));
      if (std::isfinite(gt.box_visib[0]) && std::isfinite(est.box[0])) er.det.push_back(geometry::boxIou(est.box, gt.box_visib) >= 0.5 ? 1 : 0);
    }
  }
  auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return v.empty() ? 0.0 : s / static_cast<double>(v.size());
  };
  for (const auto& [obj_id, er] : per_obj) {
    ObjectMetrics o;
    o.obj_id = obj_id;
    o.name = models.at(obj_id)->name();
    o.count = static_cast<int>(er.add_ok.size());
    o.add_s_01d = mean(er.add_ok);
    o.proj2d_5px = mean(er.proj_ok);
    o.cm5deg5 = mean(er.cm_ok);
    o.rot_err_med_deg = median(er.rot_deg);
    o.trans_err_med_mm = median(er.trans_mm);
    o.det_iou50 = er.det.empty() ? -1 : mean(er.det);
    o.mssd_recall = mean(er.mssd);
    o.mspd_recall = mean(er.mspd);
    report.objects.push_back(o);
  }
  if (report.objects.empty()) return makeError("scoring: no ground-truth instances to score");
  ObjectMetrics& M = report.mean;
  M.name = "mean";
  M.det_iou50 = 0;
  int with_det = 0;
  for (const auto& o : report.objects) {
    const double w = 1.0 / static_cast<double>(report.objects.size());
    M.count += o.count;
    M.add_s_01d += w * o.add_s_01d;
    M.proj2d_5px += w * o.proj2d_5px;
    M.cm5deg5 += w * o.cm5deg5;
    M.rot_err_med_deg += w * o.rot_err_med_deg;
    M.trans_err_med_mm += w * o.trans_err_med_mm;
    M.mssd_recall += w * o.mssd_recall;
    M.mspd_recall += w * o.mspd_recall;
    if (o.det_iou50 >= 0) {
      M.det_iou50 += o.det_iou50;
      ++with_det;
    }
  }
  M.det_iou50 = with_det ? M.det_iou50 / with_det : -1;
  return report;
}

namespace {

// Greedy matching of countFalsePositives: per image, estimates by score (highest first) take the unmatched GT
// instance of their object with the highest projected-box IoU >= 0.5. Returns, per estimate, the GT it took (-1
// for none); `gt_best` gets each GT's highest matched score (-1 unmatched).
std::vector<int> matchByBox(const std::vector<GtPose>& gts, const std::vector<PoseEstimate>& estimates,
                            const std::map<int, const ScoringModel*>& models, std::vector<double>& gt_best) {
  std::map<std::pair<int, int>, std::vector<size_t>> gt_by_image, est_by_image;
  for (size_t g = 0; g < gts.size(); ++g) gt_by_image[{gts[g].scene_id, gts[g].im_id}].push_back(g);
  for (size_t e = 0; e < estimates.size(); ++e) est_by_image[{estimates[e].scene_id, estimates[e].im_id}].push_back(e);
  std::vector<int> match(estimates.size(), -1);
  gt_best.assign(gts.size(), -1.0);
  std::vector<Eigen::Vector4d> gt_box(gts.size(), Eigen::Vector4d::Constant(NAN));
  for (size_t g = 0; g < gts.size(); ++g) {
    const auto m = models.find(gts[g].obj_id);
    if (m != models.end() && m->second) gt_box[g] = m->second->projectedBox(gts[g].pose, gts[g].camera);
  }
  for (auto& [image, list] : est_by_image) {
    std::stable_sort(list.begin(), list.end(), [&](size_t a, size_t b) { return estimates[a].score > estimates[b].score; });
    const auto git = gt_by_image.find(image);
    if (git == gt_by_image.end()) continue;
    std::vector<bool> taken(gts.size(), false);
    for (size_t e : list) {
      const PoseEstimate& est = estimates[e];
      const auto m = models.find(est.obj_id);
      if (m == models.end() || !m->second) continue;
      double best_iou = 0.5;
      int best = -1;
      for (size_t g : git->second) {
        if (taken[g] || gts[g].obj_id != est.obj_id || !std::isfinite(gt_box[g][0])) continue;
        const Eigen::Vector4d box = m->second->projectedBox(est.pose, gts[g].camera);
        if (!std::isfinite(box[0])) continue;
        const double iou = geometry::boxIou(box, gt_box[g]);
        if (iou >= best_iou) {
          best_iou = iou;
          best = static_cast<int>(g);
        }
      }
      if (best < 0) continue;
      taken[static_cast<size_t>(best)] = true;
      match[e] = best;
      gt_best[static_cast<size_t>(best)] = std::max(gt_best[static_cast<size_t>(best)], est.score);
    }
  }
  return match;
}

std::vector<PoseEstimate> onImages(const std::vector<PoseEstimate>& estimates, const std::vector<std::pair<int, int>>& images) {
  const std::set<std::pair<int, int>> wanted(images.begin(), images.end());
  std::vector<PoseEstimate> out;
  for (const auto& e : estimates)
    if (wanted.count({e.scene_id, e.im_id})) out.push_back(e);
  return out;
}

}  // namespace

FalsePositiveStats countFalsePositives(const std::vector<GtPose>& gts, const std::vector<PoseEstimate>& estimates_all,
                                       const std::vector<std::pair<int, int>>& images,
                                       const std::map<int, const ScoringModel*>& models, double conf) {
  FalsePositiveStats st;
  st.conf = conf;
  const std::set<std::pair<int, int>> unique_images(images.begin(), images.end());
  st.images = static_cast<int>(unique_images.size());
  std::vector<PoseEstimate> estimates;
  for (const auto& e : onImages(estimates_all, images))
    if (e.score >= conf) estimates.push_back(e);
  std::vector<double> gt_best;
  const std::vector<int> match = matchByBox(gts, estimates, models, gt_best);
  std::set<std::pair<int, int>> with_fp;
  for (size_t e = 0; e < estimates.size(); ++e) {
    ++st.detections;
    if (match[e] >= 0) continue;
    ++st.false_positives;
    with_fp.insert({estimates[e].scene_id, estimates[e].im_id});
  }
  st.images_with_fp = static_cast<int>(with_fp.size());
  return st;
}

ScoreCalibration calibrateScores(const std::vector<GtPose>& gts, const std::vector<GtPose>& gts_any_visib,
                                 const std::vector<PoseEstimate>& estimates,
                                 const std::vector<std::pair<int, int>>& images,
                                 const std::map<int, const ScoringModel*>& models, double keep) {
  ScoreCalibration c;
  c.keep = keep;
  c.gt_instances = static_cast<int>(gts.size());
  std::vector<double> gt_best;
  matchByBox(gts, onImages(estimates, images), models, gt_best);
  std::vector<double> scores;
  for (double s : gt_best)
    if (s >= 0) scores.push_back(s);
  c.true_detections = static_cast<int>(scores.size());
  if (!scores.empty()) {
    // The largest threshold with at least ceil(keep x n) scores at or above it.
    std::sort(scores.begin(), scores.end(), std::greater<double>());
    const size_t need = static_cast<size_t>(std::ceil(keep * static_cast<double>(scores.size()) - 1e-9));
    c.threshold = scores[std::clamp<size_t>(need, 1, scores.size()) - 1];
  }
  c.at_threshold = countFalsePositives(gts_any_visib, estimates, images, models, c.threshold);
  return c;
}

NegativeStats negativeStats(std::string folder, const std::vector<std::string>& names, std::vector<double> max_scores, double conf) {
  if (names.size() != max_scores.size())
    throw std::invalid_argument("negativeStats: " + std::to_string(names.size()) + " names for " + std::to_string(max_scores.size()) + " scores");
  NegativeStats n;
  n.folder = std::move(folder);
  n.conf = conf;
  n.images = static_cast<int>(max_scores.size());
  for (double s : max_scores)
    if (s >= conf) ++n.images_with_detection;
  n.max_scores = std::move(max_scores);
  for (const auto& name : names) n.names.push_back(std::filesystem::path(name).filename().string());
  return n;
}

std::vector<std::pair<std::string, double>> NegativeStats::firing() const {
  std::vector<std::pair<std::string, double>> f;
  for (size_t i = 0; i < max_scores.size(); ++i)
    if (max_scores[i] >= conf) f.emplace_back(i < names.size() ? names[i] : std::to_string(i), max_scores[i]);
  std::sort(f.begin(), f.end(), [](const auto& a, const auto& b) { return a.second != b.second ? a.second > b.second : a.first < b.first; });
  return f;
}

Result<EvalReport> evaluate(const std::string& dataset_dir, const std::vector<PoseEstimate>& estimates, const EvalOptions& opts) {
  auto split = findSplit(dataset_dir, opts.split);
  if (!split) return Error{split.error()};
  auto reader = bop::Reader::open(split.value());
  if (!reader) return Error{reader.error()};
  const std::string models_dir = reader->modelsDir();
  auto infos = bop::readModelsInfo((fs::path(models_dir) / "models_info.json").string());
  if (!infos) return Error{infos.error()};

  // An estimate of an object the dataset has no model of cannot be scored: say so rather than drop it.
  for (const auto& e : estimates)
    if (!infos->count(e.obj_id))
      return makeError(models_dir, "models_info.json has no object " + std::to_string(e.obj_id) + " (obj_id of an estimate for scene " +
                                       std::to_string(e.scene_id) + ", image " + std::to_string(e.im_id) + ")");
  const auto learnt = [&](int obj_id) { return opts.objects.empty() || std::find(opts.objects.begin(), opts.objects.end(), obj_id) != opts.objects.end(); };
  std::vector<GtPose> gts, gts_calib, gts_any_visib;  // scored instances; to keep found; every instance (false positives)
  std::vector<std::pair<int, int>> scored_images;
  std::vector<bop::ImageGt> used;  // for the fallback warnings
  int no_visib_fract = 0;
  for (int scene_id : reader->sceneIds()) {
    auto images = reader->scene(scene_id);
    if (!images) return Error{images.error()};
    for (const auto& img : images.value()) {
      if (!opts.images.empty() && std::find(opts.images.begin(), opts.images.end(), std::make_pair(scene_id, img.im_id)) == opts.images.end()) continue;
      scored_images.emplace_back(scene_id, img.im_id);
      used.push_back(img);
      for (const auto& g : img.instances) {
        if (!learnt(g.obj_id)) continue;
        if (!g.visib_fract) ++no_visib_fract;
        GtPose gp;
        gp.scene_id = scene_id;
        gp.im_id = img.im_id;
        gp.obj_id = g.obj_id;
        gp.pose = g.pose;
        gp.camera = img.camera;
        gts_any_visib.push_back(gp);
        if (!(g.visib_fract && *g.visib_fract < opts.visib_min)) gts.push_back(gp);
        if (!(g.visib_fract && *g.visib_fract < std::max(opts.visib_min, opts.calib_visib))) gts_calib.push_back(gp);
      }
    }
  }
  if (const std::string w = bop::cameraFallbackWarning(split.value(), used); !w.empty()) std::fprintf(stderr, "%s\n", w.c_str());
  if (no_visib_fract > 0 && (opts.visib_min > 0 || (opts.fp_conf >= 0 && opts.calib_visib > 0)))
    std::fprintf(stderr, "warning: %s: %d instance(s) have no visib_fract (no scene_gt_info.json), so the visibility filter keeps them\n",
                 split.value().c_str(), no_visib_fract);
  std::map<int, ScoringModel> models;
  std::map<int, const ScoringModel*> ptrs;
  auto load = [&](int obj_id) -> Result<bool> {
    if (models.count(obj_id)) return true;
    auto m = loadScoringModel(models_dir, obj_id, infos->at(obj_id));
    if (!m) return Error{m.error()};
    ptrs[obj_id] = &models.emplace(obj_id, std::move(m).value()).first->second;
    return true;
  };
  for (const auto& g : gts) {
    if (!infos->count(g.obj_id)) return makeError(models_dir, "models_info.json has no object " + std::to_string(g.obj_id));
    if (auto ok = load(g.obj_id); !ok) return Error{ok.error()};
  }
  // Objects seen only barely count for false positives; without a loadable model nothing matches them.
  for (const auto& g : gts_any_visib)
    if (opts.fp_conf >= 0 && infos->count(g.obj_id)) (void)load(g.obj_id);
  std::map<int, const ScoringModel*> scored;
  for (const auto& g : gts) scored[g.obj_id] = ptrs.at(g.obj_id);
  auto r = scorePoses(gts, estimates, scored);
  if (!r) return makeError(split.value(), r.error());
  if (opts.fp_conf >= 0) {
    std::vector<PoseEstimate> learnt_estimates;
    for (const auto& e : estimates)
      if (learnt(e.obj_id)) learnt_estimates.push_back(e);
    r->false_positives = countFalsePositives(gts_any_visib, learnt_estimates, scored_images, ptrs, opts.fp_conf);
    const auto calibration = calibrateScores(gts_calib, gts_any_visib, learnt_estimates, scored_images, ptrs, /*keep=*/0.99);
    if (calibration.true_detections > 0) r->calibration = calibration;  // nothing found: nothing to calibrate
  }
  return r;
}

namespace {

// The photos' highest scores, for the text and the JSON.
struct MaxScoreSummary {
  double median = 0, p90 = 0, max = 0;
};
MaxScoreSummary summarize(const NegativeStats& n) {
  std::vector<double> s = n.max_scores;
  if (s.empty()) return {};
  std::sort(s.begin(), s.end());
  return {median(s), s[std::min(s.size() - 1, static_cast<size_t>(0.9 * static_cast<double>(s.size())))], s.back()};
}

}  // namespace

std::string formatNegatives(const NegativeStats& n) {
  const MaxScoreSummary m = summarize(n);
  char line[256];
  std::snprintf(line, sizeof line,
                ": %d of %d object-free images (%.1f%%) with a detection at score >= %.3f; highest score per image: median %.3f, "
                "p90 %.3f, max %.3f\n",
                n.images_with_detection, n.images, 100.0 * n.fraction(), n.conf, m.median, m.p90, m.max);
  std::string out = "negatives " + n.folder + line;
  // The ones that fire, highest first: the pictures to look at (`yk6d predict --source` draws them).
  const auto firing = n.firing();
  constexpr size_t kShown = 8;
  for (size_t i = 0; i < firing.size() && i < kShown; ++i) {
    std::snprintf(line, sizeof line, " %.3f", firing[i].second);
    out += (i ? ", " : "  firing: ") + firing[i].first + line;  // the name whole, however long
  }
  if (firing.size() > kShown) out += " and " + std::to_string(firing.size() - kShown) + " more (all in --json)";
  if (!firing.empty()) out += "\n";
  return out;
}

std::string formatReport(const EvalReport& r) {
  std::ostringstream os;
  char line[256];
  std::snprintf(line, sizeof line, "%-12s %6s %10s %10s %9s %12s %13s %8s %8s\n", "object", "count", "ADD(-S)0.1d", "2D 5px",
                "5cm5deg", "rot med deg", "trans med mm", "AR_MSSD", "AR_MSPD");
  os << line;
  auto row = [&](const ObjectMetrics& o) {
    std::snprintf(line, sizeof line, "%-12s %6d %10.3f %10.3f %9.3f %12.2f %13.1f %8.3f %8.3f\n", o.name.c_str(), o.count, o.add_s_01d,
                  o.proj2d_5px, o.cm5deg5, o.rot_err_med_deg, o.trans_err_med_mm, o.mssd_recall, o.mspd_recall);
    os << line;
  };
  for (const auto& o : r.objects) row(o);
  row(r.mean);
  if (r.missing) os << r.missing << " ground-truth instances had no estimate (scored as wrong)\n";
  if (r.false_positives) {
    const auto& f = *r.false_positives;
    std::snprintf(line, sizeof line, "false positives at score >= %.3f: %d of %d detections, %.3f per image, in %d of %d images\n", f.conf,
                  f.false_positives, f.detections, f.perImage(), f.images_with_fp, f.images);
    os << line;
  }
  if (r.calibration) {
    const auto& c = *r.calibration;
    std::snprintf(line, sizeof line, "score keeping %.0f%% of the %d true detections (of %d instances): %.3f, with %d false positives (%.3f per image)\n",
                  100.0 * c.keep, c.true_detections, c.gt_instances, c.threshold, c.at_threshold.false_positives, c.at_threshold.perImage());
    os << line;
  }
  if (r.negatives) os << formatNegatives(*r.negatives);
  return os.str();
}

std::string reportJson(const EvalReport& r) {
  auto metrics = [](const ObjectMetrics& o) {
    nlohmann::ordered_json j;
    j["add_s_01d"] = o.add_s_01d;
    j["proj2d_5px"] = o.proj2d_5px;
    j["cm5deg5"] = o.cm5deg5;
    j["rot_err_med_deg"] = o.rot_err_med_deg;
    // JSON has no infinity: a median over mostly missing estimates is written as null.
    j["trans_err_med_mm"] = std::isfinite(o.trans_err_med_mm) ? nlohmann::ordered_json(o.trans_err_med_mm) : nullptr;
    j["mssd_recall"] = o.mssd_recall;
    j["mspd_recall"] = o.mspd_recall;
    return j;
  };
  nlohmann::ordered_json j;
  if (!r.objects.empty()) j["objects"] = nlohmann::ordered_json::array();  // none: only photos were scored (--negatives)
  for (const auto& o : r.objects) {
    nlohmann::ordered_json e;
    e["obj_id"] = o.obj_id;
    e["name"] = o.name;
    e["count"] = o.count;
    const nlohmann::ordered_json m = metrics(o);  // named: items() of a temporary would dangle
    for (const auto& [k, v] : m.items()) e[k] = v;
    j["objects"].push_back(e);
  }
  if (!r.objects.empty()) j["mean"] = metrics(r.mean);
  if (r.false_positives || r.calibration || r.negatives) {
    nlohmann::ordered_json fp;
    if (r.false_positives) {
      const auto& f = *r.false_positives;
      fp["conf"] = f.conf;
      fp["images"] = f.images;
      fp["detections"] = f.detections;
      fp["false_positives"] = f.false_positives;
      fp["per_image"] = f.perImage();
      fp["images_with_fp"] = f.images_with_fp;
    }
    if (r.calibration) {
      const auto& c = *r.calibration;
      fp["calibration"] = {{"keep", c.keep},
                           {"threshold", c.threshold},
                           {"true_detections", c.true_detections},
                           {"gt_instances", c.gt_instances},
                           {"false_positives", c.at_threshold.false_positives},
                           {"per_image", c.at_threshold.perImage()}};
    }
    if (r.negatives) {
      const auto& n = *r.negatives;
      const MaxScoreSummary m = summarize(n);
      std::vector<int> hist(10, 0);  // highest score per image in bins of 0.1
      for (double x : n.max_scores) ++hist[static_cast<size_t>(std::clamp(static_cast<int>(x * 10.0), 0, 9))];
      fp["negatives"] = {{"folder", n.folder},
                         {"conf", n.conf},
                         {"images", n.images},
                         {"images_with_detection", n.images_with_detection},
                         {"fraction", n.fraction()},
                         {"max_score_median", m.median},
                         {"max_score_max", m.max},
                         {"max_score_histogram", hist}};
      nlohmann::ordered_json firing = nlohmann::ordered_json::array();
      for (const auto& [name, score] : n.firing()) firing.push_back({{"image", name}, {"score", score}});
      fp["negatives"]["firing"] = firing;
    }
    j["false_positives"] = fp;
  }
  return j.dump(2) + "\n";
}

}  // namespace yk6d::eval
