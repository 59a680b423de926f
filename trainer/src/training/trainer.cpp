// The training loop in phases, as Ultralytics' BaseTrainer: setup (data, objects, model, optimiser, run
// folder), then per epoch train -> validate -> save. runs/train/<name>/{args.yaml, results.csv, results.png,
// val_pred.jpg, weights/{init,last,best}.pt}.
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <iomanip>
#include <set>
#include <sstream>
#include <thread>

#include <opencv2/imgcodecs.hpp>

#include "validator.hpp"
#include "yk6d/core/atomic_file.hpp"
#include "yk6d/core/csv.hpp"
#include "yk6d/core/file_lock.hpp"
#include "yk6d/core/progress.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/model/assets.hpp"
#include "yk6d/trainer/inference/threads.hpp"
#include "yk6d/trainer/weights/checkpoint.hpp"
#include "yk6d/trainer/weights/load_net.hpp"
#include "yk6d/trainer/training/architecture.hpp"
#include "yk6d/trainer/training/distributed.hpp"
#include "yk6d/trainer/training/flat.hpp"
#include "yk6d/trainer/network/loss.hpp"
#include "yk6d/trainer/training/sources.hpp"
#include "yk6d/trainer/training/train.hpp"
#include "yk6d/viz/plot.hpp"

namespace fs = std::filesystem;

namespace yk6d::trainer {

std::string newRunDir(const std::string& project, const std::string& name, bool exist_ok) {
  fs::path p = fs::path(project) / name;
  if (!exist_ok) {
    for (int k = 2; fs::exists(p); ++k) p = fs::path(project) / (name + std::to_string(k));
  }
  return p.string();
}

namespace {

// Seconds since the last lap (or construction).
struct Stopwatch {
  std::chrono::steady_clock::time_point t = std::chrono::steady_clock::now();
  double lap() {
    const auto now = std::chrono::steady_clock::now();
    const double s = std::chrono::duration<double>(now - t).count();
    t = now;
    return s;
  }
};

using Clock = std::chrono::steady_clock;

// Exponential moving average of the weights (Ultralytics ModelEMA).
struct Ema {
  Yk6dNet net{nullptr};
  std::int64_t updates = 0;
  double decay = 0.9999, tau = 2000;
  // flat_params: the EMA's and the model's tensors in matching flat groups (parameters by weight decay as the
  // optimiser groups them, floating buffers, other buffers); update() is then a few operations.
  std::vector<std::pair<FlatGroup, FlatGroup*>> flat;  // (EMA's group, the model's)
  std::vector<std::pair<FlatGroup, FlatGroup>> flat_buffers;  // (EMA's, the model's), one pair per dtype

  void update(Yk6dNet& model) {
    torch::NoGradGuard ng;
    ++updates;
    const double d = decay * (1.0 - std::exp(-static_cast<double>(updates) / tau));
    if (!flat.empty()) {
      for (auto& [e, m] : flat)
        if (!e.empty()) e.data().mul_(d).add_(m->data(), 1.0 - d);
      for (auto& [e, m] : flat_buffers) {
        if (e.empty()) continue;
        if (e.data().is_floating_point()) e.data().mul_(d).add_(m.data(), 1.0 - d);
        else e.data().copy_(m.data());
      }
      return;
    }
    auto ep = net->parameters();
    auto mp = model->parameters();
    for (size_t i = 0; i < ep.size(); ++i) ep[i].mul_(d).add_(mp[i].detach(), 1.0 - d);
    auto eb = net->buffers();
    auto mb = model->buffers();
    for (size_t i = 0; i < eb.size(); ++i) {
      if (eb[i].is_floating_point()) eb[i].mul_(d).add_(mb[i], 1.0 - d);
      else eb[i].copy_(mb[i]);
    }
  }
};

void copyWeights(Yk6dNet& dst, Yk6dNet& src) {
  torch::NoGradGuard ng;
  auto dp = dst->parameters();
  auto sp = src->parameters();
  for (size_t i = 0; i < dp.size(); ++i) dp[i].copy_(sp[i]);
  auto db = dst->buffers();
  auto sb = src->buffers();
  for (size_t i = 0; i < db.size(); ++i) db[i].copy_(sb[i]);
}

// auto: CUDA when this LibTorch has it and a GPU is visible, else the CPU.
torch::Device trainingDevice(const std::string& name) {
  if (name == "cpu") return torch::kCPU;
  if (name == "cuda" || name.rfind("cuda:", 0) == 0) {
    if (!torch::cuda::is_available()) throw Failure("device " + name + ": this LibTorch has no CUDA or no GPU is visible");
    return torch::Device(name);
  }
  if (name == "auto") return torch::cuda::is_available() ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
  throw Failure("train config: device must be auto, cpu, cuda or cuda:N (got " + name + ")");
}

const char* kResultsHeader =
    "epoch,time_s,train/box,train/cls,train/dfl,train/rot,train/depth,train/kp,train/kobj,train/loss,"
    "metrics/add_s_01d,metrics/proj2d_5px,metrics/cm5deg5,metrics/rot_err_med_deg,metrics/trans_err_med_mm,metrics/det_iou50,"
    "metrics/mssd_ar,metrics/mspd_ar,metrics/kp_err_med_px,metrics/conf99,metrics/fp_per_img,lr\n";

// results.csv of a run from an older version, in today's columns (by name; a column it lacks is -1, unknown), so
// that a resumed run appends rows of the same width.
std::string migrateResultsCsv(const std::string& text) {
  if (text.compare(0, std::strlen(kResultsHeader), kResultsHeader) == 0) return text;
  const std::vector<csv::Row> rows = csv::parse(text);
  if (rows.empty()) return kResultsHeader;
  const std::vector<std::string>& old_cols = rows.front().cells;
  const std::vector<std::string> new_cols = csv::splitLine(std::string_view(kResultsHeader, std::strlen(kResultsHeader) - 1));
  std::string out = kResultsHeader;
  for (size_t r = 1; r < rows.size(); ++r) {
    const auto& cells = rows[r].cells;
    for (size_t c = 0; c < new_cols.size(); ++c) {
      const auto it = std::find(old_cols.begin(), old_cols.end(), new_cols[c]);
      const size_t k = static_cast<size_t>(it - old_cols.begin());
      out += (c ? "," : "") + (it != old_cols.end() && k < cells.size() ? cells[k] : std::string("-1"));
    }
    out += "\n";
  }
  return out;
}

class Trainer {
 public:
  Trainer(TrainConfig cfg, std::string resume_from, TrainHooks hooks)
      : cfg_(std::move(cfg)), resume_from_(std::move(resume_from)), hooks_(std::move(hooks)) {}

  Result<TrainResult> run() {
    setup();
    TrainResult result;
    if (lead()) result.run_dir = meta_.run_dir;  // "" on the other ranks: they wrote nothing
    result.memory_format = weightLayout(net_);  // as the weights are, not as configured
    const auto t_start = Clock::now();
    for (int epoch = meta_.epoch; epoch < cfg_.epochs; ++epoch) {
      auto stats = trainEpoch(epoch, result);
      if (!stats) return Error{stats.error()};
      meta_.epoch = epoch + 1;
      meta_.ema_updates = ema_.updates;
      result.epoch_losses.push_back(stats->loss);
      result.last_loss = stats->loss;
      const eval::EvalReport val = validate();
      const double elapsed = std::chrono::duration<double>(Clock::now() - t_start).count() + elapsed_before_;
      save(*stats, val, elapsed);
      result.add_s_01d = val.mean.add_s_01d;
      result.rot_err_med_deg = val.mean.rot_err_med_deg;
      result.trans_err_med_mm = val.mean.trans_err_med_mm;
      result.val = val;
      bool stop = cfg_.time > 0 && elapsed - elapsed_before_ > cfg_.time * 60 && epoch + 1 < cfg_.epochs;
      if (dist_) stop = dist_->allReduceSum(lead() && stop ? 1.0 : 0.0) > 0;  // rank 0's clock decides for all
      if (stop) {
        if (lead())
          std::fprintf(stderr, "train: time limit (%.1f min) reached after epoch %d; resume with --resume %s\n", cfg_.time, meta_.epoch,
                       (run_ / "weights" / "last.pt").string().c_str());
        break;
      }
    }
    result.epochs_done = meta_.epoch;  // the run's, also when a resumed run had finished and trained no epoch
    result.best_fitness = meta_.best_fitness;
    // The training stream and validation are done: their renderers and prefetched images go before calibration
    // builds its own, so one renderer runs at a time and the memory is back.
    mix_.reset();
    validator_.reset();
    calibrate();
    return result;
  }

 private:
  struct EpochStats {
    std::array<double, 7> parts{};  // mean per iteration
    double loss = 0;                // mean total loss per image
  };

  // ------------------------------------------------------------------------------------------ setup
  void setup() {
    setTorchThreads(cfg_.threads);
    setupDistributed();
    setupResumedBatch();
    setupFineTuningArchitecture();
    torch::manual_seed(static_cast<std::uint64_t>(cfg_.seed));
    // lavapipe starts a thread per core by default; the network needs the cores and the renderer keeps ahead on one.
    ::setenv("LP_NUM_THREADS", "1", /*overwrite=*/0);
    gen_cfg_ = generator::loadConfig(cfg_.generate, cfg_.gen_overrides, cfg_.gen_origins).take();
    if (cfg_.usesStream() && gen_cfg_.negatives >= 1)
      throw Failure("train config: gen.negatives must be < 1 on the stream (its images would never show an object)");
    if (gen_cfg_.renderers > 1) gen_cfg_.renderers = 1;  // the network takes the cores; one renderer keeps ahead of it
    setupSources();
    setupObjects();
    setupModel();   // before the pose coding: a fine-tuned network keeps its checkpoint's
    setupCoding();
    setupValidation();
    setupOptimiser();
    setupRun();
  }

  // WORLD_SIZE > 1 (torchrun, yk6d launch) or an srun step: join the other ranks before anything is loaded, so
  // that a rank started with another config is refused at once.
  void setupDistributed() {
    const DistEnv env = resolveDistEnv().take();
    if (env.world_size <= 1) return;
    const std::string hash = std::to_string(std::hash<std::string>{}(cfg_.yaml() + "\nresume: " + resume_from_));
    dist_ = Distributed::connect(env, hash, cfg_.dist_timeout).take();
    rank_ = dist_->rank();
    world_ = dist_->world();
    dist_env_source_ = env.source;
    lo_.reduce = [d = dist_](std::vector<double> v) { return d->allReduceSum(std::move(v)); };
  }

  // A resumed run keeps the global batch it was trained with (the stream's position, the schedule and the
  // optimiser's steps count in it), on any world size that divides it: batch per rank = global / world.
  void setupResumedBatch() {
    meta_.global_batch = cfg_.batch * world_;
    if (resume_from_.empty()) return;
    resumed_ = readCheckpointMeta(resume_from_).take();  // read once; the model and the run state come from it too
    const CheckpointMeta& old = *resumed_;
    int global = old.global_batch;
    if (global <= 0) {  // checkpoints before global_batch: one process, the batch in its train_args
      auto args = trainConfigFromArgs(old.train_args, resume_from_, {});
      global = args ? args.value().batch : cfg_.batch * world_;
    }
    if (global == cfg_.batch * world_) return;
    if (global % world_ != 0)
      throw Failure(resume_from_ + ": trained with a global batch of " + std::to_string(global) + ", which " + std::to_string(world_) +
                    " ranks cannot share equally; resume on a world size that divides it");
    if (lead())
      std::fprintf(stderr, "train: resume: batch %d per rank x %d rank%s = %d, the global batch %s was trained with\n", global / world_, world_,
                   world_ > 1 ? "s" : "", global, resume_from_.c_str());
    cfg_.batch = global / world_;
    meta_.global_batch = global;
  }

  // weights=W: the architecture keys the run does not give take W's values (adoptCheckpointArchitecture),
  // before anything reads them.
  void setupFineTuningArchitecture() {
    if (cfg_.weights.empty() || !resume_from_.empty()) return;
    finetune_from_ = readCheckpointMeta(cfg_.weights).take();
    CheckpointArchitecture a = adoptCheckpointArchitecture(cfg_, *finetune_from_, cfg_.weights).take();
    cfg_ = a.cfg;
    if (!a.model_from_checkpoint) finetune_from_->model_yaml.clear();  // weights_strict=false and another model given
    if (lead()) std::fprintf(stderr, "%s\n", a.summary().c_str());
  }

  bool lead() const { return rank_ == 0; }  // rank 0 logs, validates and writes; the other ranks write nothing

  void setupSources() { parts_ = openSources(cfg_, gen_cfg_); }

  void setupObjects() { objects_ = objectsOf(parts_, cfg_); }

  void setupCoding() {
    geometry::DepthRange& range = coding_.depth;
    if (coding_from_checkpoint_) {
      coding_ = meta_.coding;  // the checkpoint's depth range: its heads were trained for it
      if (finetune_from_) {  // its frame and normalisation are in cfg_ (adopted, or kept with weights_strict=false)
        coding_.rot_frame = parseRotFrame(cfg_.rot_frame).take();
        coding_.depth_norm = parseDepthNorm(cfg_.depth_norm).take();
        coding_.f_ref = coding_.depth_norm != DepthNorm::Focal ? 0.0 : cfg_.f_ref > 0 ? cfg_.f_ref : referenceFocal();
        coding_.planar_twin = cfg_.planar_twin;
      }
    } else {
      coding_.rot_frame = parseRotFrame(cfg_.rot_frame).take();
      coding_.depth_norm = parseDepthNorm(cfg_.depth_norm).take();
      coding_.f_ref = coding_.depth_norm == DepthNorm::Focal ? (cfg_.f_ref > 0 ? cfg_.f_ref : referenceFocal()) : 0.0;
      coding_.planar_twin = cfg_.planar_twin;
    }
    if (cfg_.d_min != 0 || cfg_.d_max != 0) {
      range = {cfg_.d_min, cfg_.d_max};
    } else if (coding_from_checkpoint_) {
      // kept from the checkpoint
    } else {
      double lo = 1e30, hi = -1e30;
      for (const auto& p : parts_) {
        if (p.stream) {
          lo = std::min(lo, p.stream->config().d_min);  // the generator's: automatic ranges resolved
          hi = std::max(hi, p.stream->config().d_max);
        } else {
          const double pad = 0.05 * std::max(0.1, p.bop->maxDepth() - p.bop->minDepth());  // GT range, widened
          lo = std::min(lo, p.bop->minDepth() - pad);
          hi = std::max(hi, p.bop->maxDepth() + pad);
        }
      }
      range = {std::max(0.0, lo), hi};
    }
    for (const auto& p : parts_)
      if (p.bop && (p.bop->minDepth() < range.d_min || p.bop->maxDepth() > range.d_max))
        std::fprintf(stderr, "warning: %s: GT depths %.3f..%.3f m leave the depth range %.3f..%.3f m (sigma outside [0, 1])\n", p.name.c_str(),
                     p.bop->minDepth(), p.bop->maxDepth(), range.d_min, range.d_max);
    meta_.coding = coding_;
  }

  // depth_norm focal, f_ref 0: the first source's focal length at imgsz, so that sigma means t_z on it.
  double referenceFocal() const {
    const auto& p = parts_.front();
    const geometry::PinholeCamera cam =
        p.stream ? geometry::PinholeCamera::fromIntrinsics(gen_cfg_.fx, gen_cfg_.fy, gen_cfg_.cx, gen_cfg_.cy, gen_cfg_.width, gen_cfg_.height)
                 : p.bop->image(0).camera;
    return PoseCoding::focalOf(geometry::Letterbox::compute(cam.width, cam.height, cfg_.imgsz, cfg_.imgsz).apply(cam));
  }

  void setupValidation() {
    if (!lead()) {  // rank 0 validates for all
      validator_ = std::make_unique<Validator>(ValData{}, objects_, std::map<int, eval::ScoringModel>{}, ValOptions{});
      return;
    }
    ValData vd;
    std::map<int, eval::ScoringModel> models;
    if (!cfg_.val_data.empty()) {
      const std::string dir = cfg_.val_data.rfind("bop:", 0) == 0 ? cfg_.val_data.substr(4) : cfg_.val_data;
      generator::BopSourceOptions o;
      for (const auto& info : objects_.objects) o.objects.push_back(info.obj_id);
      o.images = cfg_.val_list;
      o.visib_tolerance = gen_cfg_.visib_tolerance;
      auto src = generator::BopSource::open(dir, o);
      if (!src) throw Failure("val_data: " + src.error());
      vd.bop = std::make_shared<const generator::BopSource>(std::move(src).value());
      vd.name = "bop:" + dir + " (" + std::to_string(vd.bop->size()) + " images)";
      for (int id : vd.bop->objIds()) models.emplace(id, eval::loadScoringModel(vd.bop->modelsDir(), id, vd.bop->model(id)).take());
      nameAsClasses(models);
    } else if (!cfg_.usesStream()) {
      // Held-out stream images would show the generator's objects, not the BOP sources' ones.
      if (cfg_.val_images > 0) std::fprintf(stderr, "train: no validation (the data has no stream; validate on a BOP split with val_data=bop:DIR)\n");
    } else if (cfg_.val_set == "train" || cfg_.val_images > 0) {
      const auto stream = std::find_if(parts_.begin(), parts_.end(), [](const MixPart& p) { return p.stream != nullptr; });
      const auto& g = stream->stream;
      if (cfg_.val_set == "train") {
        // The fixed training images themselves (to check that a run can fit them).
        std::vector<std::int64_t> idx;
        for (int i = 0; i < std::min(cfg_.val_images, cfg_.train_images); ++i) idx.push_back(i);
        vd.samples = g->generate(idx).take();
        vd.name = std::to_string(idx.size()) + " training images";
      } else {
        auto vg = generator::Generator::create(heldOutConfig(), static_cast<std::uint64_t>(cfg_.seed) + 7777);
        if (!vg) throw Failure(vg.error());
        for (int i = 0; i < cfg_.val_images; i += 8) {
          std::vector<std::int64_t> part;
          for (int j = i; j < std::min(cfg_.val_images, i + 8); ++j) part.push_back(j);
          for (auto& s : vg.value().generate(part).take()) vd.samples.push_back(std::move(s));
        }
        vd.name = std::to_string(vd.samples.size()) + " held-out stream images";
      }
      models = streamScoringModels();
    }
    ValOptions vo;
    vo.imgsz = cfg_.imgsz;
    vo.rect = cfg_.rect;
    vo.visib_min = cfg_.visib_min;
    vo.calib_visib = cfg_.calib_visib;
    vo.decode.conf = 0.0;  // the best-scoring detection per object (LINEMOD's protocol), however unsure
    vo.decode.iou = cfg_.iou;
    vo.decode.max_det = cfg_.max_det;
    vo.decode.coding = coding_;
    vo.overlays = cfg_.overlays;
    vo.overlay_conf = cfg_.conf;
    val_opts_ = vo;
    validator_ = std::make_unique<Validator>(std::move(vd), objects_, std::move(models), vo);
  }

  generator::GeneratorConfig heldOutConfig() const { return trainer::heldOutConfig(gen_cfg_); }

  // The stream's targets as scoring takes them (declared symmetries; hints stay out of scoring), named as the classes.
  std::map<int, eval::ScoringModel> streamScoringModels() const {
    std::map<int, eval::ScoringModel> models;
    const auto stream = std::find_if(parts_.begin(), parts_.end(), [](const MixPart& p) { return p.stream != nullptr; });
    if (stream == parts_.end()) return models;
    const auto& g = stream->stream;
    for (size_t i = 0; i < g->targets().size(); ++i) {
      const auto& mdl = g->targets()[i];
      models.emplace(g->objIds()[i], eval::ScoringModel(mdl.name, mdl.points(), mdl.diameter, mdl.symmetries));
    }
    nameAsClasses(models);
    return models;
  }

  // Reports name objects as the classes do (names: in the config), not as their model files.
  void nameAsClasses(std::map<int, eval::ScoringModel>& models) const {
    for (auto& [id, m] : models)
      if (objects_.classOf(id) >= 0) m.setName(objects_.objects[static_cast<size_t>(objects_.classOf(id))].name);
  }

  // ------------------------------------------------------------------------------------------ calibrate
  // best.pt's score threshold (predict's default conf) from images like the ones predict is given: calib_images
  // held-out stream images (seed + 8888, no augmentation) with one target each and no negatives. Validation's
  // images hold several mutually occluding instances, whose hardest one or two set its 99% threshold near 0
  // (docs/experiments.md, issue 15). Idempotent: the same weights and images give the same threshold, so a
  // resumed run that was killed here redoes it.
  // A failure here (a render or a read) costs only the recalibration: the trained weights are saved, so it warns
  // and best.pt keeps validation's threshold.
  void calibrate() {
    if (!lead() || cfg_.calib_images <= 0 || !cfg_.usesStream() || !cfg_.val_data.empty()) return;
    const fs::path best_pt = run_ / "weights" / "best.pt";
    if (!fs::exists(best_pt)) return;
    try {
      recalibrate(best_pt);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "warning: train: calibration failed (%s); %s keeps validation's threshold\n", e.what(), best_pt.string().c_str());
    }
  }

  void recalibrate(const fs::path& best_pt) {
    generator::GeneratorConfig cc = heldOutConfig();
    cc.targets_per_image = 1;
    cc.negatives = 0;
    const std::uint64_t seed = static_cast<std::uint64_t>(cfg_.seed) + 8888;
    auto cg = generator::Generator::create(cc, seed);
    if (!cg) throw Failure("calibration: " + cg.error());
    ValData cd;
    cd.gen = std::make_shared<generator::Generator>(std::move(cg).value());
    cd.gen_count = cfg_.calib_images;
    cd.name = std::to_string(cfg_.calib_images) + " held-out stream images with one target each, seed " + std::to_string(seed);
    const std::string what = cd.name, source = "calibration (" + cd.name + ")";
    Validator calibrator(std::move(cd), objects_, streamScoringModels(), val_opts_);
    LoadedNet best = loadNet(best_pt.string()).take();
    best.net->to(device_);
    const eval::EvalReport r = calibrator.run(best.net, device_, /*mosaic_path=*/"").take();
    if (!r.calibration || r.calibration->true_detections == 0) {
      std::fprintf(stderr, "train: calibration found no true detection in %s; best.pt keeps %s\n", source.c_str(),
                   best.meta.score_calibration.empty() ? "its threshold" : best.meta.score_calibration.c_str());
      return;
    }
    const auto& c = *r.calibration;
    std::fprintf(stderr,
                 "train: calibration on %s: ADD(-S) 0.1d %.3f; score keeping 99%% of %d true detections %.3f (validation's: %.3f), "
                 "%d false positives (%.3f per image) -> best.pt's threshold\n",
                 what.c_str(), r.mean.add_s_01d, c.true_detections, c.threshold, best.meta.score_threshold, c.at_threshold.false_positives,
                 c.at_threshold.perImage());
    best.meta.score_threshold = c.threshold;
    best.meta.score_calibration = source;
    saveCheckpoint(best_pt.string(), best.meta, best.net, nullptr, nullptr).take();
  }

  void setupModel() {
    // The network: a resumed run's or a fine-tuning start's model YAML (which may name no bundled config), else cfg_.model.
    const CheckpointMeta* from = resumed_ ? &*resumed_ : finetune_from_ && !finetune_from_->model_yaml.empty() ? &*finetune_from_ : nullptr;
    const ModelSpec spec = runModelSpec(cfg_, static_cast<int>(objects_.objects.size()), from).take();
    device_ = trainingDevice(cfg_.device);
    net_ = Yk6dNet(spec);
    describeNetwork(meta_, spec);
    meta_.objects = objects_;
    meta_.imgsz = cfg_.imgsz;
    meta_.rect = cfg_.rect;
    meta_.train_args = cfg_.yaml();
    if (finetune_from_) {
      const CheckpointMeta& src = *finetune_from_;
      const WeightTransfer wt = loadWeightsForFineTuning(cfg_.weights, net_, objects_, cfg_.weights_strict, cfg_.weights_classes).take();
      std::fprintf(stderr, "train: weights from %s (%s, %d object(s)): %d tensors copied, %d class tensors %s, %d re-initialised\n",
                   cfg_.weights.c_str(), src.model_name.c_str(), src.nc, wt.copied, wt.reordered,
                   cfg_.weights_classes ? "matched by obj_id" : "started afresh (weights_classes=false)", wt.reinitialised);
      for (const auto& n : wt.notes) std::fprintf(stderr, "  re-initialised: %s\n", n.c_str());
      coding_from_checkpoint_ = true;
      meta_.coding = src.coding;
    }
    if (!resume_from_.empty()) {  // a resumed run keeps its range too
      meta_.coding = resumed_->coding;
      coding_from_checkpoint_ = true;
    }
    net_->to(device_);
    const auto format = memoryFormatFor(cfg_.memory_format, device_);
    net_->setMemoryFormat(format);  // before the optimiser: its moments take the parameters' layout
    ema_.net = Yk6dNet(spec);
    ema_.net->to(device_);
    ema_.net->setMemoryFormat(format);
    ema_.decay = cfg_.ema_decay;
    ema_.tau = cfg_.ema_tau;
    copyWeights(ema_.net, net_);
    for (auto& p : ema_.net->parameters()) p.set_requires_grad(false);
  }

  // Weights of convolutions and linear layers take weight decay; biases and BatchNorm's scales do not.
  static bool decays(const std::string& name, const torch::Tensor& p) {
    return name.size() > 6 && name.substr(name.size() - 6) == "weight" && p.dim() > 1;
  }

  void setupOptimiser() {
    std::vector<torch::Tensor> decay_params, no_decay_params;
    for (const auto& p : net_->named_parameters()) (decays(p.key(), p.value()) ? decay_params : no_decay_params).push_back(p.value());
    const double lr0 = cfg_.lr0, wd = cfg_.weight_decay, m = cfg_.momentum;
    sgd_ = cfg_.optimizer == Optimizer::SGD;
    std::vector<torch::optim::OptimizerParamGroup> groups;
    if (sgd_) {
      groups.emplace_back(decay_params, std::make_unique<torch::optim::SGDOptions>(torch::optim::SGDOptions(lr0).momentum(m).nesterov(true).weight_decay(wd)));
      groups.emplace_back(no_decay_params, std::make_unique<torch::optim::SGDOptions>(torch::optim::SGDOptions(lr0).momentum(m).nesterov(true).weight_decay(0)));
      opt_ = std::make_unique<torch::optim::SGD>(std::move(groups), torch::optim::SGDOptions(lr0));
    } else {
      groups.emplace_back(decay_params, std::make_unique<torch::optim::AdamWOptions>(torch::optim::AdamWOptions(lr0).betas({m, 0.999}).weight_decay(wd)));
      groups.emplace_back(no_decay_params, std::make_unique<torch::optim::AdamWOptions>(torch::optim::AdamWOptions(lr0).betas({m, 0.999}).weight_decay(0)));
      opt_ = std::make_unique<torch::optim::AdamW>(std::move(groups), torch::optim::AdamWOptions(lr0));
    }
    if (cfg_.flat_params) setupFlat(decay_params, no_decay_params);
    const int global_batch = cfg_.batch * world_;
    ipe_ = (cfg_.epoch_images + global_batch - 1) / global_batch;
    total_iters_ = ipe_ * cfg_.epochs;
    warmup_ = static_cast<std::int64_t>(std::llround(cfg_.warmup_epochs * static_cast<double>(ipe_)));
    lo_.box = cfg_.box;  // lo_.reduce: set by setupDistributed
    lo_.cls = cfg_.cls;
    lo_.qfl_beta = cfg_.cls_loss == ClsLoss::Qfl ? 2.0 : 0.0;  // GFL's beta
    lo_.dfl = cfg_.dfl;
    lo_.rot = cfg_.rot;
    lo_.rot_raw = cfg_.rot_raw;
    lo_.depth = cfg_.depth;
    lo_.depth_bce = cfg_.depth_loss == DepthLoss::Bce;
    lo_.kp = cfg_.kp;
    lo_.kobj = cfg_.kobj;
    lo_.sym_min = cfg_.sym_min;
    lo_.kp_inside = cfg_.kp_mask == KpMask::Inside;
    lo_.assigner.topk = cfg_.topk;
    lo_.assigner.presence_targets = cfg_.cls_target == ClsTarget::One;
    lo_.assigner.alpha = cfg_.tal_alpha;
    lo_.assigner.beta = cfg_.tal_beta;
    bo_.imgsz = cfg_.imgsz;
    bo_.rect = cfg_.rect;
    bo_.visib_min = cfg_.visib_min;
    bo_.coding = coding_;
    bo_.sym_canonical = cfg_.sym_targets == SymTargets::Canonical;
    bo_.visib_tolerance = gen_cfg_.visib_tolerance;
  }

  // The model's parameters (as the optimiser groups them) and buffers, and the EMA's in the same order, move into
  // flat buffers: after the memory format is set and before any weights are loaded (loads copy into the views).
  void setupFlat(const std::vector<torch::Tensor>& decay_params, const std::vector<torch::Tensor>& no_decay_params) {
    flat_groups_.emplace_back(decay_params, /*with_grad=*/true);
    flat_groups_.emplace_back(no_decay_params, /*with_grad=*/true);
    std::vector<torch::Tensor> ema_decay, ema_no_decay;
    for (const auto& p : ema_.net->named_parameters()) (decays(p.key(), p.value()) ? ema_decay : ema_no_decay).push_back(p.value());
    ema_.flat.emplace_back(FlatGroup(ema_decay, false), &flat_groups_[0]);
    ema_.flat.emplace_back(FlatGroup(ema_no_decay, false), &flat_groups_[1]);
    // One group per dtype (BatchNorm's float statistics, its int64 batch counters), so that every buffer is in one.
    std::map<int, std::pair<std::vector<torch::Tensor>, std::vector<torch::Tensor>>> by_dtype;  // (EMA's, the model's)
    const auto mb = net_->buffers(), eb = ema_.net->buffers();
    for (size_t i = 0; i < mb.size(); ++i) {
      auto& [theirs, mine] = by_dtype[static_cast<int>(mb[i].scalar_type())];
      theirs.push_back(eb[i]);
      mine.push_back(mb[i]);
    }
    for (auto& [dtype, pair] : by_dtype) ema_.flat_buffers.emplace_back(FlatGroup(pair.first, false), FlatGroup(pair.second, false));
  }

  // AdamW's moments (SGD's momentum) come back from last.pt in the layout they were saved in; a resume with
  // another memory_format, on another device, or from an older checkpoint lays them out as their parameters.
  void matchOptimizerLayout() {
    torch::NoGradGuard ng;
    for (auto& group : opt_->param_groups())
      for (auto& p : group.params()) {
        const auto it = opt_->state().find(c10::guts::to_string(p.unsafeGetTensorImpl()));
        if (it == opt_->state().end()) continue;
        const auto format = p.suggest_memory_format();
        auto relaid = [&](const torch::Tensor& t) { return t.defined() && t.dim() == 4 ? t.contiguous(format) : t; };
        if (auto* a = dynamic_cast<torch::optim::AdamWParamState*>(it->second.get())) {
          a->exp_avg(relaid(a->exp_avg()));
          a->exp_avg_sq(relaid(a->exp_avg_sq()));
          a->max_exp_avg_sq(relaid(a->max_exp_avg_sq()));
        } else if (auto* s = dynamic_cast<torch::optim::SGDParamState*>(it->second.get())) {
          s->momentum_buffer(relaid(s->momentum_buffer()));
        }
      }
  }

  void setupRun() {
    if (!resume_from_.empty()) {
      const CheckpointMeta& old = *resumed_;
      loadWeights(resume_from_, net_, "model").take();
      loadWeights(resume_from_, ema_.net, "ema").take();
      loadOptimizer(resume_from_, *opt_).take();
      matchOptimizerLayout();
      meta_.epoch = old.epoch;
      meta_.iteration = old.iteration;
      meta_.ema_updates = old.ema_updates;
      meta_.best_fitness = old.best_fitness;
      meta_.results_csv = migrateResultsCsv(old.results_csv);
      meta_.run_dir = old.run_dir;
      ema_.updates = old.ema_updates;
      // The time column continues: the last row's time_s.
      const std::vector<csv::Row> rows = csv::parse(meta_.results_csv);
      if (rows.size() >= 2 && old.epoch > 0 && rows.back().cells.size() >= 2) csv::parseNumber(rows.back().cells[1], elapsed_before_);
    } else {
      if (lead()) meta_.run_dir = newRunDir(cfg_.project, cfg_.name, cfg_.exist_ok);
      meta_.results_csv = kResultsHeader;
    }
    // After a resume's load: the flat moments adopt the loaded state, and back it from here on.
    if (cfg_.flat_params) flat_opt_.emplace(*opt_, std::vector<FlatGroup*>{&flat_groups_[0], &flat_groups_[1]}, sgd_);
    if (dist_) {
      // Every rank starts from rank 0's weights and EMA (the same seed gives the same, but a different device
      // need not): one broadcast, whether they came from the seed or from the resumed checkpoint.
      torch::NoGradGuard ng;
      std::vector<torch::Tensor> state;
      for (Yk6dNet* n : {&net_, &ema_.net}) {
        for (auto& t : (*n)->parameters()) state.push_back(t);
        for (auto& t : (*n)->buffers()) state.push_back(t);
      }
      dist_->broadcast(state);
      for (const auto& p : net_->parameters())
        if (p.requires_grad()) trained_params_.push_back(p);
    }
    run_ = fs::path(meta_.run_dir);
    if (lead()) {
      std::error_code ec;
      fs::create_directories(run_ / "weights", ec);
      if (ec) throw Failure(meta_.run_dir + ": cannot create run folder: " + ec.message());
      // One trainer per run folder: a second `train exist_ok=true` or `--resume` into it is refused, naming
      // the first. Then a killed run's half-written files (atomic temporaries) go: no writer owns them now.
      auto lock = FileLock::acquire(run_ / ".yk6d_train.lock", FileLock::Mode::kExclusive, "yk6d train");
      if (!lock) throw Failure(lock.error());
      run_lock_ = std::move(lock).take();
      int stale = 0;
      for (const fs::path& d : {run_, run_ / "weights"}) stale += removeAtomicTemps(d).take();
      if (stale) std::fprintf(stderr, "train: removed %d half-written file(s) of a killed run in %s\n", stale, meta_.run_dir.c_str());
      writeTextAtomic(run_ / "args.yaml", cfg_.yaml()).take();
      // The untrained (or fine-tuning start) network, as a baseline for `yk6d eval --weights weights/init.pt`.
      if (resume_from_.empty()) saveCheckpoint((run_ / "weights" / "init.pt").string(), meta_, net_, nullptr, nullptr).take();
    }

    MixOptions mo = mixOptions(cfg_, gen_cfg_, parts_);
    mo.share = RankShare{rank_, world_, cfg_.batch};
    mix_ = std::make_unique<SampleMix>(parts_, meta_.iteration * cfg_.batch * world_, mo);
    if (!lead()) return;

    std::int64_t n_params = 0;
    for (const auto& p : net_->parameters()) n_params += p.numel();
    std::string data;
    for (size_t k = 0; k < parts_.size(); ++k) {
      char share[32];
      std::snprintf(share, sizeof share, " %.0f%%", 100.0 * mix_->shares()[k]);
      data += (k ? ", " : "") + parts_[k].name + share;
      if (parts_[k].bop) data += " (" + std::to_string(parts_[k].bop->size()) + " images)";
    }
    std::string per_image;  // the stream's instances per image (automatic counts resolved)
    for (const auto& p : parts_)
      if (p.stream) per_image = "; " + std::to_string(p.stream->config().targets_per_image) + " targets per stream image";
    std::fprintf(stderr,
                 "train: %s (%lld parameters), %zu object(s), imgsz %d, batch %s, %d epochs x %lld iterations, on %s (%d LibTorch threads, %s, OpenMP wait %s) -> %s\n"
                 "       data: %s; depth %.3f..%.3f m%s; validation: %s\n",
                 meta_.model_name.c_str(), static_cast<long long>(n_params), objects_.objects.size(), cfg_.imgsz,
                 (std::to_string(cfg_.batch) + (world_ > 1 ? " per rank x " + std::to_string(world_) + " ranks = " + std::to_string(cfg_.batch * world_) +
                                                                 " (data-parallel, " + dist_env_source_ + ")"
                                                           : std::string())).c_str(),
                 cfg_.epochs,
                 static_cast<long long>(ipe_), device_.str().c_str(), at::get_num_threads(),
                 weightLayout(net_).c_str(),
                 std::getenv("OMP_WAIT_POLICY") ? std::getenv("OMP_WAIT_POLICY") : "default", meta_.run_dir.c_str(), data.c_str(), coding_.depth.d_min,
                 coding_.depth.d_max, per_image.c_str(), validator_->empty() ? "none" : validator_->data().name.c_str());
  }

  // ------------------------------------------------------------------------------------------ epoch
  double lrAt(std::int64_t it) const {
    const double x = std::min(1.0, static_cast<double>(it) / static_cast<double>(std::max<std::int64_t>(1, total_iters_)));
    const double f = cfg_.cos_lr ? ((1 - std::cos(x * M_PI)) / 2) * (cfg_.lrf - 1) + 1 : (1 - x) * (1.0 - cfg_.lrf) + cfg_.lrf;
    double lr = cfg_.lr0 * f;
    if (it < warmup_) lr *= static_cast<double>(it + 1) / static_cast<double>(warmup_);
    return lr;
  }

  void setLr(double lr) {
    for (auto& group : opt_->param_groups()) {
      if (sgd_) static_cast<torch::optim::SGDOptions&>(group.options()).lr(lr);
      else static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
    }
  }

  Result<EpochStats> trainEpoch(int epoch, TrainResult& result) {
    const std::int64_t fault_nan_at = hooks_.nan_loss_at;
    net_->train();
    if (cfg_.freeze_bn)  // BatchNorm on its running statistics (fine-tuning on small batches; exact data-parallel tests)
      for (const auto& m : net_->modules(/*include_self=*/false))
        if (m->as<torch::nn::BatchNorm2dImpl>()) m->eval();
    std::optional<ProgressBar> bar;
    if (lead()) bar.emplace("epoch " + std::to_string(epoch + 1) + "/" + std::to_string(cfg_.epochs), ipe_);
    std::optional<std::ofstream> step_log;  // the data-parallel equivalence test reads it
    if (!hooks_.step_losses.empty() && lead()) step_log.emplace(hooks_.step_losses, std::ios::app);
    EpochStats st;
    std::array<double, 7> sums{};
    double total_sum = 0;
    for (std::int64_t it = 0; it < ipe_; ++it) {
      const std::int64_t ni = meta_.iteration;
      setLr(lrAt(ni));
      // The call's first step waits for the loaders to start: not a step's cost, so not timed.
      TrainResult::StepTimes untimed;
      const bool call_first = result.times.steps == 0 && untimed_images_ == 0;  // not every epoch's first
      auto& tm = call_first ? untimed : result.times;
      Stopwatch sw;
      std::vector<generator::Sample> samples;
      for (int k = 0; k < cfg_.batch; ++k) samples.push_back(mix_->next());
      tm.data += sw.lap();
      std::vector<const generator::Sample*> ptrs;
      for (const auto& s : samples) ptrs.push_back(&s);
      Batch b = makeBatch(ptrs, objects_, bo_);
      tm.targets += sw.lap();
      const HeadOutput out = net_->forward(b.images.to(device_));
      tm.forward += sw.lap();
      LossResult loss = computeLoss(out, b.targets.to(device_), lo_);
      double lt = loss.total.item<double>();
      if (dist_) {  // the global batch's loss and parts: every rank logs, stops or goes on alike
        Stopwatch ar;
        std::vector<double> v(loss.parts.begin(), loss.parts.end());
        v.push_back(lt);
        v = dist_->allReduceSum(std::move(v));
        std::copy(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(loss.parts.size()), loss.parts.begin());
        lt = v.back();
        tm.allreduce += ar.lap() + loss.reduce_seconds;
      }
      tm.loss += sw.lap();
      tm.assignment += loss.assign_seconds;
      if (fault_nan_at >= 0 && ni == fault_nan_at) lt = std::nan("");  // fault injection (tests)
      if (!std::isfinite(lt)) {
        if (bar) bar->finish();
        const std::string path = (run_ / "weights" / "last.pt").string();
        if (lead())
          if (auto r = saveCheckpoint(path, meta_, net_, &ema_.net, opt_.get()); !r) return Error{r.error()};
        std::string parts;
        for (size_t i = 0; i < loss.parts.size(); ++i) parts += std::string(i ? ", " : "") + kLossNames[i] + " " + std::to_string(loss.parts[i]);
        return makeError("training stopped: non-finite loss at iteration " + std::to_string(ni) + " (" + parts + "); the weights before this step are in " + path);
      }
      if (call_first) result.first_loss = lt;
      if (flat_opt_) flat_opt_->zeroGrad();
      else opt_->zero_grad();
      // The ranks' shares add up to the global loss, so the sum of their gradients is its gradient: summed in
      // buckets while backward runs (dist_bucket_mb > 0), or in one bucket once backward has made them all.
      // flat_params with one bucket: backward accumulates into the flat gradient buffers, which are summed in
      // place afterwards, without hooks or copies.
      const bool flat_sum = dist_ && flat_opt_ && cfg_.dist_bucket_mb <= 0;
      std::optional<Distributed::GradientSum> grad_sum;
      if (dist_ && !flat_sum)
        grad_sum.emplace(*dist_, trained_params_,
                         cfg_.dist_bucket_mb > 0 ? static_cast<std::int64_t>(cfg_.dist_bucket_mb * (1 << 20)) : Distributed::GradientSum::kOneBucket);
      loss.total.backward();
      if (grad_sum) {
        Stopwatch ar;  // the all-reduce time backward did not hide
        grad_sum->finish();
        tm.allreduce += ar.lap();
      } else if (flat_sum) {
        Stopwatch ar;
        dist_->sumInPlace({flat_groups_[0].grad(), flat_groups_[1].grad()});
        tm.allreduce += ar.lap();
      }
      tm.backward += sw.lap();
      if (flat_opt_) {
        flat_opt_->clipGradNorm(cfg_.grad_clip);
        flat_opt_->step();
      } else {
        torch::nn::utils::clip_grad_norm_(net_->parameters(), cfg_.grad_clip);
        opt_->step();
      }
      if (cfg_.ema) ema_.update(net_);
      tm.optimizer += sw.lap();
      ++tm.steps;
      tm.images += cfg_.batch;  // this rank's
      if (step_log) *step_log << std::setprecision(10) << lt << "\n" << std::flush;
      if (call_first) untimed_images_ = untimed.images;
      result.memory.sample(result.times.images + untimed_images_);
      ++meta_.iteration;
      for (size_t i = 0; i < sums.size(); ++i) sums[i] += loss.parts[i];
      total_sum += lt / (cfg_.batch * world_);
      const double n = static_cast<double>(it + 1);
      std::ostringstream sfx;
      sfx << std::fixed << std::setprecision(3) << "loss " << total_sum / n << " box " << sums[0] / n << " rot " << sums[3] / n << " depth " << sums[4] / n
          << " kp " << sums[5] / n;
      if (bar) {
        bar->setSuffix(sfx.str());
        bar->tick();
      }
    }
    if (bar) bar->finish();
    if (dist_ && lead() && result.times.steps > 0)
      std::fprintf(stderr, "  ranks: %d x batch %d; all-reduce%s %.1f ms per step (%.1f%% of the step; %lld steps so far)\n", world_, cfg_.batch,
                   cfg_.dist_bucket_mb > 0 ? " (the part backward did not hide)" : "",
                   1000.0 * result.times.allreduce / static_cast<double>(result.times.steps), 100.0 * result.times.allreduce / result.times.total(),
                   static_cast<long long>(result.times.steps));
    for (size_t i = 0; i < sums.size(); ++i) st.parts[i] = sums[i] / static_cast<double>(ipe_);
    st.loss = total_sum / static_cast<double>(ipe_);
    return st;
  }

  // ------------------------------------------------------------------------------------------ validate
  eval::EvalReport validate() {
    eval::EvalReport r;
    r.mean.rot_err_med_deg = 180;
    r.mean.trans_err_med_mm = std::numeric_limits<double>::infinity();
    if (validator_->empty() || !lead()) return r;
    Yk6dNet& vnet = cfg_.ema ? ema_.net : net_;
    r = validator_->run(vnet, device_, (run_ / "val_pred.jpg").string()).take();
    const auto& m = r.mean;
    std::fprintf(stderr,
                 "  val: ADD(-S) 0.1d %.3f  2D 5px %.3f  5cm5deg %.3f  rot med %.1f deg  trans med %s mm  AR_MSSD %.3f  AR_MSPD %.3f  kp med %.1f px"
                 "  detected (IoU 0.5) %.3f of %d\n",
                 m.add_s_01d, m.proj2d_5px, m.cm5deg5, m.rot_err_med_deg,
                 std::isfinite(m.trans_err_med_mm) ? std::to_string(static_cast<int>(std::lround(m.trans_err_med_mm))).c_str() : "inf",
                 m.mssd_recall, m.mspd_recall, r.kp_err_med_px, std::max(0.0, m.det_iou50), m.count);
    if (r.calibration && r.calibration->true_detections > 0) {
      const auto& c = *r.calibration;
      std::fprintf(stderr, "  val: score keeping 99%% of %d true detections %.3f: %d false positives in %d images (%.3f per image)\n",
                   c.true_detections, c.threshold, c.at_threshold.false_positives, c.at_threshold.images, c.at_threshold.perImage());
    }
    return r;
  }

  // ------------------------------------------------------------------------------------------ save
  void save(const EpochStats& st, const eval::EvalReport& val, double elapsed) {
    if (!lead()) return;
    // This epoch's calibrated threshold goes with the weights it was measured on (the EMA ones best.pt keeps):
    // predict's default --conf. -1 without a true detection to calibrate on.
    const double threshold = val.calibration && val.calibration->true_detections > 0 ? val.calibration->threshold : -1.0;
    std::ostringstream row;
    row << std::setprecision(6) << meta_.epoch << "," << elapsed;
    for (double s : st.parts) row << "," << s;
    const auto& m = val.mean;
    row << "," << st.loss << "," << m.add_s_01d << "," << m.proj2d_5px << "," << m.cm5deg5 << "," << m.rot_err_med_deg << ","
        << (std::isfinite(m.trans_err_med_mm) ? m.trans_err_med_mm : 1e9) << "," << std::max(0.0, m.det_iou50) << "," << m.mssd_recall << ","
        << m.mspd_recall << "," << val.kp_err_med_px << "," << threshold << ","
        << (threshold >= 0 ? val.calibration->at_threshold.perImage() : -1.0) << "," << lrAt(meta_.iteration) << "\n";
    meta_.results_csv += row.str();
    const double fit = fitness(val);
    const bool best = validator_->empty() || fit > meta_.best_fitness;  // without validation, best = last
    if (best) meta_.best_fitness = fit;
    writeTextAtomic(run_ / "results.csv", meta_.results_csv).take();
    // meta_ is what last.pt carries (also when a non-finite loss writes it before the next save): no threshold with
    // EMA, since last.pt's "model" is the raw network; best.pt holds the validated weights and their threshold.
    meta_.score_threshold = cfg_.ema ? -1.0 : threshold;
    saveCheckpoint((run_ / "weights" / "last.pt").string(), meta_, net_, &ema_.net, opt_.get()).take();
    if (best) {
      CheckpointMeta best_meta = meta_;
      best_meta.score_threshold = threshold;
      best_meta.score_calibration = threshold >= 0 ? "validation (" + validator_->data().name + ")" : "";
      saveCheckpoint((run_ / "weights" / "best.pt").string(), best_meta, cfg_.ema ? ema_.net : net_, nullptr, nullptr).take();
    }
    std::vector<viz::Series> series;
    std::string err;
    if (viz::readCsvSeries((run_ / "results.csv").string(), series, err)) {
      series.erase(std::remove_if(series.begin(), series.end(), [](const viz::Series& s) { return s.name == "time_s" || s.name == "lr"; }), series.end());
      std::vector<unsigned char> png;
      if (cv::imencode(".png", viz::plotGrid(series, 5), png)) writeFileAtomic(run_ / "results.png", png.data(), png.size()).take();
    }
  }

  TrainConfig cfg_;
  std::string resume_from_;
  TrainHooks hooks_;
  std::optional<CheckpointMeta> resumed_;  // resume_from_'s metadata, read once at start
  std::optional<CheckpointMeta> finetune_from_;  // weights='s metadata (model_yaml cleared: build cfg_.model instead)
  generator::GeneratorConfig gen_cfg_;
  std::vector<MixPart> parts_;
  std::unique_ptr<SampleMix> mix_;
  ObjectTable objects_;
  PoseCoding coding_;
  std::unique_ptr<Validator> validator_;
  ValOptions val_opts_;
  torch::Device device_ = torch::kCPU;
  Yk6dNet net_{nullptr};
  std::int64_t untimed_images_ = 0;  // images of this call's first step, which result.times leaves out
  Ema ema_;
  std::unique_ptr<torch::optim::Optimizer> opt_;
  std::deque<FlatGroup> flat_groups_;  // flat_params: the model's parameters with and without weight decay (stable addresses)
  std::optional<FlatOptimizer> flat_opt_;
  bool sgd_ = false, coding_from_checkpoint_ = false;
  std::int64_t ipe_ = 1, total_iters_ = 1, warmup_ = 0;
  LossOptions lo_;
  BatchOptions bo_;
  CheckpointMeta meta_;
  fs::path run_;
  FileLock run_lock_;  // held while training (lead rank)
  double elapsed_before_ = 0;
  std::shared_ptr<Distributed> dist_;  // data-parallel group; null with one process
  std::vector<torch::Tensor> trained_params_;  // with dist_: the parameters whose gradients the ranks sum
  int rank_ = 0, world_ = 1;
  std::string dist_env_source_;
};

Result<TrainResult> guarded(const TrainConfig& cfg, const std::string& resume_from, const TrainHooks& hooks) {
  try {
    Trainer t(cfg, resume_from, hooks);
    return t.run();
  } catch (const Failure& f) {
    return makeError(f.what());
  } catch (const c10::Error& e) {
    return makeError(std::string("training failed: ") + e.what_without_backtrace());
  } catch (const cv::Exception& e) {
    return makeError(std::string("training failed: ") + e.what());
  }
}

}  // namespace

TrainHooks trainHooksFromEnvironment() {
  TrainHooks h;
  if (const char* n = std::getenv("YK6D_FAULT_NAN_LOSS_AT")) h.nan_loss_at = std::atoll(n);
  if (const char* f = std::getenv("YK6D_STEP_LOSSES")) h.step_losses = f;
  return h;
}

Result<TrainResult> train(const TrainConfig& cfg, const TrainHooks& hooks) { return guarded(cfg, "", hooks); }

Result<TrainResult> resumeTraining(const std::string& last_pt, const std::vector<std::string>& overrides, const TrainHooks& hooks) {
  auto meta = readCheckpointMeta(last_pt);
  if (!meta) return Error{meta.error()};
  if (!hasOptimizerState(last_pt))
    return makeError(last_pt, "has no optimiser state (best.pt and init.pt keep only weights): resume from weights/last.pt");
  auto cfg = trainConfigFromArgs(meta.value().train_args, last_pt, overrides);
  if (!cfg) return Error{cfg.error()};
  return guarded(cfg.value(), last_pt, hooks);
}

}  // namespace yk6d::trainer
