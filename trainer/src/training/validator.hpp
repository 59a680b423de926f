// Validation during training: the network on a fixed set of labelled images (held-out stream images, the
// fixed training set, or a BOP split), scored by scorePoses, the same function `yk6d eval` uses.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "yk6d/generator/bop_source.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/trainer/network/data.hpp"
#include "yk6d/trainer/network/decode.hpp"
#include "yk6d/eval/evaluate.hpp"
#include "yk6d/trainer/network/model.hpp"

namespace yk6d::trainer {

// The images validation scores: kept in memory, read from a BOP split each time, or rendered each time
// (images 0..count-1 of `gen`: a set too large to keep).
struct ValData {
  std::vector<generator::Sample> samples;
  std::shared_ptr<const generator::BopSource> bop;
  std::shared_ptr<generator::Generator> gen;
  std::int64_t gen_count = 0;
  std::string name;  // for the log: "64 held-out stream images", "bop:DIR (120 images)"
  size_t size() const { return bop ? bop->size() : gen ? static_cast<size_t>(gen_count) : samples.size(); }
};

struct ValOptions {
  int imgsz = 640;
  bool rect = true;           // as BatchOptions::rect
  double visib_min = 0.1;     // GT instances less visible than this are not scored
  double calib_visib = 0.5;   // score calibration keeps 99% of the detections of instances at least this visible
  DecodeOptions decode;       // conf 0: the best-scoring detection is scored, however unsure
  int overlays = 8;           // images in val_pred.jpg
  double overlay_conf = 0.25; // other detections drawn from this score
};

// GT instances of the learnt objects that are visible enough, as scorePoses takes them.
std::vector<eval::GtPose> groundTruth(const generator::Sample& s, const ObjectTable& objects, double visib_min);
// Detections as scorePoses takes them.
std::vector<eval::PoseEstimate> estimates(const generator::Sample& s, const std::vector<Detection>& dets);

class Validator {
 public:
  Validator(ValData data, ObjectTable objects, std::map<int, eval::ScoringModel> models, ValOptions opts);
  bool empty() const { return data_.size() == 0; }
  const ValData& data() const { return data_; }
  // Runs `net` (eval mode inside, train mode after) and scores it; writes the overlay mosaic to `mosaic_path`.
  Result<eval::EvalReport> run(Yk6dNet& net, const torch::Device& device, const std::string& mosaic_path);

 private:
  ValData data_;
  ObjectTable objects_;
  std::map<int, eval::ScoringModel> models_;
  ValOptions opts_;
};

// Fitness for best.pt: ADD(-S) first, then 2D projection, then the rotation median.
double fitness(const eval::EvalReport& r);

}  // namespace yk6d::trainer
