// Training images from a weighted mix of sources: the generator's stream and BOP splits. Draw i of a run comes
// from source k(i), a function of (seed, i) alone; a BOP source walks its images in a fresh shuffled order each
// pass and augments each draw from its own seed. So the sequence is the same for a seed, whatever the thread
// count, and a resumed run continues it exactly.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <future>
#include <memory>
#include <string>
#include <vector>

#include "yk6d/generator/bop_source.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/generator/pipeline.hpp"
#include "yk6d/trainer/training/config.hpp"
#include "yk6d/trainer/network/data.hpp"

namespace yk6d::trainer {

// Shares of the draws: weights > 0 as given; sources with weight 0 split what the weighted ones leave (all of
// it when none is weighted, nothing when they sum to 1 or more). The result sums to 1.
std::vector<double> normaliseWeights(const std::vector<double>& weights);

// The source of draw i for a seed (cumulative shares against a uniform draw from (seed, i)).
int sourceOfDraw(const std::vector<double>& shares, std::uint64_t seed, std::int64_t i);

// The stream's config for renders that SampleMix augments itself (stream_reuse > 1): no hsv, blur or noise.
generator::GeneratorConfig withoutPhotometric(const generator::GeneratorConfig& stream);

// The stream's config for held-out images (validation, calibration): no augmentation and none of the
// training-only randomisation (procedural backgrounds and distractors, decoys, drawn last: the images are those of the
// same config without them). They look like what predict is given, and runs that differ only in those keys are
// validated on the same images.
generator::GeneratorConfig heldOutConfig(const generator::GeneratorConfig& stream);

struct MixPart {
  std::shared_ptr<generator::Generator> stream;        // a stream part, or
  std::shared_ptr<const generator::BopSource> bop;     // a BOP part
  double weight = 0;
  std::string name;                                     // for messages: "stream", "bop:DIR"
};

// A data-parallel rank's share of the draws: global draw g is rank (g / batch) % world's, so global step k's
// world x batch draws are rank 0's batch k, then rank 1's, ...: the images one rank with batch world x batch sees.
struct RankShare {
  int rank = 0, world = 1, batch = 1;  // batch: per rank
  bool owns(std::int64_t g) const { return world <= 1 || (g / batch) % world == rank; }
};

// Stream render reuse (train key stream_reuse = N > 1): the stream's draws come in blocks of kReusePool x N.
// A block's first kReusePool draws are its renders in order, each then augmented photometrically (hsv, blur,
// noise; the render folded in its in-plane turn and zoom); each later pass of kReusePool draws shows the same
// renders in a shuffled order, each under a fresh draw of the whole augmentation (zoom and in-plane turn as image
// warps, as for BOP images). So one render trains N times, kReusePool draws apart or more, and the renderer's
// share of the cores falls by N. Everything is a function of (seed, draw): resumed runs continue exactly.
constexpr int kReusePool = 64;  // renders held (about 1.3 MB each at 320 x 240 with five targets)

struct MixOptions {
  std::uint64_t seed = 0;
  int train_images = 0;                  // stream: > 0 cycles a fixed set of that many images
  int reuse = 1;                         // stream: uses per render (kReusePool); its generator must not augment photometrically
  int workers = 1;                       // stream: generator workers; BOP: loader threads
  int ahead = 32;                        // samples loaded ahead of the consumer
  generator::GeneratorConfig augment;    // BOP parts: hsv_*, inplane_rotation, blur_*, noise_std, visib_tolerance
  double bg_replace = 0;                 // BOP parts: background replacement probability
  std::shared_ptr<generator::BackgroundPhotos> photos;  // for bg_replace
  RankShare share;                       // data-parallel: this rank's draws only (the others are neither rendered nor read)
};

// A run's data, as the trainer and `bench data` open it from a TrainConfig and its generator settings:
//   openSources: `data` in order; the stream's generator from `gen` and `seed`; BOP splits with their (or the
//     config's) objects and images lists. Errors name the file (Failure).
//   objectsOf: the classes, `objects` or every object of the sources in source order; boxes, diameters and
//     symmetries from the stream's models or the BOP models_info.json, which must agree where both know one.
//   mixOptions: seed, fixed set, loader threads, augmentation, background photos for bg_replace.
std::vector<MixPart> openSources(const TrainConfig& cfg, const generator::GeneratorConfig& gen);
ObjectTable objectsOf(const std::vector<MixPart>& parts, const TrainConfig& cfg);
MixOptions mixOptions(const TrainConfig& cfg, const generator::GeneratorConfig& gen, const std::vector<MixPart>& parts);

class SampleMix {
 public:
  // Starts at global draw `first` (a resumed run's iteration x world x batch); returns this rank's draws only.
  SampleMix(std::vector<MixPart> parts, std::int64_t first, MixOptions opts);
  ~SampleMix();
  SampleMix(const SampleMix&) = delete;
  SampleMix& operator=(const SampleMix&) = delete;

  // The next draw. Throws Failure (naming the file) when an image cannot be read.
  generator::Sample next();
  const std::vector<double>& shares() const { return shares_; }
  // Draws so far per part, counting from draw 0.
  const std::vector<std::int64_t>& drawn() const { return drawn_; }

 private:
  struct Slot {
    int part = 0;
    std::int64_t ordinal = 0;                              // the part's own draw number
    std::future<Result<generator::Sample>> loading;        // BOP parts
  };
  void topUp();
  void submit(Slot& s, std::function<Result<generator::Sample>()> load);
  size_t bopImage(int part, std::int64_t ordinal);
  // Stream reuse: the render of the stream's draw `ordinal`, pulled from the stream as the block needs it, and
  // which use of it this draw is (0 = the first).
  std::shared_ptr<const generator::Sample> pooledRender(std::int64_t ordinal, int* use);

  std::vector<MixPart> parts_;
  MixOptions opts_;
  std::vector<double> shares_;
  std::int64_t next_draw_ = 0;
  std::vector<std::int64_t> drawn_;
  std::deque<Slot> slots_;
  std::unique_ptr<generator::Stream> stream_;
  std::vector<generator::Sample> fixed_;
  std::vector<std::shared_ptr<const generator::Sample>> pool_;  // stream reuse: this block's renders
  std::int64_t pool_block_ = -1;
  int pool_filled_ = 0;
  std::vector<int> pass_order_;                  // stream reuse: the current pass's shuffled render order
  std::int64_t pass_key_ = -1;
  std::vector<std::vector<size_t>> order_;  // per BOP part: this pass's shuffled image order
  std::vector<std::int64_t> order_pass_;
  // BOP loader threads, first come first served.
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::packaged_task<Result<generator::Sample>()>> tasks_;
  bool stop_ = false;
  std::vector<std::thread> loaders_;
};

}  // namespace yk6d::trainer
