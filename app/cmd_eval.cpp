// yk6d eval --results R.csv --data DIR: scores a BOP results CSV (any method's) against a BOP split.
// yk6d eval --weights W --data DIR: runs the network first (runs/eval/<name>/results.csv, overlays/), then scores.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>

#include "commands.hpp"
#include "yk6d/core/atomic_file.hpp"
#include "yk6d/generator/backgrounds.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/bop_source.hpp"
#include "yk6d/eval/evaluate.hpp"
#include "yk6d/eval/verify.hpp"
#include "yk6d/trainer/inference/infer.hpp"
#include "yk6d/trainer/inference/threads.hpp"
#include "yk6d/trainer/training/train.hpp"
#include "yk6d/trainer/weights/load_net.hpp"

namespace fs = std::filesystem;

namespace yk6d::app {

namespace {

void writeJson(const std::string& path, const std::string& text) {
  if (path.empty()) return;
  writeTextAtomic(path, text).take();
}

// The network half of `eval --weights`: runs the network on the split and writes results.csv into out_dir;
// *obj_ids = the objects the network knows.
std::string predictToCsv(const std::string& weights, const std::string& data, const std::string& split, const std::string& model_cfg,
                         double conf, int imgsz, const std::string& out_dir, int overlays, const std::vector<std::pair<int, int>>& images,
                         std::vector<int>* obj_ids, const std::string& pose, const std::string& depth, std::optional<bool> rect) {
  trainer::setTorchThreads(0);
  trainer::LoadedNet ln = trainer::loadNet(weights, model_cfg).take();
  const trainer::DepthSource depth_source = trainer::parseDepthSource(depth).take();
  // Checkpoints from before the box depth carry no support points: the dataset's models give them (only the
  // box depth reads them, and sigma needs no models folder). An object the dataset lacks keeps none: scoring
  // then names it.
  if (depth_source != trainer::DepthSource::Sigma) {
    const std::string models_dir = (fs::path(data) / "models").string();
    const auto infos = generator::bop::readModelsInfo((fs::path(models_dir) / "models_info.json").string()).take();
    for (auto& o : ln.meta.objects.objects) {
      const auto it = infos.find(o.obj_id);
      if (!o.support.empty() || it == infos.end()) continue;
      o.support = eval::loadSupportPoints(models_dir, o.obj_id, it->second).take();
    }
  }
  if (obj_ids)
    for (const auto& o : ln.meta.objects.objects) obj_ids->push_back(o.obj_id);
  trainer::InferOptions io;
  io.decode.conf = conf;
  io.decode.pose = trainer::parsePoseSource(pose).take();
  io.decode.depth = depth_source;
  io.imgsz = imgsz;
  io.rect = rect;
  io.overlay_dir = overlays > 0 ? (fs::path(out_dir) / "overlays").string() : "";
  io.max_overlays = overlays;
  io.images = images;
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) throw Failure(out_dir + ": cannot create folder: " + ec.message());
  const auto est = trainer::predictBop(ln, data, split, io).take();
  const std::string csv = (fs::path(out_dir) / "results.csv").string();
  eval::writeBopResultsCsv(csv, est).take();
  return csv;
}

// `eval --negatives DIR`: the highest detection score on each of DIR's photos (0 without any).
std::vector<double> negativeMaxScores(const std::string& weights, const std::vector<std::string>& images, const std::string& model_cfg, int imgsz,
                                      std::optional<bool> rect) {
  trainer::setTorchThreads(0);
  trainer::LoadedNet ln = trainer::loadNet(weights, model_cfg).take();
  trainer::InferOptions io;
  io.decode.conf = 0.0;  // every score: the distribution is reported
  io.decode.max_det = 1;
  io.imgsz = imgsz;
  io.rect = rect;
  // Scores do not depend on K: any camera will do (predictImages scales it to each image).
  const auto dets = trainer::predictImages(ln, images, geometry::PinholeCamera::fromIntrinsics(500, 500, 319.5, 239.5, 640, 480), io).take();
  std::vector<double> max_scores;
  for (const auto& d : dets) {
    double m = 0;
    for (const auto& x : d) m = std::max(m, x.score);
    max_scores.push_back(m);
  }
  return max_scores;
}

}  // namespace

void registerEval(CLI::App& app) {
  auto* cmd = app.add_subcommand("eval", "Score pose estimates (BOP results CSV) on a BOP split: ADD(-S) 0.1d, 2D 5 px, 5 cm 5 deg");
  struct Opts {
    std::string results, weights, model, data, split, json, targets, negatives, project = "runs/eval", name = "exp", pose = "head", depth = "sigma";
    double visib_min = 0.0;
    std::vector<int> objects;
    double conf = 0.0;  // the best detection per object is scored, however unsure (LINEMOD protocol)
    double fp_conf = -1;  // false positives from: the checkpoint's calibrated threshold, else 0.25
    double calib_visib = 0.5;
    int imgsz = 0, overlays = 16;
    bool square = false, rect = false, verify = false;
  };
  auto o = std::make_shared<Opts>();
  auto* res = cmd->add_option("--results", o->results, "BOP results CSV: scene_id,im_id,obj_id,score,R,t,time (R row-major, t in mm)");
  auto* w = cmd->add_option("--weights", o->weights, "Or: a checkpoint to run on the split first (weights/best.pt)");
  res->excludes(w);
  cmd->add_option("--model", o->model, "With --weights: network config to rebuild (default: the checkpoint's)");
  auto* conf_opt = cmd->add_option("--conf", o->conf, "With --weights: minimum detection score")->capture_default_str();
  cmd->add_option("--imgsz", o->imgsz, "With --weights: network input side (default: the training one)");
  auto* sq = cmd->add_flag("--square", o->square, "With --weights: pad every image to imgsz x imgsz (default: as the checkpoint was trained)");
  cmd->add_flag("--rect", o->rect, "With --weights: pad each side only to a multiple of 32 (default: as the checkpoint was trained)")->excludes(sq);
  auto* pose_opt = cmd->add_option("--pose", o->pose, "With --weights: pose from the head (the paper), pnp (solvePnP on the keypoints) or fused (PnP from the head's pose)")
      ->capture_default_str()
      ->check(CLI::IsMember({"head", "pnp", "fused"}));
  auto* depth_opt = cmd->add_option("--depth", o->depth, "With --weights: the head pose's depth from sigma (the paper), box (the detection box's size given the "
                                  "rotation) or nearer (the nearer of the two: a visible box bounds the depth from above)")
      ->capture_default_str()
      ->check(CLI::IsMember({"sigma", "box", "nearer"}));
  auto* overlays_opt = cmd->add_option("--overlays", o->overlays, "With --weights: images drawn with predicted (magenta) and GT (green) boxes")->capture_default_str();
  cmd->add_option("--project", o->project, "With --weights: output project folder")->capture_default_str();
  cmd->add_option("--name", o->name, "With --weights: run name")->capture_default_str();
  auto* fp_opt = cmd->add_option("--fp-conf", o->fp_conf,
                  "Score from which a detection counts as one (false positives, --negatives; default: the checkpoint's calibrated threshold, else 0.25)");
  cmd->add_option("--calib-visib", o->calib_visib, "The 99% score calibration keeps the detections of instances at least this visible (train's calib_visib)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--negatives", o->negatives, "With --weights: also score a folder of photos that show none of the objects (images with a detection)");
  cmd->add_option("--data", o->data, "BOP dataset folder (with models/); optional with --negatives");
  auto* split_opt = cmd->add_option("--split", o->split, "Split folder (default: the only one with scenes)");
  auto* visib_opt = cmd->add_option("--visib-min", o->visib_min, "Skip GT instances with a smaller visib_fract")->capture_default_str();
  cmd->add_option("--json", o->json, "Also write the figures as JSON to this file");
  auto* targets_opt = cmd->add_option("--targets", o->targets, "Score only these images: BOP test_targets_bop19.json or 'scene_id im_id' lines");
  cmd->add_flag("--verify", o->verify, "Flat objects: keep each pose or its planar twin, whichever a render of the model matches better in the photo "
                "(render-and-compare; the models: the dataset's yk6d_generate.yaml assets, else its PLYs)");
  cmd->callback([o, fp_opt, split_opt, visib_opt, targets_opt, conf_opt, pose_opt, depth_opt, overlays_opt]() {
    if (o->results.empty() == o->weights.empty()) throw Failure("eval: give --results R.csv or --weights W");
    if (!o->negatives.empty() && o->weights.empty()) throw Failure("eval: --negatives needs --weights (the network is run on the photos)");
    if (o->data.empty() && o->negatives.empty()) throw Failure("eval: --data DIR is required (a BOP dataset)");
    if (fp_opt->count() && !(o->fp_conf >= 0 && o->fp_conf <= 1)) throw Failure("eval: --fp-conf must be in [0, 1]");
    if (o->data.empty() && (split_opt->count() || visib_opt->count() || targets_opt->count()))
      throw Failure("eval: --split, --visib-min and --targets apply to --data, which is not given");
    // Photos alone are scored by their highest score against --fp-conf; nothing is posed or drawn.
    if (o->data.empty() && (conf_opt->count() || pose_opt->count() || depth_opt->count() || overlays_opt->count()))
      throw Failure("eval: --conf, --pose, --depth and --overlays apply to --data, which is not given (photos alone: --fp-conf sets the threshold)");
    const double fp_conf = o->weights.empty() ? (o->fp_conf >= 0 ? o->fp_conf : 0.25) : checkpointConf(o->weights, o->fp_conf);
    // The photos first: a bad folder fails before the dataset is run.
    std::optional<eval::NegativeStats> negatives;
    if (!o->negatives.empty()) {
      auto photos = generator::listImages(o->negatives);
      if (!photos) throw Failure("--negatives " + photos.error());
      negatives = eval::negativeStats(o->negatives, photos.value(), negativeMaxScores(o->weights, photos.value(), o->model, o->imgsz, letterboxChoice(o->square, o->rect)), fp_conf);
    }
    eval::EvalReport r;
    r.negatives = negatives;
    if (o->data.empty()) {  // only the photos
      std::fputs(eval::formatNegatives(*r.negatives).c_str(), stdout);
      writeJson(o->json, eval::reportJson(r));
      return;
    }
    std::vector<std::pair<int, int>> images;
    if (!o->targets.empty()) images = generator::readImageList(o->targets).take();
    if (!o->weights.empty()) {
      // Fail before running the network if the dataset cannot be scored.
      eval::findSplit(o->data, o->split).take();
      generator::bop::readModelsInfo((std::filesystem::path(o->data) / "models" / "models_info.json").string()).take();
      const std::string dir = trainer::newRunDir(o->project, o->name);
      o->results = predictToCsv(o->weights, o->data, o->split, o->model, o->conf, o->imgsz, dir, o->overlays, images, &o->objects, o->pose, o->depth, letterboxChoice(o->square, o->rect));
      std::fprintf(stderr, "eval: estimates in %s\n", o->results.c_str());
    }
    auto estimates = eval::readBopResultsCsv(o->results).take();
    if (o->verify) {
      const int replaced = eval::verifyPlanarTwins(eval::findSplit(o->data, o->split).take(), eval::datasetModels(o->data).take(), estimates).take();
      std::fprintf(stderr, "eval: --verify replaced %d of %zu estimates by their planar twin\n", replaced, estimates.size());
      if (!o->weights.empty()) eval::writeBopResultsCsv(o->results, estimates).take();  // the CSV says what was scored
    }
    eval::EvalOptions eo;
    eo.split = o->split;
    eo.visib_min = o->visib_min;
    eo.objects = o->objects;
    eo.images = images;  // with --weights: the objects the network knows (as validation scores them)
    eo.fp_conf = fp_conf;
    eo.calib_visib = o->calib_visib;
    r = eval::evaluate(o->data, estimates, eo).take();
    r.negatives = negatives;
    std::fputs(eval::formatReport(r).c_str(), stdout);
    writeJson(o->json, eval::reportJson(r));
  });
}

}  // namespace yk6d::app
