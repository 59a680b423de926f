// Training loop, checkpoints, EMA, validation and the run folder.
#include "yk6d/trainer/train.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "train_yaml.hpp"
#include "yk6d/core/atomic_file.hpp"
#include "yk6d/core/progress.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/generator/pipeline.hpp"
#include "yk6d/geometry/metrics.hpp"
#include "yk6d/trainer/checkpoint.hpp"
#include "yk6d/trainer/decode.hpp"
#include "yk6d/trainer/evaluate.hpp"
#include "yk6d/trainer/loss.hpp"
#include "yk6d/viz/overlay.hpp"
#include "yk6d/viz/plot.hpp"

namespace fs = std::filesystem;

namespace yk6d::trainer {

// ------------------------------------------------------------------------------------------------ threads

void setTorchThreads(int threads) {
  static bool done = false;
  if (done) return;
  done = true;
  const int n = threads > 0 ? threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  at::set_num_threads(n);
  try {
    at::set_num_interop_threads(1);
  } catch (const c10::Error&) {
    // already started: keep what it has
  }
}

// ------------------------------------------------------------------------------------------------ config

std::string TrainConfig::str(const std::string& key) const {
  auto it = values.find(key);
  if (it == values.end()) throw Failure("train config: no key '" + key + "'");
  return it->second;
}
double TrainConfig::num(const std::string& key) const {
  const std::string v = str(key);
  char* end = nullptr;
  const double d = std::strtod(v.c_str(), &end);
  if (v.empty() || *end != '\0' || !std::isfinite(d)) throw Failure("train config: " + key + " = '" + v + "' is not a number");
  return d;
}
int TrainConfig::integer(const std::string& key) const {
  const double d = num(key);
  if (d != std::floor(d)) throw Failure("train config: " + key + " = '" + str(key) + "' is not an integer");
  return static_cast<int>(d);
}
bool TrainConfig::flag(const std::string& key) const {
  std::string v = str(key);
  std::transform(v.begin(), v.end(), v.begin(), ::tolower);
  if (v == "true" || v == "1" || v == "yes" || v == "on") return true;
  if (v == "false" || v == "0" || v == "no" || v == "off") return false;
  throw Failure("train config: " + key + " = '" + str(key) + "' is not true/false");
}
std::string TrainConfig::yaml() const {
  std::ostringstream os;
  for (const auto& [k, v] : values) os << k << ": " << (v.empty() ? "\"\"" : v) << "\n";
  os << "gen: [";
  for (size_t i = 0; i < gen_overrides.size(); ++i) os << (i ? ", " : "") << '"' << gen_overrides[i] << '"';
  os << "]\n";
  return os.str();
}

namespace {

Result<bool> mergeYaml(TrainConfig& cfg, const std::string& text, const std::string& where, bool defaults) {
  try {
    const YAML::Node root = YAML::Load(text);
    if (!root.IsMap()) return makeError(where + ": expected a YAML map of key: value");
    for (const auto& kv : root) {
      const std::string key = kv.first.as<std::string>();
      if (key == "gen") {
        for (const auto& g : kv.second) cfg.gen_overrides.push_back(g.as<std::string>());
        continue;
      }
      if (!defaults && !cfg.values.count(key)) return makeError(where + ": unknown key '" + key + "'");
      if (!kv.second.IsScalar() && !kv.second.IsNull()) return makeError(where + ": " + key + " must be a single value");
      cfg.values[key] = kv.second.IsNull() ? "" : kv.second.as<std::string>();
    }
  } catch (const YAML::Exception& e) {
    return makeError(where + ": " + e.what());
  }
  return true;
}

Result<bool> checkConfig(const TrainConfig& c) {
  try {
    const int imgsz = c.integer("imgsz");
    if (imgsz < 64 || imgsz % 32 != 0) return makeError("train config: imgsz must be a multiple of 32, at least 64 (got " + c.str("imgsz") + ")");
    if (c.integer("batch") < 1) return makeError("train config: batch must be at least 1");
    if (c.integer("epochs") < 1) return makeError("train config: epochs must be at least 1");
    if (c.integer("epoch_images") < 1) return makeError("train config: epoch_images must be at least 1");
    if (c.integer("val_images") < 0) return makeError("train config: val_images must be >= 0");
    if (c.integer("train_images") < 0) return makeError("train config: train_images must be >= 0");
    const std::string opt = c.str("optimizer");
    if (opt != "AdamW" && opt != "SGD") return makeError("train config: optimizer must be AdamW or SGD (got " + opt + ")");
    const std::string km = c.str("kp_mask");
    if (km != "inside" && km != "visible") return makeError("train config: kp_mask must be inside or visible");
    if (c.str("val_set") != "heldout" && c.str("val_set") != "train") return makeError("train config: val_set must be heldout or train");
    if (c.str("val_set") == "train" && c.integer("train_images") < 1) return makeError("train config: val_set=train needs a fixed set (train_images > 0)");
    const std::string dev = c.str("device");
    if (dev != "auto" && dev != "cpu" && dev != "cuda" && dev.rfind("cuda:", 0) != 0)
      return makeError("train config: device must be auto, cpu, cuda or cuda:N (got " + dev + ")");
    if (c.str("data") != "stream") return makeError("train config: data must be 'stream' (got " + c.str("data") + ")");
    if (!(c.num("lr0") > 0)) return makeError("train config: lr0 must be > 0");
    for (const char* k : {"box", "cls", "dfl", "rot", "depth", "kp", "kobj", "lrf", "momentum", "weight_decay", "warmup_epochs", "grad_clip", "time"})
      if (c.num(k) < 0) return makeError(std::string("train config: ") + k + " must be >= 0");
    c.flag("kpt");
    c.flag("ema");
    c.flag("cos_lr");
    c.flag("sym_min");
    c.flag("exist_ok");
  } catch (const Failure& f) {
    return makeError(f.what());
  }
  return true;
}

}  // namespace

Result<TrainConfig> loadTrainConfig(const std::string& file, const std::vector<std::string>& overrides) {
  TrainConfig cfg;
  if (auto r = mergeYaml(cfg, kTrainYaml, "configs/train.yaml", true); !r) return Error{r.error()};
  if (!file.empty()) {
    std::ifstream in(file);
    if (!in) return makeError(file, "cannot open train config");
    std::stringstream ss;
    ss << in.rdbuf();
    if (auto r = mergeYaml(cfg, ss.str(), file, false); !r) return Error{r.error()};
  }
  for (const auto& o : overrides) {
    const auto eq = o.find('=');
    if (eq == std::string::npos || eq == 0) return makeError("override '" + o + "': expected key=value");
    const std::string key = o.substr(0, eq), value = o.substr(eq + 1);
    if (key.rfind("gen.", 0) == 0) {
      cfg.gen_overrides.push_back(key.substr(4) + "=" + value);
      continue;
    }
    if (!cfg.values.count(key)) return makeError("override '" + o + "': unknown key '" + key + "' (see configs/train.yaml)");
    cfg.values[key] = value;
  }
  if (auto r = checkConfig(cfg); !r) return Error{r.error()};
  return cfg;
}

// ------------------------------------------------------------------------------------------------ checkpoints

ModelSpec specOf(const CheckpointMeta& m) {
  auto spec = parseModelSpec(m.model_yaml, m.model_name, m.scale, m.nc, m.keypoints ? 1 : 0);
  if (!spec) throw Failure(spec.error());
  return std::move(spec).take();
}

namespace {

std::string metaYaml(const CheckpointMeta& m) {
  YAML::Emitter e;
  e << YAML::BeginMap;
  e << YAML::Key << "model_name" << YAML::Value << m.model_name;
  e << YAML::Key << "scale" << YAML::Value << m.scale;
  e << YAML::Key << "model_yaml" << YAML::Value << YAML::Literal << m.model_yaml;
  e << YAML::Key << "nc" << YAML::Value << m.nc;
  e << YAML::Key << "keypoints" << YAML::Value << m.keypoints;
  e << YAML::Key << "d_min" << YAML::Value << m.depth.d_min;
  e << YAML::Key << "d_max" << YAML::Value << m.depth.d_max;
  e << YAML::Key << "imgsz" << YAML::Value << m.imgsz;
  e << YAML::Key << "epoch" << YAML::Value << m.epoch;
  e << YAML::Key << "iteration" << YAML::Value << m.iteration;
  e << YAML::Key << "ema_updates" << YAML::Value << m.ema_updates;
  e << YAML::Key << "best_fitness" << YAML::Value << m.best_fitness;
  e << YAML::Key << "run_dir" << YAML::Value << m.run_dir;
  e << YAML::Key << "train_args" << YAML::Value << YAML::Literal << m.train_args;
  e << YAML::Key << "results_csv" << YAML::Value << YAML::Literal << m.results_csv;
  e << YAML::Key << "objects" << YAML::Value << YAML::BeginSeq;
  for (const auto& o : m.objects.objects) {
    e << YAML::BeginMap;
    e << YAML::Key << "obj_id" << YAML::Value << o.obj_id;
    e << YAML::Key << "name" << YAML::Value << o.name;
    e << YAML::Key << "diameter" << YAML::Value << o.diameter;
    e << YAML::Key << "box" << YAML::Value << YAML::Flow
      << std::vector<double>{o.box.min.x(), o.box.min.y(), o.box.min.z(), o.box.max.x(), o.box.max.y(), o.box.max.z()};
    std::vector<double> rots;
    for (const auto& R : o.sym_rotations)
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) rots.push_back(R(r, c));
    e << YAML::Key << "sym_rotations" << YAML::Value << YAML::Flow << rots;
    e << YAML::EndMap;
  }
  e << YAML::EndSeq << YAML::EndMap;
  return e.c_str();
}

Result<CheckpointMeta> parseMeta(const std::string& text, const std::string& path) {
  CheckpointMeta m;
  try {
    const YAML::Node n = YAML::Load(text);
    m.model_name = n["model_name"].as<std::string>();
    m.scale = n["scale"].as<std::string>();
    m.model_yaml = n["model_yaml"].as<std::string>();
    m.nc = n["nc"].as<int>();
    m.keypoints = n["keypoints"].as<bool>();
    m.depth.d_min = n["d_min"].as<double>();
    m.depth.d_max = n["d_max"].as<double>();
    m.imgsz = n["imgsz"].as<int>();
    m.epoch = n["epoch"].as<int>();
    m.iteration = n["iteration"].as<std::int64_t>();
    m.ema_updates = n["ema_updates"].as<std::int64_t>();
    m.best_fitness = n["best_fitness"].as<double>();
    m.run_dir = n["run_dir"].as<std::string>();
    m.train_args = n["train_args"].as<std::string>();
    m.results_csv = n["results_csv"].as<std::string>();
    for (const auto& o : n["objects"]) {
      ObjectInfo info;
      info.obj_id = o["obj_id"].as<int>();
      info.name = o["name"].as<std::string>();
      info.diameter = o["diameter"].as<double>();
      const auto b = o["box"].as<std::vector<double>>();
      if (b.size() != 6) return makeError(path, "checkpoint object box must have 6 numbers");
      info.box.min = {b[0], b[1], b[2]};
      info.box.max = {b[3], b[4], b[5]};
      const auto r = o["sym_rotations"].as<std::vector<double>>();
      if (r.empty() || r.size() % 9) return makeError(path, "checkpoint symmetry rotations must be 3x3 matrices");
      for (size_t k = 0; k < r.size(); k += 9) {
        Eigen::Matrix3d R;
        for (int i = 0; i < 9; ++i) R(i / 3, i % 3) = r[k + static_cast<size_t>(i)];
        info.sym_rotations.push_back(R);
      }
      m.objects.objects.push_back(info);
    }
  } catch (const YAML::Exception& e) {
    return makeError(path, std::string("not a yk6d checkpoint (meta: ") + e.what() + ")");
  }
  if (static_cast<int>(m.objects.objects.size()) != m.nc) return makeError(path, "checkpoint lists a different number of objects than nc");
  return m;
}

void writeState(torch::serialize::OutputArchive& ar, const std::string& prefix, Yk6dNet& net) {
  // CPU copies: a checkpoint written on a GPU loads anywhere.
  for (const auto& p : net->named_parameters()) ar.write(prefix + p.key(), p.value().detach().cpu());
  for (const auto& b : net->named_buffers()) ar.write(prefix + b.key(), b.value().cpu(), /*is_buffer=*/true);
}

}  // namespace

Result<bool> saveCheckpoint(const std::string& path, const CheckpointMeta& meta, Yk6dNet& model, Yk6dNet* ema,
                            torch::optim::Optimizer* optimizer) {
  const std::string tmp = path + ".tmp";
  try {
    torch::serialize::OutputArchive ar;
    ar.write("yk6d_meta", c10::IValue(metaYaml(meta)));
    writeState(ar, "model/", model);
    if (ema) writeState(ar, "ema/", *ema);
    if (optimizer) {
      torch::serialize::OutputArchive oa;
      optimizer->save(oa);
      ar.write("optimizer", oa);
    }
    ar.save_to(tmp);
  } catch (const c10::Error& e) {
    std::error_code ec;
    fs::remove(tmp, ec);
    return makeError(path, std::string("cannot write checkpoint: ") + e.what_without_backtrace());
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return makeError(path, "cannot write checkpoint: " + ec.message());
  return true;
}

namespace {

Result<torch::serialize::InputArchive> openArchive(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return makeError(path, "no such weights file");
  torch::serialize::InputArchive ar;
  try {
    ar.load_from(path);
  } catch (const c10::Error&) {
    return makeError(path, "not a yk6d checkpoint (unreadable archive)");
  }
  return ar;
}

}  // namespace

Result<CheckpointMeta> readCheckpointMeta(const std::string& path) {
  auto ar = openArchive(path);
  if (!ar) return Error{ar.error()};
  c10::IValue v;
  if (!ar.value().try_read("yk6d_meta", v) || !v.isString()) return makeError(path, "not a yk6d checkpoint (no metadata)");
  return parseMeta(v.toStringRef(), path);
}

Result<bool> loadWeights(const std::string& path, Yk6dNet& net, const std::string& which) {
  auto ar = openArchive(path);
  if (!ar) return Error{ar.error()};
  torch::NoGradGuard ng;
  auto load = [&](const std::string& name, torch::Tensor& dst, bool buffer) -> Result<bool> {
    torch::Tensor src;
    if (!ar.value().try_read(which + "/" + name, src, buffer))
      return makeError(path, "weights do not match the model config: no tensor for '" + name + "'");
    if (src.sizes() != dst.sizes()) {
      std::ostringstream os;
      os << "weights do not match the model config: '" << name << "' has shape " << src.sizes() << ", the model expects " << dst.sizes();
      return makeError(path, os.str());
    }
    dst.copy_(src);
    return true;
  };
  for (auto& p : net->named_parameters())
    if (auto r = load(p.key(), p.value(), false); !r) return r;
  for (auto& b : net->named_buffers())
    if (auto r = load(b.key(), b.value(), true); !r) return r;
  return true;
}

Result<bool> loadOptimizer(const std::string& path, torch::optim::Optimizer& optimizer) {
  auto ar = openArchive(path);
  if (!ar) return Error{ar.error()};
  torch::serialize::InputArchive oa;
  if (!ar.value().try_read("optimizer", oa)) return makeError(path, "checkpoint has no optimiser state (is it best.pt? resume from last.pt)");
  try {
    optimizer.load(oa);
  } catch (const c10::Error& e) {
    return makeError(path, std::string("optimiser state does not match: ") + e.what_without_backtrace());
  }
  return true;
}

Result<LoadedNet> loadNet(const std::string& path, const std::string& model_cfg) {
  auto meta = readCheckpointMeta(path);
  if (!meta) return Error{meta.error()};
  LoadedNet ln;
  ln.meta = std::move(meta).take();
  ModelSpec spec;
  if (!model_cfg.empty()) {
    auto s = loadModelSpec(model_cfg, ln.meta.nc, "", ln.meta.keypoints ? 1 : 0);
    if (!s) return Error{s.error()};
    spec = std::move(s).take();
  } else {
    try {
      spec = specOf(ln.meta);
    } catch (const Failure& f) {
      return makeError(path, f.what());
    }
  }
  try {
    ln.net = Yk6dNet(spec);
  } catch (const std::exception& e) {
    return makeError(path, e.what());
  }
  if (auto r = loadWeights(path, ln.net, "model"); !r) return Error{r.error()};
  if (torch::cuda::is_available()) ln.net->to(torch::kCUDA);  // inference on the GPU when this LibTorch has one
  ln.net->eval();
  return ln;
}

// ------------------------------------------------------------------------------------------------ training

namespace {

// Exponential moving average of the weights (Ultralytics ModelEMA).
struct Ema {
  Yk6dNet net{nullptr};
  std::int64_t updates = 0;
  double decay = 0.9999, tau = 2000;

  void update(Yk6dNet& model) {
    torch::NoGradGuard ng;
    ++updates;
    const double d = decay * (1.0 - std::exp(-static_cast<double>(updates) / tau));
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

// Images by global index: the generator's stream (fresh images) or a fixed set cycled.
class SampleSource {
 public:
  SampleSource(std::shared_ptr<generator::Generator> g, std::int64_t first, int fixed, int workers)
      : g_(std::move(g)), next_(first) {
    if (fixed > 0) {
      std::vector<std::int64_t> idx(static_cast<size_t>(fixed));
      for (int i = 0; i < fixed; ++i) idx[static_cast<size_t>(i)] = i;
      auto r = g_->generate(idx);
      if (!r) throw Failure(r.error());
      fixed_ = std::move(r).take();
    } else {
      stream_ = std::make_unique<generator::Stream>(g_, first, -1, workers, 48);
    }
  }
  generator::Sample next() {
    const std::int64_t i = next_++;
    if (!fixed_.empty()) return fixed_[static_cast<size_t>(i % static_cast<std::int64_t>(fixed_.size()))];
    auto s = stream_->next();
    if (!s) throw Failure("generator stream ended");
    return std::move(*s);
  }

 private:
  std::shared_ptr<generator::Generator> g_;
  std::int64_t next_;
  std::vector<generator::Sample> fixed_;
  std::unique_ptr<generator::Stream> stream_;
};

struct ValMetrics {
  double add_s_01d = 0, proj2d_5px = 0, cm5deg5 = 0, rot_med = 180, trans_med_mm = 1e9, recall = 0;
  int count = 0;
  double fitness() const { return add_s_01d + 0.1 * proj2d_5px + 0.01 * (1.0 - rot_med / 180.0); }
};

struct ScoredModel {
  std::vector<Eigen::Vector3d> pts;
  std::vector<geometry::Pose> sym;
  double diameter = 0;
};

// Scores the best-scoring detection of each GT instance's object; a miss counts as wrong (180 deg, inf).
ValMetrics scoreDetections(const std::vector<generator::Sample>& val, const std::vector<std::vector<Detection>>& dets,
                           const std::vector<ScoredModel>& models, const ObjectTable& objects, double visib_min) {
  ValMetrics m;
  std::vector<double> rot, trans;
  int add_ok = 0, proj_ok = 0, cm_ok = 0, found = 0;
  for (size_t i = 0; i < val.size(); ++i) {
    std::vector<bool> used(dets[i].size(), false);
    for (const auto& gt : val[i].instances) {
      const int c = objects.classOf(gt.obj_id);
      if (c < 0 || gt.visib_fract < visib_min) continue;
      ++m.count;
      // The highest-scoring unused detection of the object (dets are sorted by score), as `yk6d eval` scores.
      int best = -1;
      for (size_t k = 0; k < dets[i].size() && best < 0; ++k)
        if (!used[k] && dets[i][k].cls == c) best = static_cast<int>(k);
      const double best_err = best < 0 ? 1e18
                                        : geometry::addErrorSymmetric(models[static_cast<size_t>(c)].pts, dets[i][static_cast<size_t>(best)].pose,
                                                                      gt.pose, models[static_cast<size_t>(c)].sym);
      if (best < 0) {
        rot.push_back(180.0);
        trans.push_back(1e9);
        continue;
      }
      used[static_cast<size_t>(best)] = true;
      // Detected: that detection's box overlaps the visible box (continuous pixel edges) by IoU >= 0.5.
      const auto& vb = gt.bbox_visib;
      const Eigen::Vector4d visible_box(vb.x - 0.5, vb.y - 0.5, vb.x + vb.w + 0.5, vb.y + vb.h + 0.5);
      if (boxIou(dets[i][static_cast<size_t>(best)].box, visible_box) >= 0.5) ++found;
      const auto& est = dets[i][static_cast<size_t>(best)].pose;
      const auto& sm = models[static_cast<size_t>(c)];
      add_ok += geometry::addCorrect(best_err, sm.diameter) ? 1 : 0;
      proj_ok += geometry::projectionError(sm.pts, est, gt.pose, val[i].camera) < 5.0 ? 1 : 0;
      cm_ok += geometry::cm5deg5Correct(est, gt.pose) ? 1 : 0;
      rot.push_back(geometry::rotationErrorRad(est, gt.pose) * 180.0 / M_PI);
      trans.push_back(geometry::translationError(est, gt.pose) * 1000.0);
    }
  }
  if (m.count > 0) {
    m.add_s_01d = static_cast<double>(add_ok) / m.count;
    m.proj2d_5px = static_cast<double>(proj_ok) / m.count;
    m.cm5deg5 = static_cast<double>(cm_ok) / m.count;
    m.recall = static_cast<double>(found) / m.count;
    m.rot_med = median(rot);
    m.trans_med_mm = median(trans);
  }
  return m;
}

cv::Mat overlayMosaic(const std::vector<generator::Sample>& val, const std::vector<std::vector<Detection>>& dets,
                      const ObjectTable& objects, int n) {
  std::vector<cv::Mat> tiles;
  for (int i = 0; i < std::min<int>(n, static_cast<int>(val.size())); ++i) {
    cv::Mat img = val[static_cast<size_t>(i)].rgb.clone();
    for (const auto& gt : val[static_cast<size_t>(i)].instances) {
      const int c = objects.classOf(gt.obj_id);
      if (c >= 0) viz::drawBox3d(img, val[static_cast<size_t>(i)].camera, gt.pose, objects.objects[static_cast<size_t>(c)].box, {0, 200, 0}, 1);
    }
    for (const auto& d : detectionsToDraw(dets[static_cast<size_t>(i)], 0.25)) {
      viz::drawBox3d(img, val[static_cast<size_t>(i)].camera, d.pose, objects.objects[static_cast<size_t>(d.cls)].box, {255, 0, 255}, 2);
      char buf[64];
      std::snprintf(buf, sizeof buf, "%s %.2f", objects.objects[static_cast<size_t>(d.cls)].name.c_str(), d.score);
      cv::putText(img, buf, cv::Point(static_cast<int>(d.box.x()), std::max(12, static_cast<int>(d.box.y()) - 4)), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                  {255, 0, 255}, 1, cv::LINE_AA);
    }
    cv::resize(img, img, cv::Size(320, 320 * img.rows / std::max(1, img.cols)));
    tiles.push_back(img);
  }
  if (tiles.empty()) return {};
  const int cols = std::min<int>(4, static_cast<int>(tiles.size()));
  const int rows = (static_cast<int>(tiles.size()) + cols - 1) / cols;
  cv::Mat mosaic(rows * tiles[0].rows, cols * tiles[0].cols, CV_8UC3, cv::Scalar(114, 114, 114));
  for (size_t i = 0; i < tiles.size(); ++i) {
    const int r = static_cast<int>(i) / cols, c = static_cast<int>(i) % cols;
    tiles[i].copyTo(mosaic(cv::Rect(c * tiles[0].cols, r * tiles[0].rows, tiles[i].cols, std::min(tiles[i].rows, tiles[0].rows))));
  }
  cv::putText(mosaic, "green: ground truth   magenta: prediction", {8, mosaic.rows - 8}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {255, 255, 255}, 1, cv::LINE_AA);
  return mosaic;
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

Result<TrainResult> runTraining(const TrainConfig& cfg, const std::string& resume_from) {
  using Clock = std::chrono::steady_clock;
  setTorchThreads(cfg.integer("threads"));
  const int seed = cfg.integer("seed");
  torch::manual_seed(static_cast<std::uint64_t>(seed));

  // --- generator (train stream) and a held-out validation set without augmentation.
  // lavapipe starts a thread per core by default; the network needs the cores and the renderer keeps ahead on one.
  ::setenv("LP_NUM_THREADS", "1", /*overwrite=*/0);
  auto gcfg = generator::loadConfig(cfg.str("generate"), cfg.gen_overrides);
  if (!gcfg) return Error{gcfg.error()};
  generator::GeneratorConfig gc = std::move(gcfg).take();
  if (gc.renderers > 1) gc.renderers = 1;  // the network takes the cores; one renderer keeps ahead of it
  auto gen = generator::Generator::create(gc, static_cast<std::uint64_t>(seed));
  if (!gen) return Error{gen.error()};
  auto g = std::make_shared<generator::Generator>(std::move(gen).take());

  ObjectTable objects;
  std::vector<ScoredModel> scored;
  for (size_t i = 0; i < g->targets().size(); ++i) {
    const auto& mdl = g->targets()[i];
    ObjectInfo o;
    o.obj_id = g->objIds()[i];
    o.name = mdl.name;
    o.box = mdl.box;
    o.diameter = mdl.diameter;
    o.symmetries = mdl.symmetries;
    expandSymmetries(o);
    objects.objects.push_back(o);
    ScoredModel sm;
    sm.pts = mdl.points();
    sm.diameter = mdl.diameter;
    sm.sym = mdl.symmetries.transforms(mdl.diameter / 2, 0.01 * mdl.diameter);
    if (sm.pts.size() > 2000) {  // scoring on a subset keeps validation cheap
      std::vector<Eigen::Vector3d> sub;
      const size_t step = sm.pts.size() / 2000 + 1;
      for (size_t k = 0; k < sm.pts.size(); k += step) sub.push_back(sm.pts[k]);
      sm.pts = sub;
    }
    scored.push_back(std::move(sm));
  }
  const geometry::DepthRange depth{gc.d_min, gc.d_max};

  std::vector<generator::Sample> val;
  const int n_val = cfg.integer("val_images");
  const bool val_on_train = cfg.str("val_set") == "train";
  if (val_on_train) {
    // The fixed training images themselves (to check that a run can fit them).
    std::vector<std::int64_t> idx;
    for (int i = 0; i < std::min(n_val, cfg.integer("train_images")); ++i) idx.push_back(i);
    auto r = g->generate(idx);
    if (!r) return Error{r.error()};
    val = std::move(r).take();
  } else if (n_val > 0) {
    generator::GeneratorConfig vc = gc;
    vc.hsv_h = vc.hsv_s = vc.hsv_v = 0;
    vc.blur_prob = 0;
    vc.noise_std = 0;
    vc.inplane_rotation = 0;
    auto vg = generator::Generator::create(vc, static_cast<std::uint64_t>(seed) + 7777);
    if (!vg) return Error{vg.error()};
    std::vector<std::int64_t> idx;
    for (int i = 0; i < n_val; ++i) idx.push_back(i);
    for (size_t k = 0; k < idx.size(); k += 8) {
      std::vector<std::int64_t> part(idx.begin() + static_cast<std::ptrdiff_t>(k), idx.begin() + static_cast<std::ptrdiff_t>(std::min(idx.size(), k + 8)));
      auto r = vg.value().generate(part);
      if (!r) return Error{r.error()};
      for (auto& s : r.value()) val.push_back(std::move(s));
    }
  }

  // --- model, EMA, optimiser
  auto spec_r = loadModelSpec(cfg.str("model"), static_cast<int>(objects.objects.size()), "", cfg.flag("kpt") ? 1 : 0);
  if (!spec_r) return Error{spec_r.error()};
  const ModelSpec spec = std::move(spec_r).take();
  const torch::Device device = trainingDevice(cfg.str("device"));
  Yk6dNet net(spec);
  Ema ema;
  ema.net = Yk6dNet(spec);
  net->to(device);
  ema.net->to(device);
  ema.decay = cfg.num("ema_decay");
  ema.tau = cfg.num("ema_tau");
  copyWeights(ema.net, net);
  for (auto& p : ema.net->parameters()) p.set_requires_grad(false);

  std::vector<torch::Tensor> decay_params, no_decay_params;
  for (const auto& p : net->named_parameters()) {
    const bool is_weight = p.key().size() > 6 && p.key().substr(p.key().size() - 6) == "weight" && p.value().dim() > 1;
    (is_weight ? decay_params : no_decay_params).push_back(p.value());
  }
  const double lr0 = cfg.num("lr0"), wd = cfg.num("weight_decay"), momentum = cfg.num("momentum");
  std::unique_ptr<torch::optim::Optimizer> opt;
  const bool sgd = cfg.str("optimizer") == "SGD";
  if (sgd) {
    std::vector<torch::optim::OptimizerParamGroup> groups;
    groups.emplace_back(decay_params, std::make_unique<torch::optim::SGDOptions>(torch::optim::SGDOptions(lr0).momentum(momentum).nesterov(true).weight_decay(wd)));
    groups.emplace_back(no_decay_params, std::make_unique<torch::optim::SGDOptions>(torch::optim::SGDOptions(lr0).momentum(momentum).nesterov(true).weight_decay(0)));
    opt = std::make_unique<torch::optim::SGD>(std::move(groups), torch::optim::SGDOptions(lr0));
  } else {
    std::vector<torch::optim::OptimizerParamGroup> groups;
    groups.emplace_back(decay_params, std::make_unique<torch::optim::AdamWOptions>(torch::optim::AdamWOptions(lr0).betas({momentum, 0.999}).weight_decay(wd)));
    groups.emplace_back(no_decay_params, std::make_unique<torch::optim::AdamWOptions>(torch::optim::AdamWOptions(lr0).betas({momentum, 0.999}).weight_decay(0)));
    opt = std::make_unique<torch::optim::AdamW>(std::move(groups), torch::optim::AdamWOptions(lr0));
  }
  auto setLr = [&](double lr) {
    for (auto& group : opt->param_groups()) {
      if (sgd) static_cast<torch::optim::SGDOptions&>(group.options()).lr(lr);
      else static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
    }
  };

  // --- run folder, or the resumed state
  CheckpointMeta meta;
  meta.model_name = spec.name;
  meta.model_yaml = spec.yaml_text;
  meta.scale = spec.scale;
  meta.nc = spec.nc;
  meta.keypoints = spec.keypoints;
  meta.objects = objects;
  meta.depth = depth;
  meta.imgsz = cfg.integer("imgsz");
  meta.train_args = cfg.yaml();
  const std::string header =
      "epoch,time_s,train/box,train/cls,train/dfl,train/rot,train/depth,train/kp,train/kobj,train/loss,"
      "metrics/add_s_01d,metrics/proj2d_5px,metrics/cm5deg5,metrics/rot_err_med_deg,metrics/trans_err_med_mm,metrics/det_iou50,lr\n";
  if (!resume_from.empty()) {
    auto m = readCheckpointMeta(resume_from);
    if (!m) return Error{m.error()};
    const CheckpointMeta old = std::move(m).take();
    if (auto r = loadWeights(resume_from, net, "model"); !r) return Error{r.error()};
    if (auto r = loadWeights(resume_from, ema.net, "ema"); !r) return Error{r.error()};
    if (auto r = loadOptimizer(resume_from, *opt); !r) return Error{r.error()};
    meta.epoch = old.epoch;
    meta.iteration = old.iteration;
    meta.ema_updates = old.ema_updates;
    meta.best_fitness = old.best_fitness;
    meta.results_csv = old.results_csv;
    meta.run_dir = old.run_dir;
    ema.updates = old.ema_updates;
  } else {
    meta.run_dir = newRunDir(cfg.str("project"), cfg.str("name"), cfg.flag("exist_ok"));
    meta.results_csv = header;
  }
  const fs::path run(meta.run_dir);
  std::error_code ec;
  fs::create_directories(run / "weights", ec);
  if (ec) return makeError(meta.run_dir, "cannot create run folder: " + ec.message());
  if (auto r = writeTextAtomic(run / "args.yaml", cfg.yaml()); !r) return Error{r.error()};
  // The untrained network, as a baseline for `yk6d eval --weights weights/init.pt`.
  if (resume_from.empty()) {
    if (auto r = saveCheckpoint((run / "weights" / "init.pt").string(), meta, net, nullptr, nullptr); !r) return Error{r.error()};
  }

  const int epochs = cfg.integer("epochs"), batch = cfg.integer("batch");
  const std::int64_t ipe = (cfg.integer("epoch_images") + batch - 1) / batch;  // iterations per epoch
  const std::int64_t total_iters = ipe * epochs;
  const std::int64_t warmup = static_cast<std::int64_t>(std::llround(cfg.num("warmup_epochs") * static_cast<double>(ipe)));
  const double lrf = cfg.num("lrf");
  const bool cos_lr = cfg.flag("cos_lr");
  auto lrAt = [&](std::int64_t it) {
    const double x = std::min(1.0, static_cast<double>(it) / static_cast<double>(std::max<std::int64_t>(1, total_iters)));
    const double f = cos_lr ? ((1 - std::cos(x * M_PI)) / 2) * (lrf - 1) + 1 : (1 - x) * (1.0 - lrf) + lrf;
    double lr = lr0 * f;
    if (it < warmup) lr *= static_cast<double>(it + 1) / static_cast<double>(warmup);
    return lr;
  };

  LossOptions lo;
  lo.box = cfg.num("box");
  lo.cls = cfg.num("cls");
  lo.dfl = cfg.num("dfl");
  lo.rot = cfg.num("rot");
  lo.depth = cfg.num("depth");
  lo.kp = cfg.num("kp");
  lo.kobj = cfg.num("kobj");
  lo.sym_min = cfg.flag("sym_min");
  lo.kp_inside = cfg.str("kp_mask") == "inside";
  lo.assigner.topk = cfg.integer("topk");
  lo.assigner.alpha = cfg.num("tal_alpha");
  lo.assigner.beta = cfg.num("tal_beta");
  BatchOptions bo;
  bo.imgsz = meta.imgsz;
  bo.visib_min = cfg.num("visib_min");
  bo.depth = depth;
  DecodeOptions dopts;
  dopts.conf = 0.0;  // validation scores the best-scoring detection per object (LINEMOD's protocol), however unsure
  dopts.iou = cfg.num("iou");
  dopts.max_det = cfg.integer("max_det");
  dopts.depth = depth;
  const double grad_clip = cfg.num("grad_clip");
  const bool use_ema = cfg.flag("ema");
  const double time_limit_s = cfg.num("time") * 60.0;

  // YK6D_FAULT_NAN_LOSS_AT=N makes iteration N's loss NaN: how the tests check that such a run stops cleanly.
  const char* fault_env = std::getenv("YK6D_FAULT_NAN_LOSS_AT");
  const std::int64_t fault_nan_at = fault_env ? std::atoll(fault_env) : -1;
  SampleSource source(g, meta.iteration * batch, cfg.integer("train_images"), std::max(1, cfg.integer("workers")));

  TrainResult result;
  result.run_dir = meta.run_dir;
  std::int64_t n_params = 0;
  for (const auto& p : net->parameters()) n_params += p.numel();
  std::fprintf(stderr, "train: %s (%lld parameters), %zu object(s), imgsz %d, batch %d, %d epochs x %lld iterations, on %s (%d LibTorch threads) -> %s\n",
               spec.name.c_str(), static_cast<long long>(n_params), objects.objects.size(), meta.imgsz, batch, epochs,
               static_cast<long long>(ipe), device.str().c_str(), at::get_num_threads(), meta.run_dir.c_str());
  const auto t_start = Clock::now();
  for (int epoch = meta.epoch; epoch < epochs; ++epoch) {
    net->train();
    ProgressBar bar("epoch " + std::to_string(epoch + 1) + "/" + std::to_string(epochs), ipe);
    std::array<double, 7> sums{};
    double total_sum = 0;
    for (std::int64_t it = 0; it < ipe; ++it) {
      const std::int64_t ni = meta.iteration;
      const double lr = lrAt(ni);
      setLr(lr);
      std::vector<generator::Sample> samples;
      for (int k = 0; k < batch; ++k) samples.push_back(source.next());
      std::vector<const generator::Sample*> ptrs;
      for (const auto& s : samples) ptrs.push_back(&s);
      Batch b = makeBatch(ptrs, objects, bo);
      const HeadOutput out = net->forward(b.images.to(device));
      LossResult loss = computeLoss(out, b.targets.to(device), lo);
      double lt = loss.total.item<double>();
      if (fault_nan_at >= 0 && ni == fault_nan_at) lt = std::nan("");  // fault injection (tests)
      if (!std::isfinite(lt)) {
        bar.finish();
        const std::string path = (run / "weights" / "last.pt").string();
        if (auto r = saveCheckpoint(path, meta, net, &ema.net, opt.get()); !r) return Error{r.error()};
        std::string parts;
        for (size_t i = 0; i < loss.parts.size(); ++i) parts += std::string(i ? ", " : "") + kLossNames[i] + " " + std::to_string(loss.parts[i]);
        return makeError("training stopped: non-finite loss at iteration " + std::to_string(ni) + " (" + parts +
                         "); the weights before this step are in " + path);
      }
      opt->zero_grad();
      loss.total.backward();
      torch::nn::utils::clip_grad_norm_(net->parameters(), grad_clip);
      opt->step();
      if (use_ema) ema.update(net);
      ++meta.iteration;
      for (size_t i = 0; i < sums.size(); ++i) sums[i] += loss.parts[i];
      total_sum += lt / batch;
      std::ostringstream sfx;
      sfx << std::fixed << std::setprecision(3) << "loss " << total_sum / static_cast<double>(it + 1) << " box " << sums[0] / static_cast<double>(it + 1)
          << " rot " << sums[3] / static_cast<double>(it + 1) << " depth " << sums[4] / static_cast<double>(it + 1) << " kp "
          << sums[5] / static_cast<double>(it + 1);
      bar.setSuffix(sfx.str());
      bar.tick();
    }
    bar.finish();
    meta.epoch = epoch + 1;
    meta.ema_updates = ema.updates;
    const double epoch_loss = total_sum / static_cast<double>(ipe);
    result.epoch_losses.push_back(epoch_loss);
    result.last_loss = epoch_loss;

    // --- validation with the EMA weights
    Yk6dNet& vnet = use_ema ? ema.net : net;
    vnet->eval();
    ValMetrics vm;
    if (!val.empty()) {
      std::vector<std::vector<Detection>> dets;
      torch::NoGradGuard ng;
      for (size_t k = 0; k < val.size(); k += 8) {
        std::vector<const generator::Sample*> ptrs;
        for (size_t j = k; j < std::min(val.size(), k + 8); ++j) ptrs.push_back(&val[j]);
        Batch b = makeBatch(ptrs, objects, bo);
        auto d = decode(vnet->forward(b.images.to(device)), b.letterbox, b.cameras, objects, dopts);
        for (auto& x : d) dets.push_back(std::move(x));
      }
      vm = scoreDetections(val, dets, scored, objects, bo.visib_min);
      const cv::Mat mosaic = overlayMosaic(val, dets, objects, cfg.integer("overlays"));
      if (!mosaic.empty()) cv::imwrite((run / "val_pred.jpg").string(), mosaic);
    }
    vnet->train();
    const double elapsed = std::chrono::duration<double>(Clock::now() - t_start).count();
    std::ostringstream row;
    row << std::setprecision(6) << meta.epoch << "," << elapsed;
    for (double s : sums) row << "," << s / static_cast<double>(ipe);
    row << "," << epoch_loss << "," << vm.add_s_01d << "," << vm.proj2d_5px << "," << vm.cm5deg5 << "," << vm.rot_med << ","
        << vm.trans_med_mm << "," << vm.recall << "," << lrAt(meta.iteration) << "\n";
    meta.results_csv += row.str();
    std::fprintf(stderr, "  val: ADD(-S) 0.1d %.3f  2D 5px %.3f  5cm5deg %.3f  rot med %.1f deg  trans med %s mm  detected (IoU 0.5) %.3f of %d\n", vm.add_s_01d,
                 vm.proj2d_5px, vm.cm5deg5, vm.rot_med, vm.trans_med_mm >= 1e8 ? "inf" : std::to_string(static_cast<int>(std::lround(vm.trans_med_mm))).c_str(),
                 vm.recall, vm.count);
    const bool best = val.empty() || vm.fitness() > meta.best_fitness;  // without validation, best = last
    if (best) meta.best_fitness = vm.fitness();
    if (auto r = writeTextAtomic(run / "results.csv", meta.results_csv); !r) return Error{r.error()};
    if (auto r = saveCheckpoint((run / "weights" / "last.pt").string(), meta, net, &ema.net, opt.get()); !r) return Error{r.error()};
    if (best) {
      if (auto r = saveCheckpoint((run / "weights" / "best.pt").string(), meta, vnet, nullptr, nullptr); !r) return Error{r.error()};
    }
    std::vector<viz::Series> series;
    std::string err;
    if (viz::readCsvSeries((run / "results.csv").string(), series, err)) {
      series.erase(std::remove_if(series.begin(), series.end(), [](const viz::Series& s) { return s.name == "time_s" || s.name == "lr"; }), series.end());
      cv::imwrite((run / "results.png").string(), viz::plotGrid(series, 5));
    }
    result.epochs_done = meta.epoch;
    result.add_s_01d = vm.add_s_01d;
    result.rot_err_med_deg = vm.rot_med;
    result.trans_err_med_mm = vm.trans_med_mm;
    result.best_fitness = meta.best_fitness;
    if (time_limit_s > 0 && elapsed > time_limit_s && epoch + 1 < epochs) {
      std::fprintf(stderr, "train: time limit (%.1f min) reached after epoch %d; resume with --resume %s\n", time_limit_s / 60, meta.epoch,
                   (run / "weights" / "last.pt").string().c_str());
      break;
    }
  }
  return result;
}

}  // namespace

std::string newRunDir(const std::string& project, const std::string& name, bool exist_ok) {
  fs::path p = fs::path(project) / name;
  if (!exist_ok) {
    for (int k = 2; fs::exists(p); ++k) p = fs::path(project) / (name + std::to_string(k));
  }
  return p.string();
}

Result<TrainResult> train(const TrainConfig& cfg) {
  try {
    return runTraining(cfg, "");
  } catch (const Failure& f) {
    return makeError(f.what());
  } catch (const c10::Error& e) {
    return makeError(std::string("training failed: ") + e.what_without_backtrace());
  }
}

Result<TrainResult> resumeTraining(const std::string& last_pt, const std::vector<std::string>& overrides) {
  auto meta = readCheckpointMeta(last_pt);
  if (!meta) return Error{meta.error()};
  {
    auto ar = openArchive(last_pt);
    torch::serialize::InputArchive oa;
    if (!ar || !ar.value().try_read("optimizer", oa))
      return makeError(last_pt, "has no optimiser state (best.pt and init.pt keep only weights): resume from weights/last.pt");
  }
  TrainConfig cfg;
  if (auto r = mergeYaml(cfg, kTrainYaml, "configs/train.yaml", true); !r) return Error{r.error()};
  if (auto r = mergeYaml(cfg, meta.value().train_args, last_pt, false); !r) return Error{r.error()};
  for (const auto& o : overrides) {
    const auto eq = o.find('=');
    const std::string key = eq == std::string::npos ? o : o.substr(0, eq);
    if (key != "epochs" && key != "time") return makeError("--resume: only epochs= and time= may change (got '" + o + "')");
    cfg.values[key] = o.substr(eq + 1);
  }
  if (auto r = checkConfig(cfg); !r) return Error{r.error()};
  try {
    return runTraining(cfg, last_pt);
  } catch (const Failure& f) {
    return makeError(f.what());
  } catch (const c10::Error& e) {
    return makeError(std::string("training failed: ") + e.what_without_backtrace());
  }
}

}  // namespace yk6d::trainer
