// Checkpoints: metadata (YAML) + model / EMA / optimiser tensors in one LibTorch archive, written atomically.
#include "yk6d/trainer/weights/checkpoint.hpp"
#include "yk6d/core/atomic_file.hpp"
#include "yk6d_version.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <filesystem>
#include <map>
#include <regex>
#include <sstream>

namespace fs = std::filesystem;

namespace yk6d::trainer {

// ------------------------------------------------------------------------------------------------ checkpoints

void describeNetwork(CheckpointMeta& m, const ModelSpec& spec) {
  m.model_name = spec.name;
  m.model_yaml = spec.yaml_text;
  m.scale = spec.scale;
  m.nc = spec.nc;
  m.keypoints = spec.keypoints;
}

ModelSpec specOf(const CheckpointMeta& m) {
  auto spec = parseModelSpec(m.model_yaml, m.model_name, m.scale, m.nc, m.keypoints ? 1 : 0);
  if (!spec) throw Failure(spec.error());
  return std::move(spec).take();
}

std::string checkpointMetaYaml(const CheckpointMeta& m) {
  YAML::Emitter e;
  e << YAML::BeginMap;
  e << YAML::Key << "format" << YAML::Value << kCheckpointFormat;
  e << YAML::Key << "yk6d_version" << YAML::Value << kYk6dVersion;
  e << YAML::Key << "model_name" << YAML::Value << m.model_name;
  e << YAML::Key << "scale" << YAML::Value << m.scale;
  e << YAML::Key << "model_yaml" << YAML::Value << YAML::Literal << m.model_yaml;
  e << YAML::Key << "nc" << YAML::Value << m.nc;
  e << YAML::Key << "keypoints" << YAML::Value << m.keypoints;
  e << YAML::Key << "d_min" << YAML::Value << m.coding.depth.d_min;
  e << YAML::Key << "d_max" << YAML::Value << m.coding.depth.d_max;
  e << YAML::Key << "rot_frame" << YAML::Value << toString(m.coding.rot_frame);
  e << YAML::Key << "depth_norm" << YAML::Value << toString(m.coding.depth_norm);
  e << YAML::Key << "f_ref" << YAML::Value << m.coding.f_ref;
  e << YAML::Key << "planar_twin" << YAML::Value << m.coding.planar_twin;
  e << YAML::Key << "imgsz" << YAML::Value << m.imgsz;
  e << YAML::Key << "rect" << YAML::Value << m.rect;
  e << YAML::Key << "epoch" << YAML::Value << m.epoch;
  e << YAML::Key << "iteration" << YAML::Value << m.iteration;
  e << YAML::Key << "global_batch" << YAML::Value << m.global_batch;
  e << YAML::Key << "ema_updates" << YAML::Value << m.ema_updates;
  e << YAML::Key << "best_fitness" << YAML::Value << m.best_fitness;
  e << YAML::Key << "score_threshold" << YAML::Value << m.score_threshold;
  e << YAML::Key << "score_calibration" << YAML::Value << m.score_calibration;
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
    std::vector<double> support;
    for (const auto& p : o.support) support.insert(support.end(), {p.x(), p.y(), p.z()});
    e << YAML::Key << "support" << YAML::Value << YAML::Flow << support;
    e << YAML::EndMap;
  }
  e << YAML::EndSeq << YAML::EndMap;
  return e.c_str();
}

Result<CheckpointMeta> parseCheckpointMeta(const std::string& text, const std::string& path) {
  CheckpointMeta m;
  try {
    const YAML::Node n = YAML::Load(text);
    if (!n.IsMap()) return makeError(path, "not a yk6d checkpoint (metadata is not a map)");
    // The version first: a newer layout may lack what the rest of this function reads.
    m.format = n["format"] ? n["format"].as<int>() : 1;  // checkpoints before the field: format 1
    m.yk6d_version = n["yk6d_version"] ? n["yk6d_version"].as<std::string>() : "";
    if (m.format > kCheckpointFormat || m.format < 1)
      return makeError(path, "written by yk6d " + (m.yk6d_version.empty() ? std::string("(unknown version)") : m.yk6d_version) +
                                 " in checkpoint format " + std::to_string(m.format) + "; this yk6d (" + kYk6dVersion +
                                 ") reads format " + std::to_string(kCheckpointFormat) + ": use a matching yk6d, or export to ONNX with it");
    m.model_name = n["model_name"].as<std::string>();
    m.scale = n["scale"].as<std::string>();
    m.model_yaml = n["model_yaml"].as<std::string>();
    m.nc = n["nc"].as<int>();
    m.keypoints = n["keypoints"].as<bool>();
    m.coding.depth.d_min = n["d_min"].as<double>();
    m.coding.depth.d_max = n["d_max"].as<double>();
    // Checkpoints from before rot_frame / depth_norm were the paper's coding.
    auto frame = parseRotFrame(n["rot_frame"] ? n["rot_frame"].as<std::string>() : "camera");
    auto norm = parseDepthNorm(n["depth_norm"] ? n["depth_norm"].as<std::string>() : "none");
    if (!frame.ok()) return makeError(path, frame.error());
    if (!norm.ok()) return makeError(path, norm.error());
    m.coding.rot_frame = frame.value();
    m.coding.depth_norm = norm.value();
    m.coding.f_ref = n["f_ref"] ? n["f_ref"].as<double>() : 0.0;
    m.coding.planar_twin = n["planar_twin"] ? n["planar_twin"].as<bool>() : false;  // older checkpoints: one rotation
    if (m.coding.depth_norm == DepthNorm::Focal && !(m.coding.f_ref > 0)) return makeError(path, "depth_norm focal needs f_ref > 0");
    m.imgsz = n["imgsz"].as<int>();
    m.rect = n["rect"] ? n["rect"].as<bool>() : false;  // checkpoints before the rect letterbox trained square
    m.epoch = n["epoch"].as<int>();
    m.iteration = n["iteration"].as<std::int64_t>();
    m.global_batch = n["global_batch"] ? n["global_batch"].as<int>() : 0;  // older checkpoints: train_args' batch
    m.ema_updates = n["ema_updates"].as<std::int64_t>();
    m.best_fitness = n["best_fitness"].as<double>();
    m.score_threshold = n["score_threshold"] ? n["score_threshold"].as<double>() : -1.0;  // older checkpoints: unknown
    m.score_calibration = n["score_calibration"] ? n["score_calibration"].as<std::string>() : "";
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
      // Checkpoints before the box depth have no support points: decoding then uses the 3D box's corners.
      const auto sp = o["support"] ? o["support"].as<std::vector<double>>() : std::vector<double>{};
      if (sp.size() % 3) return makeError(path, "checkpoint object support points must be x y z triples");
      for (size_t k = 0; k < sp.size(); k += 3) info.support.emplace_back(sp[k], sp[k + 1], sp[k + 2]);
      m.objects.objects.push_back(info);
    }
  } catch (const YAML::Exception& e) {
    return makeError(path, std::string("not a yk6d checkpoint (meta: ") + e.what() + ")");
  }
  if (static_cast<int>(m.objects.objects.size()) != m.nc) return makeError(path, "checkpoint lists a different number of objects than nc");
  return m;
}

namespace {

// A tensor with a storage of its own: flat_params' views would otherwise write their whole flat buffer.
torch::Tensor owned(torch::Tensor t) {
  if (t.storage_offset() != 0 || t.storage().nbytes() != static_cast<size_t>(t.numel()) * t.element_size()) t = t.clone();
  return t;
}

void writeState(torch::serialize::OutputArchive& ar, const std::string& prefix, Yk6dNet& net) {
  // CPU copies: a checkpoint written on a GPU loads anywhere.
  // Contiguous whatever the training layout: the same weights make the same file.
  for (const auto& p : net->named_parameters()) ar.write(prefix + p.key(), owned(p.value().detach().cpu().contiguous()));
  for (const auto& b : net->named_buffers()) ar.write(prefix + b.key(), owned(b.value().cpu()), /*is_buffer=*/true);
}

}  // namespace

Result<bool> saveCheckpoint(const std::string& path, const CheckpointMeta& meta, Yk6dNet& model, Yk6dNet* ema,
                            torch::optim::Optimizer* optimizer) {
  // Serialised in memory, then written by writeFileAtomic, which checks every write. LibTorch's own file writer
  // throws from its destructor when the disk fills (a failed write of the zip's end record), which ends the
  // process with std::terminate instead of this error.
  std::string bytes;
  try {
    torch::serialize::OutputArchive ar;
    ar.write("yk6d_meta", c10::IValue(checkpointMetaYaml(meta)));
    writeState(ar, "model/", model);
    if (ema) writeState(ar, "ema/", *ema);
    if (optimizer) {
      torch::serialize::OutputArchive oa;
      optimizer->save(oa);
      ar.write("optimizer", oa);
    }
    ar.save_to([&bytes](const void* data, size_t size) -> size_t {
      bytes.append(static_cast<const char*>(data), size);
      return size;
    });
  } catch (const c10::Error& e) {
    return makeError(path, std::string("cannot write checkpoint: ") + e.what_without_backtrace());
  }
  return writeFileAtomic(path, bytes.data(), bytes.size());  // its error names the file and errno's text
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
  return parseCheckpointMeta(v.toStringRef(), path);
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

void LoadedNet::setMemoryFormat(torch::MemoryFormat format, bool fold) {
  if (!net) return;
  net->setMemoryFormat(format);
  if (fold) net->fuse();  // eval, BatchNorm folded into the convolutions; the folded weights keep the format
}

bool hasOptimizerState(const std::string& path) {
  auto ar = openArchive(path);
  torch::serialize::InputArchive oa;
  return ar && ar.value().try_read("optimizer", oa);
}

Result<WeightTransfer> loadWeightsForFineTuning(const std::string& path, Yk6dNet& net, const ObjectTable& objects, bool strict, bool keep_classes) {
  auto meta_r = readCheckpointMeta(path);
  if (!meta_r) return Error{meta_r.error()};
  const CheckpointMeta meta = std::move(meta_r).take();
  auto ar = openArchive(path);
  if (!ar) return Error{ar.error()};
  auto ids = [](const ObjectTable& t) {
    std::vector<int> v;
    for (const auto& o : t.objects) v.push_back(o.obj_id);
    return v;
  };
  const std::vector<int> old_ids = ids(meta.objects), new_ids = ids(objects);
  auto list = [](std::vector<int> v) {
    std::string s;
    for (size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + std::to_string(v[i]);
    return "[" + s + "]";
  };
  std::vector<int> a = old_ids, b = new_ids;
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  if (strict && keep_classes && a != b)
    return makeError(path, "trained for objects " + list(old_ids) + ", this run has " + list(new_ids) +
                               " (weights_strict=false keeps the matching class rows and re-initialises the others)");
  // Class tensors: the last layer of each cls branch ("...cls<level>.<last>.conv.weight|bias").
  const std::regex cls_re(R"((^|\.)cls(\d+)\.(\d+)\.)");
  std::map<std::string, int> last_of_branch;
  for (const auto& p : net->named_parameters()) {
    std::smatch m;
    if (std::regex_search(p.key(), m, cls_re)) last_of_branch[m[2]] = std::max(last_of_branch[m[2]], std::stoi(m[3]));
  }
  auto isClassTensor = [&](const std::string& name) {
    std::smatch m;
    return std::regex_search(name, m, cls_re) && std::stoi(m[3]) == last_of_branch[m[2]];
  };
  std::vector<int> row_of(new_ids.size(), -1);  // new class -> old class
  if (keep_classes)
    for (size_t c = 0; c < new_ids.size(); ++c)
      for (size_t k = 0; k < old_ids.size(); ++k)
        if (old_ids[k] == new_ids[c]) row_of[c] = static_cast<int>(k);
  WeightTransfer wt;
  torch::NoGradGuard ng;
  auto load = [&](const std::string& name, torch::Tensor& dst, bool buffer) -> Result<bool> {
    torch::Tensor src;
    if (!ar.value().try_read("model/" + name, src, buffer)) {
      if (strict) return makeError(path, "weights from another network (" + meta.model_name + "): no tensor for '" + name + "' (weights_strict=false re-initialises it)");
      ++wt.reinitialised;
      wt.notes.push_back(name + " (not in the checkpoint)");
      return true;
    }
    if (!buffer && isClassTensor(name) && src.dim() >= 1 && src.size(0) == static_cast<std::int64_t>(old_ids.size()) &&
        dst.size(0) == static_cast<std::int64_t>(new_ids.size()) && src.sizes().slice(1) == dst.sizes().slice(1)) {
      // Rows without a match (all of them without keep_classes) keep their fresh initialisation.
      for (size_t c = 0; c < new_ids.size(); ++c)
        if (row_of[c] >= 0) dst[static_cast<std::int64_t>(c)].copy_(src[row_of[c]]);
      ++wt.reordered;
      return true;
    }
    // The class branch's hidden width follows the class count (min(nc, 100), as YOLO11's): without class
    // matching it starts afresh with the class rows.
    if (!keep_classes && std::regex_search(name, cls_re) && src.sizes() != dst.sizes()) {
      ++wt.reinitialised;
      wt.notes.push_back(name + " (class branch, weights_classes=false)");
      return true;
    }
    if (src.sizes() != dst.sizes()) {
      std::ostringstream os;
      // The key behind the tensor, as the head names its branches (Pose6DHead): what the user would change.
      static const std::regex branch_re(R"((^|\.)(box|cls|rot|depth|kp)\d+\.)");
      std::smatch bm;
      const std::string branch = std::regex_search(name, bm, branch_re) ? bm[2].str() : "";
      const std::string key = branch == "rot" ? "rot_ch" : branch == "depth" ? "depth_ch" : branch == "kp" ? "kpt" : branch == "cls" ? "objects" : "model";
      os << "weights from another network (" << meta.model_name << " scale " << meta.scale << "): " << key << " differs: '" << name << "' has shape "
         << src.sizes() << ", this run's network " << dst.sizes() << " (weights_strict=false re-initialises it)";
      if (strict) return makeError(path, os.str());
      ++wt.reinitialised;
      wt.notes.push_back(name + " (shape)");
      return true;
    }
    dst.copy_(src);
    ++wt.copied;
    return true;
  };
  for (auto& p : net->named_parameters())
    if (auto r = load(p.key(), p.value(), false); !r) return Error{r.error()};
  for (auto& bf : net->named_buffers())
    if (auto r = load(bf.key(), bf.value(), true); !r) return Error{r.error()};
  for (size_t c = 0; c < new_ids.size(); ++c)
    if (row_of[c] < 0)
      wt.notes.push_back("class rows of object " + std::to_string(new_ids[c]) + (keep_classes ? " (not in the checkpoint)" : " (weights_classes=false)"));
  return wt;
}

}  // namespace yk6d::trainer
