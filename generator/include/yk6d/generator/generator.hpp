// The synthetic-data factory: samples scenes, renders them, labels and augments them.
//
//   Generator g = Generator::create(cfg, /*seed=*/0).take();
//   auto rendered = g.render({0, 1, 2, 3});          // render thread (owns the Vulkan renderer)
//   Sample s = g.finish(std::move(rendered[0]));     // any thread: labels, augmentation
//
// Image i depends only on (config, seed, i): the same whatever the batch, thread count, shard or resume point.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"
#include "yk6d/generator/backgrounds.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/config.hpp"
#include "yk6d/generator/labels.hpp"
#include "yk6d/generator/scene.hpp"
#include "yk6d/model/model.hpp"

namespace yk6d::generator {

// Output of the render stage for one image; finish() turns it into a Sample.
struct RenderedImage {
  std::int64_t index = 0;
  SceneSpec spec;
  cv::Mat rgb;                  // CV_8UC3 BGR
  cv::Mat depth;                // CV_32F metres
  cv::Mat ids;                  // CV_16U instance ids: targets 1..n, distractors after
  std::vector<cv::Mat> amodal;  // per target: CV_8U 0/255 amodal mask (rendered alone, or = visible if unoccluded)
  std::vector<cv::Mat> canvas;  // per target: its whole silhouette on bop_toolkit's canvas (InstanceLabel::mask_canvas), or empty
};

struct GeneratorStats {
  std::atomic<std::int64_t> images{0};
  std::atomic<std::int64_t> amodal_renders{0};
  std::atomic<std::int64_t> unreadable_backgrounds{0};
  std::atomic<std::int64_t> invisible_targets{0};
  // Wall time spent in each stage, summed over calls (microseconds).
  std::atomic<std::int64_t> render_us{0};      // render(): sampling, backgrounds, rendering, readback
  std::atomic<std::int64_t> background_us{0};  //   of which: scene sampling and photo crop/resize
  std::atomic<std::int64_t> finish_us{0};      // finish(): labels and augmentation (summed over workers)
};

class Generator {
 public:
  static Result<Generator> create(const GeneratorConfig& cfg, std::uint64_t seed);
  Generator(Generator&&) noexcept;
  Generator& operator=(Generator&&) noexcept;
  ~Generator();

  // Render stage on renderer `renderer` (0..renderers()-1): calls on one renderer take turns (a lock), calls on
  // different renderers run in parallel. Batches of up to
  // 8 pay best.
  Result<std::vector<RenderedImage>> render(const std::vector<std::int64_t>& indices, int renderer = 0);
  // Independent Vulkan renderers (config key `renderers`): on lavapipe each runs its geometry stage on one
  // thread, so two renderers fed from two threads keep both cores busy.
  int renderers() const;
  // The render stage for scenes the caller made (tools that know their poses: annotate). Each camera must be
  // the config's image size; `indices` number the images (scene and image ids).
  Result<std::vector<RenderedImage>> renderScenes(std::vector<SceneSpec> specs, const std::vector<std::int64_t>& indices, int renderer = 0);
  // Labels and augmentation; thread-safe.
  Sample finish(RenderedImage&& r) const;
  // render + finish for a few images (tests, tools).
  Result<std::vector<Sample>> generate(const std::vector<std::int64_t>& indices);

  // A BOP writer for this generator's objects, camera and output settings, into dataset_dir.
  Result<bop::Writer> createWriter(const std::string& dataset_dir) const;

  const GeneratorConfig& config() const;
  // Target models and their BOP obj_ids, in config order.
  const std::vector<model::Model>& targets() const;
  const std::vector<int>& objIds() const;
  // Distractor models (config `distractors`, then `distractor_assets`, then the procedural pool), in the
  // sampler's numbering.
  const std::vector<model::Model>& distractors() const;
  const std::vector<std::string>& backgroundFiles() const;
  const GeneratorStats& stats() const;
  std::string deviceName() const;

 private:
  struct Impl;
  explicit Generator(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace yk6d::generator
