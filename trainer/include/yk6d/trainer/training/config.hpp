// The training configuration: every key of configs/train.yaml as a typed field. One field table
// (config.cpp) drives parsing, key=value overrides, checks and args.yaml, so they never disagree.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"

namespace yk6d::trainer {

// Enumerated keys, parsed once when the config is read (configs/train.yaml names each value).
enum class Optimizer { AdamW, SGD };
enum class DepthLoss { SmoothL1, Bce };      // smooth_l1 | bce
enum class SymTargets { Canonical, Raw };    // canonical | raw
enum class KpMask { Inside, Visible };       // inside | visible
enum class ClsLoss { Bce, Qfl };             // bce | qfl
enum class ClsTarget { Iou, One };           // iou | one

// One entry of `data`: "stream" or "bop:SPLIT_DIR", with an optional "@WEIGHT".
struct DataSourceSpec {
  std::string kind = "stream";   // stream | bop
  std::string path;              // bop: the split folder (DATASET/SPLIT); the dataset root is its parent
  double weight = 0;             // share of the draws; 0 = an equal share of what the weighted sources leave
  std::vector<int> objects;      // bop: obj_ids whose images are read; empty = the config's `objects` (or all)
  std::string images;            // bop: file of "scene_id im_id" lines; "" = the config's `images` (or all)
  std::string text() const;      // "bop:DIR@0.5"
};

// Parses "bop:/d/lm/train_pbr@0.5,bop:/d/lm/test@0.3,stream@0.2" (the command-line form).
Result<std::vector<DataSourceSpec>> parseDataSources(const std::string& text);

constexpr int kMaxStreamReuse = 64;  // stream_reuse's bound: a reuse pass's shuffle is keyed by block x 64 + pass

struct TrainConfig {
  // --- data and model
  std::string model = "yk6d11n";
  std::vector<DataSourceSpec> data{DataSourceSpec{}};
  std::string generate;
  std::vector<int> objects;             // classes (obj_ids); empty = every object of the sources
  std::map<int, std::string> names;     // obj_id -> display name
  std::vector<int> symmetric;           // obj_ids that must have symmetries in models_info.json (a check)
  std::string images;                   // image list for the BOP sources that have none of their own
  double bg_replace = 0;
  bool bop_negatives = false;  // BOP sources: also train on their images that show none of the learnt objects
  double d_min = 0, d_max = 0;          // metres; 0 = from the sources
  std::string rot_frame = "camera";     // camera | ray (PoseCoding)
  std::string depth_norm = "none";      // none | focal
  double f_ref = 0;                     // pixels; 0 = the first source's focal at imgsz
  bool planar_twin = false;             // flat objects: the rotation loss takes the nearer planar twin (PoseCoding)
  int train_images = 0;
  int stream_reuse = 1;                 // stream: uses per render, each freshly augmented (SampleMix), 1..kMaxStreamReuse
  int val_images = 64;
  std::string val_set = "heldout";
  std::string val_data;                 // "" = stream images; bop:DIR = a BOP split
  std::string val_list;
  int imgsz = 640;
  double visib_min = 0.1;
  double calib_visib = 0.5;  // score calibration: the true detections to keep are of instances at least this visible
  int calib_images = 1000;   // stream: best.pt's threshold from this many held-out images with one target each; 0 = validation's
  bool kpt = true;
  int rot_ch = -1;  // rotation branch's hidden channels; -1 = the model YAML's
  int depth_ch = -1;  // depth (sigma) branch's hidden channels; -1 = the model YAML's
  std::string weights;
  bool weights_strict = true;
  bool weights_classes = true;  // false: every class row starts afresh (a start trained on other objects)
  // --- schedule
  int epochs = 30, epoch_images = 2000, batch = 16;
  double time = 0;
  Optimizer optimizer = Optimizer::AdamW;
  double lr0 = 0.002, lrf = 0.01;
  bool cos_lr = true;
  double momentum = 0.937, weight_decay = 0.0005, warmup_epochs = 1.0, grad_clip = 10.0;
  bool ema = true;
  bool flat_params = true;  // parameters, gradients, moments and the EMA in flat buffers (flat.hpp); false: torch::optim per tensor
  double ema_decay = 0.9999, ema_tau = 2000;
  int seed = 0;
  // --- loss
  double box = 7.5, cls = 0.5, dfl = 1.5, rot = 1.0, rot_raw = 0.0, depth = 5.0, kp = 1.0, kobj = 1.0;
  DepthLoss depth_loss = DepthLoss::SmoothL1;  // smooth_l1 (the paper's, on sigma) or bce (on sigma's logit)
  bool sym_min = true;
  SymTargets sym_targets = SymTargets::Canonical;
  bool sym_hints = false;
  KpMask kp_mask = KpMask::Inside;
  int topk = 10;
  bool rect = true;  // letterbox to multiples of 32, not to imgsz x imgsz (BatchOptions::rect)
  ClsLoss cls_loss = ClsLoss::Bce;       // bce (Ultralytics) or qfl: the quality focal loss, |target - score|^2 x BCE (LossOptions::qfl_beta)
  ClsTarget cls_target = ClsTarget::Iou;  // iou (Ultralytics) or one: the best anchor's class target (AssignerOptions)
  double tal_alpha = 0.5, tal_beta = 6.0;
  // --- validation and prediction
  double conf = 0.25, iou = 0.7;
  int max_det = 100, overlays = 8;
  // --- run
  std::string project = "runs/train", name = "exp";
  bool exist_ok = false;
  std::string device = "auto";
  std::string memory_format = "auto";  // auto (channels-last on the CPU, contiguous on a GPU), contiguous or channels-last
  int threads = 0, workers = 1;
  double dist_timeout = 600;   // seconds: data-parallel rendezvous and every collective (a silent rank ends the run)
  double dist_bucket_mb = 0;   // MiB per gradient all-reduce bucket, started while backward runs (0: one all-reduce after it)
  bool freeze_bn = false;      // BatchNorm on running statistics while training
  // generator keys (gen.KEY=value, without "gen.")
  std::vector<std::string> gen_overrides;
  std::vector<std::string> gen_origins;  // where each gen override was written (a file, "the command line"); not in args.yaml
  // Keys the user set (a --config file or key=value), each with where it was set: fine-tuning takes the
  // checkpoint's architecture for the keys not here (architecture.hpp). Not written to args.yaml.
  std::map<std::string, std::string> given;

  bool isGiven(const std::string& key) const { return given.count(key) > 0; }

  bool usesStream() const;
  std::string yaml() const;  // args.yaml: loadTrainConfig reads it back to the same config
};

// Defaults (the bundled configs/train.yaml), then each file in order, then key=value overrides; then checks.
Result<TrainConfig> loadTrainConfig(const std::vector<std::string>& files, const std::vector<std::string>& overrides);
inline Result<TrainConfig> loadTrainConfig(const std::string& file, const std::vector<std::string>& overrides) {
  return loadTrainConfig(file.empty() ? std::vector<std::string>{} : std::vector<std::string>{file}, overrides);
}
// A run's args.yaml (from a checkpoint) with overrides of keys that do not change the run (epochs, time).
Result<TrainConfig> trainConfigFromArgs(const std::string& args_yaml, const std::string& where,
                                        const std::vector<std::string>& overrides);

}  // namespace yk6d::trainer
