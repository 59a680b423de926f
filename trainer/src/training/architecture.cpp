// A run's network and fine-tuning's adoption of a checkpoint's architecture (architecture.hpp).
#include "yk6d/trainer/training/architecture.hpp"

#include <sstream>

namespace yk6d::trainer {

// ------------------------------------------------------------------------------------------------ fine-tuning's network

Result<ModelSpec> runModelSpec(const TrainConfig& cfg, int nc, const CheckpointMeta* from) {
  auto base = from ? parseModelSpec(from->model_yaml, from->model_name, from->scale, nc, cfg.kpt ? 1 : 0)
                   : loadModelSpec(cfg.model, nc, "", cfg.kpt ? 1 : 0);
  if (!base) return base;
  ModelSpec spec = std::move(base).take();
  for (const auto& [key, width] : {std::pair<std::string, int>{"rot_ch", cfg.rot_ch}, {"depth_ch", cfg.depth_ch}}) {
    if (width < 0) continue;  // -1: the model YAML's
    auto w = withHeadWidth(spec, key, width);
    if (!w) return w;
    spec = std::move(w).take();
  }
  return spec;
}

namespace {

// Every parameter's name and shape: two networks that agree here are the same network.
std::vector<std::pair<std::string, std::vector<std::int64_t>>> parameterShapes(const Yk6dNet& net) {
  std::vector<std::pair<std::string, std::vector<std::int64_t>>> out;
  for (const auto& p : net->named_parameters()) out.emplace_back(p.key(), p.value().sizes().vec());
  return out;
}

std::string joined(const std::vector<std::string>& v, const std::string& sep) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : sep) + x;
  return s;
}

std::string yesNo(bool b) { return b ? "true" : "false"; }
std::string number(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

}  // namespace

std::string CheckpointArchitecture::summary() const {
  std::string line = "train: weights=" + cfg.weights + ": the checkpoint's network and coding (" + joined(adopted, ", ") + ")";
  if (!kept.empty()) line += "; kept from this run (weights_strict=false): " + joined(kept, ", ");
  return line;
}

Result<CheckpointArchitecture> adoptCheckpointArchitecture(const TrainConfig& cfg, const CheckpointMeta& ckpt, const std::string& path) {
  CheckpointArchitecture out;
  out.cfg = cfg;
  TrainConfig& c = out.cfg;
  ModelSpec ck;
  try {
    ck = specOf(ckpt);
  } catch (const Failure& f) {
    return makeError(path, f.what());
  }
  Yk6dNet ck_net{nullptr};
  try {
    ck_net = Yk6dNet(ck);
  } catch (const std::exception& e) {
    return makeError(path, e.what());
  }
  const int ck_rot = ck_net->headWidth("rot"), ck_depth = ck_net->headWidth("depth");
  std::vector<std::string> contradictions;
  // One key: `same` says whether the given value is W's; `take` writes W's value into the config.
  auto key = [&](const std::string& k, bool same, const std::string& ck_value, const std::string& here_value, const std::function<void()>& take) {
    if (!cfg.isGiven(k) || same) {
      take();
      out.adopted.push_back(k + " " + ck_value);
      return;
    }
    contradictions.push_back(k + ": " + ck_value + " in the checkpoint, " + here_value + " here (" + cfg.given.at(k) + ")");
    out.kept.push_back(k + " " + here_value + " (checkpoint: " + ck_value + ")");
  };

  // The scale and model YAML: the given model, with W's head widths and keypoint head, must build W's network.
  bool same_model = true;
  std::string here_model = cfg.model;
  if (cfg.isGiven("model")) {
    TrainConfig probe = cfg;
    probe.kpt = ckpt.keypoints;
    probe.rot_ch = ck_rot;
    probe.depth_ch = ck_depth;
    auto here = runModelSpec(probe, ckpt.nc);
    if (!here) return Error{here.error()};
    same_model = parameterShapes(Yk6dNet(here.value())) == parameterShapes(ck_net);
    here_model = here.value().name + " (scale " + here.value().scale + ")";
  }
  const std::string ck_model = ck.name + " (scale " + ck.scale + ")";
  key("model", same_model, ck_model, here_model, [&] { c.model = ck.name; });
  out.model_from_checkpoint = !cfg.isGiven("model") || same_model || cfg.weights_strict;

  // Head widths as built: -1 (the YAML's) and 0 (automatic) resolve on the network the run would build.
  auto width = [&](int value, const std::string& branch) {
    if (value < 0) return branch == "rot" ? ck_rot : ck_depth;
    TrainConfig probe = cfg;
    probe.kpt = ckpt.keypoints;
    (branch == "rot" ? probe.rot_ch : probe.depth_ch) = value;
    auto s = out.model_from_checkpoint ? runModelSpec(probe, ckpt.nc, &ckpt) : runModelSpec(probe, ckpt.nc);
    if (!s) throw Failure(s.error());
    return Yk6dNet(s.value())->headWidth(branch);
  };
  int here_rot = ck_rot, here_depth = ck_depth;
  try {
    here_rot = width(cfg.rot_ch, "rot");
    here_depth = width(cfg.depth_ch, "depth");
  } catch (const Failure& f) {
    return makeError(f.what());
  }
  key("rot_ch", here_rot == ck_rot, std::to_string(ck_rot), std::to_string(here_rot), [&] { c.rot_ch = ck_rot; });
  key("depth_ch", here_depth == ck_depth, std::to_string(ck_depth), std::to_string(here_depth), [&] { c.depth_ch = ck_depth; });
  key("kpt", cfg.kpt == ckpt.keypoints, yesNo(ckpt.keypoints), yesNo(cfg.kpt), [&] { c.kpt = ckpt.keypoints; });
  const std::string ck_frame = toString(ckpt.coding.rot_frame), ck_norm = toString(ckpt.coding.depth_norm);
  key("rot_frame", cfg.rot_frame == ck_frame, ck_frame, cfg.rot_frame, [&] { c.rot_frame = ck_frame; });
  key("depth_norm", cfg.depth_norm == ck_norm, ck_norm, cfg.depth_norm, [&] { c.depth_norm = ck_norm; });
  // f_ref: only focal normalisation reads it, and 0 (automatic) asks for nothing in particular.
  const bool focal = c.depth_norm == "focal";
  const bool same_f = !focal || cfg.f_ref == 0 || std::abs(cfg.f_ref - ckpt.coding.f_ref) <= 1e-9 * std::max(1.0, ckpt.coding.f_ref);
  key("f_ref", same_f, number(ckpt.coding.f_ref), number(cfg.f_ref), [&] { c.f_ref = ckpt.coding.f_ref; });
  key("rect", cfg.rect == ckpt.rect, yesNo(ckpt.rect), yesNo(cfg.rect), [&] { c.rect = ckpt.rect; });

  if (!contradictions.empty() && cfg.weights_strict)
    return makeError(path, joined(contradictions, "; ") + " (drop the key to take the checkpoint's, or weights_strict=false to keep it and re-initialise what no longer fits)");
  return out;
}

}  // namespace yk6d::trainer
