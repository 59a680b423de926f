// TrainConfig: one field table for parsing, overrides, checks and args.yaml.
#include "yk6d/trainer/training/config.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>

#include "train_yaml.hpp"
#include "yk6d/core/config_fields.hpp"
#include "yk6d/trainer/network/pose_coding.hpp"
#include "yk6d/trainer/network/strides.hpp"

namespace yk6d::trainer {

namespace {

using config::BadValue;
using config::Field;
using config::intList;
using config::scalar;
using config::splitList;
using config::toDouble;
using config::toInt;

DataSourceSpec parseSourceText(const std::string& text) {
  DataSourceSpec s;
  std::string body = text;
  const auto at = text.rfind('@');
  if (at != std::string::npos) {
    body = text.substr(0, at);
    s.weight = toDouble(text.substr(at + 1));
    if (!(s.weight > 0)) throw BadValue("'" + text + "': the weight after @ must be > 0");
  }
  if (body == "stream") {
    s.kind = "stream";
  } else if (body.rfind("bop:", 0) == 0 && body.size() > 4) {
    s.kind = "bop";
    s.path = body.substr(4);
  } else {
    throw BadValue("'" + text + "' is not a source (stream or bop:SPLIT_DIR, with an optional @WEIGHT)");
  }
  return s;
}

std::vector<DataSourceSpec> dataList(const YAML::Node& n) {
  std::vector<DataSourceSpec> out;
  if (n.IsSequence()) {
    for (const auto& e : n) {
      if (e.IsScalar()) {
        out.push_back(parseSourceText(e.as<std::string>()));
        continue;
      }
      if (!e.IsMap()) throw BadValue("each source is 'stream', 'bop:DIR' or a map with source, weight, objects, images");
      DataSourceSpec s = parseSourceText(scalar(e["source"]));
      for (const auto& kv : e) {
        const std::string k = kv.first.as<std::string>();
        if (k == "source") continue;
        if (k == "weight") {
          s.weight = toDouble(scalar(kv.second));
          if (!(s.weight > 0)) throw BadValue("source " + s.text() + ": weight must be > 0");
        } else if (k == "objects") {
          s.objects = intList(kv.second);
        } else if (k == "images") {
          s.images = scalar(kv.second);
        } else {
          throw BadValue("source " + s.text() + ": unknown field '" + k + "' (source, weight, objects, images)");
        }
      }
      if (s.kind == "stream" && (!s.objects.empty() || !s.images.empty()))
        throw BadValue("the stream takes no objects or images (set gen.objects)");
      out.push_back(s);
    }
  } else {
    for (const auto& t : splitList(scalar(n), ',')) out.push_back(parseSourceText(t));
  }
  if (out.empty()) throw BadValue("needs at least one source");
  return out;
}

std::map<int, std::string> nameMap(const YAML::Node& n) {
  std::map<int, std::string> out;
  if (n.IsNull()) return out;
  if (n.IsMap()) {
    for (const auto& kv : n) out[toInt(kv.first.as<std::string>())] = scalar(kv.second);
    return out;
  }
  for (const auto& item : splitList(scalar(n), ',')) {
    const auto c = item.find(':');
    if (c == std::string::npos) throw BadValue("'" + item + "': expected obj_id:name");
    out[toInt(item.substr(0, c))] = item.substr(c + 1);
  }
  return out;
}

Field f(std::map<int, std::string>& v) {
  return {[&v](const YAML::Node& n) { v = nameMap(n); }, [&v](YAML::Emitter& e) { e << YAML::Flow << v; }};
}
Field f(std::vector<DataSourceSpec>& v) {
  return {[&v](const YAML::Node& n) { v = dataList(n); },
          [&v](YAML::Emitter& e) {
            e << YAML::BeginSeq;
            for (const auto& s : v) {
              e << YAML::Flow << YAML::BeginMap << YAML::Key << "source" << YAML::Value << (s.kind == "stream" ? "stream" : "bop:" + s.path);
              if (s.weight > 0) e << YAML::Key << "weight" << YAML::Value << s.weight;
              if (!s.objects.empty()) e << YAML::Key << "objects" << YAML::Value << YAML::Flow << s.objects;
              if (!s.images.empty()) e << YAML::Key << "images" << YAML::Value << s.images;
              e << YAML::EndMap;
            }
            e << YAML::EndSeq;
          }};
}
Field f(std::vector<std::string>& v) {  // gen: a list of KEY=value
  return {[&v](const YAML::Node& n) {
            if (n.IsNull()) return;
            if (!n.IsSequence()) throw BadValue("must be a list of KEY=value");
            for (const auto& g : n) v.push_back(scalar(g));
          },
          [&v](YAML::Emitter& e) { e << YAML::Flow << v; }};
}

// Key order = configs/train.yaml order (args.yaml reads like it).
config::FieldTable fields(TrainConfig& c) {
  return {
      {"model", config::bind(c.model)}, {"data", f(c.data)}, {"generate", config::bind(c.generate)}, {"objects", config::bind(c.objects)}, {"names", f(c.names)},
      {"symmetric", config::bind(c.symmetric)}, {"images", config::bind(c.images)}, {"bg_replace", config::bind(c.bg_replace)}, {"bop_negatives", config::bind(c.bop_negatives)}, {"d_min", config::bind(c.d_min)}, {"d_max", config::bind(c.d_max)},
      {"rot_frame", config::bind(c.rot_frame)}, {"depth_norm", config::bind(c.depth_norm)}, {"f_ref", config::bind(c.f_ref)}, {"planar_twin", config::bind(c.planar_twin)},
      {"train_images", config::bind(c.train_images)}, {"stream_reuse", config::bind(c.stream_reuse)}, {"val_images", config::bind(c.val_images)}, {"val_set", config::bind(c.val_set)}, {"val_data", config::bind(c.val_data)},
      {"val_list", config::bind(c.val_list)}, {"imgsz", config::bind(c.imgsz)}, {"rect", config::bind(c.rect)}, {"visib_min", config::bind(c.visib_min)}, {"calib_visib", config::bind(c.calib_visib)}, {"calib_images", config::bind(c.calib_images)}, {"kpt", config::bind(c.kpt)}, {"rot_ch", config::bind(c.rot_ch)}, {"depth_ch", config::bind(c.depth_ch)}, {"weights", config::bind(c.weights)},
      {"weights_strict", config::bind(c.weights_strict)}, {"weights_classes", config::bind(c.weights_classes)},
      {"epochs", config::bind(c.epochs)}, {"epoch_images", config::bind(c.epoch_images)}, {"batch", config::bind(c.batch)}, {"time", config::bind(c.time)}, {"optimizer", config::bindEnum(c.optimizer, "optimizer", {{Optimizer::AdamW, "AdamW"}, {Optimizer::SGD, "SGD"}})},
      {"lr0", config::bind(c.lr0)}, {"lrf", config::bind(c.lrf)}, {"cos_lr", config::bind(c.cos_lr)}, {"momentum", config::bind(c.momentum)}, {"weight_decay", config::bind(c.weight_decay)},
      {"warmup_epochs", config::bind(c.warmup_epochs)}, {"grad_clip", config::bind(c.grad_clip)}, {"ema", config::bind(c.ema)}, {"flat_params", config::bind(c.flat_params)}, {"ema_decay", config::bind(c.ema_decay)},
      {"ema_tau", config::bind(c.ema_tau)}, {"seed", config::bind(c.seed)},
      {"box", config::bind(c.box)}, {"cls", config::bind(c.cls)}, {"dfl", config::bind(c.dfl)}, {"rot", config::bind(c.rot)}, {"rot_raw", config::bind(c.rot_raw)}, {"depth", config::bind(c.depth)}, {"depth_loss", config::bindEnum(c.depth_loss, "depth_loss", {{DepthLoss::SmoothL1, "smooth_l1"}, {DepthLoss::Bce, "bce"}})}, {"kp", config::bind(c.kp)}, {"kobj", config::bind(c.kobj)},
      {"sym_min", config::bind(c.sym_min)}, {"sym_targets", config::bindEnum(c.sym_targets, "sym_targets", {{SymTargets::Canonical, "canonical"}, {SymTargets::Raw, "raw"}})}, {"sym_hints", config::bind(c.sym_hints)}, {"kp_mask", config::bindEnum(c.kp_mask, "kp_mask", {{KpMask::Inside, "inside"}, {KpMask::Visible, "visible"}})}, {"topk", config::bind(c.topk)}, {"cls_loss", config::bindEnum(c.cls_loss, "cls_loss", {{ClsLoss::Bce, "bce"}, {ClsLoss::Qfl, "qfl"}})}, {"cls_target", config::bindEnum(c.cls_target, "cls_target", {{ClsTarget::Iou, "iou"}, {ClsTarget::One, "one"}})}, {"tal_alpha", config::bind(c.tal_alpha)}, {"tal_beta", config::bind(c.tal_beta)},
      {"conf", config::bind(c.conf)}, {"iou", config::bind(c.iou)}, {"max_det", config::bind(c.max_det)}, {"overlays", config::bind(c.overlays)},
      {"project", config::bind(c.project)}, {"name", config::bind(c.name)}, {"exist_ok", config::bind(c.exist_ok)}, {"device", config::bind(c.device)}, {"memory_format", config::bind(c.memory_format)}, {"threads", config::bind(c.threads)},
      {"workers", config::bind(c.workers)}, {"dist_timeout", config::bind(c.dist_timeout)}, {"dist_bucket_mb", config::bind(c.dist_bucket_mb)}, {"freeze_bn", config::bind(c.freeze_bn)}, {"gen", f(c.gen_overrides)},
  };
}

// `record`: the keys count as given by the user (TrainConfig::given); the bundled defaults and a resumed run's
// args.yaml do not.
Result<bool> mergeYaml(TrainConfig& cfg, const std::string& text, const std::string& where, bool record) {
  auto table = fields(cfg);
  auto r = config::mergeYaml(table, text, where, "configs/train.yaml", [&](const std::string& key) {
    if (record) cfg.given[key] = where;
  });
  cfg.gen_origins.resize(cfg.gen_overrides.size(), where);  // a gen: list's entries came from here
  return r;
}

Result<bool> applyOverride(TrainConfig& cfg, const std::string& o, bool resume) {
  const auto eq = o.find('=');
  if (eq == std::string::npos || eq == 0) return makeError("override '" + clipped(o) + "': expected key=value");
  const std::string key = o.substr(0, eq), value = o.substr(eq + 1);
  // A resumed run may run longer and on another machine (threads, workers, device, dist_timeout), and a finished
  // one may be recalibrated on more images (calib_images); anything else would change what the checkpoint was
  // trained for.
  static const std::set<std::string> kResumeKeys = {"epochs", "time", "threads", "workers", "device", "memory_format", "flat_params", "dist_timeout", "dist_bucket_mb", "calib_images"};
  if (resume && !kResumeKeys.count(key))
    return makeError("--resume: only epochs=, time=, threads=, workers=, device=, memory_format=, flat_params=, dist_timeout=, dist_bucket_mb= and calib_images= may change (got '" +
                     o + "')");
  if (key.rfind("gen.", 0) == 0) {
    cfg.gen_overrides.push_back(key.substr(4) + "=" + value);
    cfg.gen_origins.resize(cfg.gen_overrides.size(), "command line (" + key + ")");
    return true;
  }
  if (key == "gen") return makeError("override '" + clipped(o) + "': set generator keys one by one, as gen.KEY=value");
  auto table = fields(cfg);
  if (auto r = config::applyOverride(table, o, "override '" + clipped(o) + "'", "configs/train.yaml"); !r) return r;
  if (!resume) cfg.given[key] = "the command line";
  return true;
}

Result<bool> check(const TrainConfig& c) {
  auto bad = [](const std::string& why) -> Result<bool> { return makeError("train config: " + why); };
  if (c.imgsz < 64 || c.imgsz % kMaxStride != 0) return bad("imgsz must be a multiple of 32, at least 64 (got " + std::to_string(c.imgsz) + ")");
  if (c.batch < 1) return bad("batch must be at least 1");
  if (c.epochs < 1) return bad("epochs must be at least 1");
  if (c.epoch_images < 1) return bad("epoch_images must be at least 1");
  if (c.val_images < 0) return bad("val_images must be >= 0");
  if (c.calib_images < 0) return bad("calib_images must be >= 0");
  if (c.train_images < 0) return bad("train_images must be >= 0");
  if (!parseRotFrame(c.rot_frame).ok()) return bad(parseRotFrame(c.rot_frame).error());
  if (!parseDepthNorm(c.depth_norm).ok()) return bad(parseDepthNorm(c.depth_norm).error());
  if (c.f_ref < 0) return bad("f_ref must be >= 0");
  if (c.val_set != "heldout" && c.val_set != "train") return bad("val_set must be heldout or train");
  if (c.val_set == "train" && c.train_images < 1) return bad("val_set=train needs a fixed set (train_images > 0)");
  if (c.val_set == "train" && !c.val_data.empty()) return bad("val_set=train and val_data exclude each other");
  if (!c.val_list.empty() && c.val_data.empty()) return bad("val_list needs val_data=bop:DIR");
  if (c.device != "auto" && c.device != "cpu" && c.device != "cuda" && c.device.rfind("cuda:", 0) != 0)
    return bad("device must be auto, cpu, cuda or cuda:N (got " + c.device + ")");
  if (c.memory_format != "auto" && c.memory_format != "contiguous" && c.memory_format != "channels-last")
    return bad("memory_format must be auto, contiguous or channels-last (got " + c.memory_format + ")");
  if (c.data.empty()) return bad("data needs at least one source");
  int streams = 0;
  for (const auto& s : c.data) streams += s.kind == "stream";
  if (streams > 1) return bad("data lists the stream more than once");
  if (c.train_images > 0 && streams == 0) return bad("train_images applies to the stream, which data does not list");
  if (c.stream_reuse < 1 || c.stream_reuse > kMaxStreamReuse)
    return bad("stream_reuse must be in 1.." + std::to_string(kMaxStreamReuse) + " (got " + std::to_string(c.stream_reuse) + ")");
  if (c.stream_reuse > 1 && streams == 0) return bad("stream_reuse applies to the stream, which data does not list");
  if (c.stream_reuse > 1 && c.train_images > 0) return bad("stream_reuse and train_images exclude each other (a fixed set is reused already)");
  if (!(c.lr0 > 0)) return bad("lr0 must be > 0");
  for (const auto& [k, v] : std::vector<std::pair<const char*, double>>{{"box", c.box}, {"cls", c.cls}, {"dfl", c.dfl}, {"rot", c.rot}, {"rot_raw", c.rot_raw}, {"depth", c.depth},
                                                                       {"kp", c.kp}, {"kobj", c.kobj}, {"lrf", c.lrf}, {"momentum", c.momentum},
                                                                       {"weight_decay", c.weight_decay}, {"warmup_epochs", c.warmup_epochs},
                                                                       {"grad_clip", c.grad_clip}, {"time", c.time}, {"conf", c.conf}})
    if (v < 0) return bad(std::string(k) + " must be >= 0");
  if (!(c.bg_replace >= 0 && c.bg_replace <= 1)) return bad("bg_replace must be in [0, 1]");
  if (!(c.calib_visib >= 0 && c.calib_visib <= 1)) return bad("calib_visib must be in [0, 1]");
  if (!(c.dist_timeout >= 1 && c.dist_timeout <= 86400)) return bad("dist_timeout must be in 1..86400 seconds");
  if (!(c.dist_bucket_mb >= 0 && c.dist_bucket_mb <= 1024)) return bad("dist_bucket_mb must be in 0..1024 MiB (0 = one all-reduce after backward)");
  if (c.rot_ch < -1 || c.rot_ch > 1024) return bad("rot_ch must be in -1..1024 (-1 = the model YAML's, 0 = automatic)");
  if (c.depth_ch < -1 || c.depth_ch > 1024) return bad("depth_ch must be in -1..1024 (-1 = the model YAML's, 0 = automatic)");
  if (c.d_min != 0 || c.d_max != 0)
    if (!(c.d_min >= 0 && c.d_max > c.d_min)) return bad("need 0 <= d_min < d_max (or both 0: from the sources)");
  for (int id : c.objects)
    if (id <= 0) return bad("objects: BOP obj_ids are positive");
  return true;
}

}  // namespace

std::string DataSourceSpec::text() const {
  std::ostringstream os;
  os << (kind == "stream" ? "stream" : "bop:" + path);
  if (weight > 0) os << "@" << weight;
  return os.str();
}

Result<std::vector<DataSourceSpec>> parseDataSources(const std::string& text) {
  try {
    return dataList(YAML::Node(text));
  } catch (const BadValue& e) {
    return makeError(std::string("data: ") + e.what());
  }
}

bool TrainConfig::usesStream() const {
  for (const auto& s : data)
    if (s.kind == "stream") return true;
  return false;
}

std::string TrainConfig::yaml() const {
  TrainConfig copy = *this;
  return config::emitYaml(fields(copy));
}

Result<TrainConfig> loadTrainConfig(const std::vector<std::string>& files, const std::vector<std::string>& overrides) {
  TrainConfig cfg;
  cfg.data.clear();
  if (auto r = mergeYaml(cfg, kTrainYaml, "configs/train.yaml", /*record=*/false); !r) return Error{r.error()};
  for (const auto& file : files) {
    std::ifstream in(file);
    if (!in) return makeError(file, "cannot open train config");
    std::stringstream ss;
    ss << in.rdbuf();
    if (auto r = mergeYaml(cfg, ss.str(), file, /*record=*/true); !r) return Error{r.error()};
  }
  for (const auto& o : overrides)
    if (auto r = applyOverride(cfg, o, false); !r) return Error{r.error()};
  if (auto r = check(cfg); !r) return Error{r.error()};
  return cfg;
}

Result<TrainConfig> trainConfigFromArgs(const std::string& args_yaml, const std::string& where, const std::vector<std::string>& overrides) {
  TrainConfig cfg;
  cfg.data.clear();
  if (auto r = mergeYaml(cfg, kTrainYaml, "configs/train.yaml", /*record=*/false); !r) return Error{r.error()};
  cfg.gen_overrides.clear();
  cfg.gen_origins.clear();
  cfg.rect = false;  // args from before the rect letterbox have no key: those runs trained square (new args carry it)
  if (auto r = mergeYaml(cfg, args_yaml, where, /*record=*/false); !r) return Error{r.error()};
  for (const auto& o : overrides)
    if (auto r = applyOverride(cfg, o, true); !r) return Error{r.error()};
  if (auto r = check(cfg); !r) return Error{r.error()};
  return cfg;
}

}  // namespace yk6d::trainer
