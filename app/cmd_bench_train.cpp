// yk6d bench data and bench train: the data path's samples/s, and training's images/s, fixed cost per step and GFLOP/s.
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>

#include <unistd.h>

#include "commands.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/trainer/inference/bench_infer.hpp"
#include "yk6d/trainer/inference/threads.hpp"
#include "yk6d/trainer/weights/checkpoint.hpp"
#include "yk6d/trainer/network/model.hpp"
#include "yk6d/trainer/training/architecture.hpp"
#include "yk6d/trainer/training/sources.hpp"
#include "yk6d/trainer/training/train.hpp"

namespace fs = std::filesystem;

namespace yk6d::app {

// yk6d bench data: training samples/s from the sources of `data` (loading, labels, augmentation, letterboxed
// batches), without the network: is the data path faster than the trainer needs?
void registerBenchData(CLI::App& bench) {
  auto* cmd = bench.add_subcommand("data", "Training samples/s from a data source mix (stream, bop:DIR), without the network");
  struct Opts {
    std::string data = "stream";
    std::vector<std::string> gen;
    int imgsz = 256, count = 320, batch = 16, workers = 1;
    double bg_replace = 0;
    bool json = false;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--data", o->data, "Sources, as train's data= (stream, bop:SPLIT_DIR, @WEIGHT)")->capture_default_str();
  cmd->add_option("--gen", o->gen, "Generator / augmentation settings KEY=value (as train's gen.KEY=value)");
  cmd->add_option("--imgsz", o->imgsz, "Network input side of the batches")->capture_default_str();
  cmd->add_option("--count", o->count, "Samples timed (after one warm-up batch)")->capture_default_str()->check(CLI::Range(1, 1000000));
  cmd->add_option("--batch", o->batch, "Samples per batch")->capture_default_str()->check(CLI::Range(1, 1024));
  cmd->add_option("--workers", o->workers, "Stream workers / BOP loader threads")->capture_default_str()->check(CLI::Range(1, 64));
  cmd->add_option("--bg-replace", o->bg_replace, "BOP: background replacement probability")->capture_default_str();
  cmd->add_flag("--json", o->json, "Print JSON only");
  cmd->callback([o]() {
    if (o->imgsz < 64 || o->imgsz % trainer::kMaxStride) throw Failure("--imgsz must be a multiple of 32, at least 64");
    trainer::setTorchThreads(0);
    ::setenv("LP_NUM_THREADS", "1", /*overwrite=*/0);  // as training: the renderer on one thread
    // The trainer's own source, object and loader setup, from the same keys.
    std::vector<std::string> ov = {"data=" + o->data, "imgsz=" + std::to_string(o->imgsz), "batch=" + std::to_string(o->batch),
                                   "workers=" + std::to_string(o->workers), "bg_replace=" + std::to_string(o->bg_replace)};
    for (const auto& g : o->gen) ov.push_back("gen." + g);
    const trainer::TrainConfig cfg = trainer::loadTrainConfig("", ov).take();
    auto gc = generator::loadConfig(cfg.generate, cfg.gen_overrides, cfg.gen_origins).take();
    gc.renderers = 1;
    const std::vector<trainer::MixPart> parts = trainer::openSources(cfg, gc);
    const trainer::ObjectTable objects = trainer::objectsOf(parts, cfg);
    const trainer::MixOptions mo = trainer::mixOptions(cfg, gc, parts);
    trainer::SampleMix mix(parts, 0, mo);
    trainer::BatchOptions bopt;
    bopt.imgsz = o->imgsz;
    auto batchOf = [&](int n) {
      std::vector<generator::Sample> samples;
      for (int k = 0; k < n; ++k) samples.push_back(mix.next());
      std::vector<const generator::Sample*> ptrs;
      for (const auto& s : samples) ptrs.push_back(&s);
      (void)trainer::makeBatch(ptrs, objects, bopt);
    };
    batchOf(o->batch);  // warm-up: start-up, first decodes
    const auto t0 = std::chrono::steady_clock::now();
    for (int done = 0; done < o->count; done += o->batch) batchOf(std::min(o->batch, o->count - done));
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    nlohmann::json j{{"data", o->data}, {"imgsz", o->imgsz}, {"batch", o->batch}, {"workers", o->workers}, {"samples", o->count},
                     {"seconds", secs}, {"samples_per_s", o->count / secs}};
    if (o->json) {
      std::cout << j.dump(2) << "\n";
      return;
    }
    std::printf("data %s: %d samples in %.2f s, %.1f samples/s (batches of %d at %d px, %d worker(s))\n", o->data.c_str(), o->count, secs,
                o->count / secs, o->batch, o->imgsz, o->workers);
  });
}

// yk6d bench train: real training steps (the trainer's own loop, one epoch, no validation) with their time
// split into data, targets, forward, assignment + loss, backward. The run goes to a temporary folder. With
// --batches, one run per batch size: the time per step against the batch gives the fixed cost per step (the
// intercept of a least-squares line), and the model's training FLOPs (3 x forward) per image times images/s,
// against a one-second GEMM probe, the share of the machine's peak the step achieves.
void registerBenchTrain(CLI::App& bench) {
  auto* cmd = bench.add_subcommand("train", "Training images/s, the share of a step outside forward and backward, the fixed cost per step and GFLOP/s");
  struct Opts {
    std::vector<std::string> configs, overrides;
    std::vector<int> batches;
    int images = 160;
    bool json = false;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--config", o->configs, "Training YAML (repeatable, later files win; default configs/demo/train.yaml)");
  cmd->add_option("--images", o->images, "Images timed per run (after one untimed start-up step)")->capture_default_str()->check(CLI::Range(2, 1000000));
  cmd->add_option("--batches", o->batches, "Batch sizes to sweep, one run each (e.g. 4,8,16): the fixed cost per step")
      ->delimiter(',')
      ->check(CLI::Range(1, 4096));
  cmd->add_flag("--json", o->json, "Print JSON only");
  cmd->add_option("overrides", o->overrides, "KEY=value training settings, as train's");
  cmd->callback([o]() {
    std::vector<std::string> files = o->configs;
    if (files.empty()) files.push_back("configs/demo/train.yaml");
    const fs::path tmp = fs::temp_directory_path() / ("yk6d_bench_train_" + std::to_string(::getpid()));
    const trainer::TrainConfig probe = trainer::loadTrainConfig(files, o->overrides).take();
    std::vector<int> batches = o->batches;
    if (batches.empty()) batches.push_back(probe.batch);
    struct Run {
      trainer::TrainConfig cfg;
      trainer::TrainResult r;
    };
    std::vector<Run> runs;
    for (int batch : batches) {
      std::vector<std::string> ov = o->overrides;
      for (const std::string& s : std::vector<std::string>{"batch=" + std::to_string(batch), "epochs=1", "time=0", "val_images=0", "overlays=0",
                                                           "exist_ok=true", "name=bench", "val_data=", "calib_images=0",
                                                           "epoch_images=" + std::to_string(o->images + batch), "project=" + tmp.string()})
        ov.push_back(s);
      const trainer::TrainConfig cfg = trainer::loadTrainConfig(files, ov).take();
      auto r = trainer::train(cfg);
      std::error_code ec;
      fs::remove_all(tmp, ec);
      if (!r) throw Failure(r.error());
      runs.push_back({cfg, std::move(r).take()});
    }
    // Training FLOPs per image: 3 x the forward pass (forward, and backward's two products) at the input the
    // stream's images are letterboxed to (rect: padded to multiples of 32 only).
    const trainer::TrainConfig& c0 = runs.front().cfg;
    const generator::GeneratorConfig gen = generator::loadConfig(c0.generate, c0.gen_overrides, c0.gen_origins).take();
    const geometry::Letterbox lb = c0.rect ? geometry::Letterbox::computeRect(gen.width, gen.height, c0.imgsz, trainer::kMaxStride)
                                           : geometry::Letterbox::compute(gen.width, gen.height, c0.imgsz, c0.imgsz);
    trainer::Yk6dNet net(trainer::runModelSpec(c0, 1).take());
    const double fwd_gflops_square = trainer::summarize(net, c0.imgsz).gflops;
    const double train_gflops_per_image =
        3.0 * fwd_gflops_square * (static_cast<double>(lb.dst_width) * lb.dst_height) / (static_cast<double>(c0.imgsz) * c0.imgsz);
    const double peak = trainer::gemmPeakGflops(1.0);
    nlohmann::json sweep = nlohmann::json::array();
    for (const auto& run : runs) {
      const auto& t = run.r.times;
      const double total = t.total(), outside = total - t.forward - t.backward - t.optimizer;
      const double ips = t.images / total;
      sweep.push_back({{"batch", run.cfg.batch}, {"steps", t.steps}, {"images", t.images}, {"seconds", total}, {"images_per_s", ips},
                       {"s_per_step", total / static_cast<double>(std::max<std::int64_t>(1, t.steps))},
                       {"gflops_per_s", ips * train_gflops_per_image}, {"gemm_peak_share", ips * train_gflops_per_image / peak},
                       {"share", {{"data", t.data / total}, {"targets", t.targets / total}, {"forward", t.forward / total},
                                  {"assignment", t.assignment / total}, {"loss", (t.loss - t.assignment) / total}, {"backward", t.backward / total},
                                  {"optimizer", t.optimizer / total}}},
                       {"outside_forward_backward", outside / total}, {"optimizer_s_per_step", t.optimizer / static_cast<double>(std::max<std::int64_t>(1, t.steps))}});
    }
    // Time per step = fixed + per_image x batch, least squares over the sweep (two or more batch sizes).
    double fixed = std::nan(""), per_image = std::nan("");
    if (sweep.size() >= 2) {
      double sx = 0, sy = 0, sxx = 0, sxy = 0;
      const double n = static_cast<double>(sweep.size());
      for (const auto& e : sweep) {
        const double x = e["batch"].get<int>(), y = e["s_per_step"].get<double>();
        sx += x, sy += y, sxx += x * x, sxy += x * y;
      }
      if (const double den = n * sxx - sx * sx; den > 0) {
        per_image = (n * sxy - sx * sy) / den;
        fixed = (sy - per_image * sx) / n;
      }
    }
    const auto& first = runs.front();
    const char* wait_policy = std::getenv("OMP_WAIT_POLICY");
    const char* spin = std::getenv("GOMP_SPINCOUNT");
    const char* blas = std::getenv("OPENBLAS_NUM_THREADS");
    nlohmann::json j = sweep.front();
    j["gomp_spincount"] = spin ? spin : "default";
    j["openblas_threads"] = blas ? blas : "1 (keepBlasOnCallingThread)";  // main() sets 1 where the user set nothing
    j.update({{"model", c0.model}, {"imgsz", c0.imgsz}, {"input", std::to_string(lb.dst_width) + "x" + std::to_string(lb.dst_height)},
              {"threads", trainer::torchThreads()}, {"memory_format", first.r.memory_format}, {"omp_wait_policy", wait_policy ? wait_policy : "default"},
              {"train_gflops_per_image", train_gflops_per_image}, {"gemm_peak_gflops_per_s", peak}});
    if (sweep.size() >= 2) {
      j["sweep"] = sweep;
      j["fixed_s_per_step"] = fixed;
      j["s_per_image"] = per_image;
    }
    const MemoryTrace& mem = first.r.memory;
    j["memory"] = {{"rss_mb_after_1000_images", mem.rss_at_mark / 1048576.0}, {"rss_mb_end", mem.rss_end / 1048576.0},
                   {"rss_mb_peak", mem.rss_peak / 1048576.0}, {"growth", mem.growth()}};
    if (o->json) {
      std::cout << j.dump(2) << "\n";
      return;
    }
    for (const auto& e : sweep) {
      const auto& sh = e["share"];
      std::printf("train %s at %d (input %s), batch %d: %.1f images/s, %.3f s per step, %.1f GFLOP/s (%.0f%% of the %.0f GFLOP/s GEMM probe); "
                  "step: data %.1f%%, targets %.1f%%, forward %.1f%%, assignment %.1f%%, loss %.1f%%, backward %.1f%%, optimiser %.1f%% (outside forward, backward and optimiser: %.1f%%)\n",
                  c0.model.c_str(), c0.imgsz, j["input"].get<std::string>().c_str(), e["batch"].get<int>(), e["images_per_s"].get<double>(),
                  e["s_per_step"].get<double>(), e["gflops_per_s"].get<double>(), 100 * e["gemm_peak_share"].get<double>(), peak,
                  100 * sh["data"].get<double>(), 100 * sh["targets"].get<double>(), 100 * sh["forward"].get<double>(), 100 * sh["assignment"].get<double>(),
                  100 * sh["loss"].get<double>(), 100 * sh["backward"].get<double>(), 100 * sh["optimizer"].get<double>(),
                  100 * e["outside_forward_backward"].get<double>());
    }
    if (sweep.size() >= 2) std::printf("fixed cost per step %.3f s, then %.4f s per image (least squares over %zu batch sizes)\n", fixed, per_image, sweep.size());
    if (mem.rss_at_mark > 0)
      std::printf("resident memory: %.0f MB after 1000 images, %.0f MB at the end (%+.1f%%)\n", mem.rss_at_mark / 1048576.0,
                  mem.rss_end / 1048576.0, 100 * mem.growth());
  });
}

}  // namespace yk6d::app
