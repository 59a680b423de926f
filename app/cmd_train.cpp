// yk6d train / predict, `info --model` and the network half of `eval --weights` (every LibTorch use of the CLI).
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <csignal>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>

#include <unistd.h>

#include <opencv2/core.hpp>

#include "commands.hpp"
#include "yk6d/core/atomic_file.hpp"
#include "yk6d/core/stats.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/trainer/bench_infer.hpp"
#include "yk6d/trainer/checkpoint.hpp"
#include "yk6d/trainer/load_net.hpp"
#include "yk6d/trainer/export.hpp"
#include "yk6d/trainer/infer.hpp"
#include "yk6d/trainer/model.hpp"
#include "yk6d/trainer/sources.hpp"
#include "yk6d/trainer/train.hpp"
#include "yk6d/model/assets.hpp"

namespace fs = std::filesystem;

namespace yk6d::app {

namespace {

// fx,fy,cx,cy,width,height or a BOP camera.json.
geometry::PinholeCamera parseCamera(const std::string& s) { return generator::bop::parseCameraSpec(s).take(); }

}  // namespace

void printNetworkInfo(const std::string& cfg, int imgsz, int nc, bool json) {
  if (imgsz < 32 || imgsz % trainer::kMaxStride) throw Failure("--imgsz must be a positive multiple of 32");
  if (nc < 1) throw Failure("--nc must be at least 1");
  const trainer::ModelSpec spec = trainer::loadModelSpec(cfg, nc).take();
  trainer::Yk6dNet net(spec);
  const trainer::ModelSummary s = trainer::summarize(net, imgsz);
  if (json) {
    nlohmann::json j{{"name", spec.name},      {"scale", spec.scale}, {"nc", spec.nc},          {"keypoints", spec.keypoints},
                     {"parameters", s.parameters}, {"gradients", s.gradients}, {"layers", s.layers}, {"gflops", s.gflops},
                     {"imgsz", imgsz}};
    std::cout << j.dump(2) << "\n";
    return;
  }
  std::cout << net->describe();
  std::printf("%s summary: %d layers, %lld parameters, %lld gradients, %.1f GFLOPs at %dx%d (nc %d, keypoint head %s)\n", spec.name.c_str(), s.layers,
              static_cast<long long>(s.parameters), static_cast<long long>(s.gradients), s.gflops, imgsz, imgsz, spec.nc,
              spec.keypoints ? "on" : "off");
}

std::string predictToCsv(const std::string& weights, const std::string& data, const std::string& split, const std::string& model_cfg,
                         double conf, int imgsz, const std::string& out_dir, int overlays, const std::vector<std::pair<int, int>>& images,
                         std::vector<int>* obj_ids, const std::string& pose, std::optional<bool> rect) {
  trainer::setTorchThreads(0);
  trainer::LoadedNet ln = trainer::loadNet(weights, model_cfg).take();
  if (obj_ids)
    for (const auto& o : ln.meta.objects.objects) obj_ids->push_back(o.obj_id);
  trainer::InferOptions io;
  io.decode.conf = conf;
  io.decode.pose = trainer::parsePoseSource(pose).take();
  io.imgsz = imgsz;
  io.rect = rect;
  io.overlay_dir = overlays > 0 ? (fs::path(out_dir) / "overlays").string() : "";
  io.max_overlays = overlays;
  io.images = images;
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) throw Failure(out_dir + ": cannot create folder: " + ec.message());
  const auto est = trainer::predictBop(ln, data, split, io).take();
  const std::string csv = (fs::path(out_dir) / "results.csv").string();
  trainer::writeBopResultsCsv(csv, est).take();
  return csv;
}

double checkpointConf(const std::string& weights, double conf) {
  if (conf >= 0) return conf;
  return trainer::runScoreThreshold(trainer::readNetMeta(weights).take());
}

std::vector<double> negativeMaxScores(const std::string& weights, const std::vector<std::string>& images, const std::string& model_cfg, int imgsz,
                                      std::optional<bool> rect) {
  trainer::setTorchThreads(0);
  trainer::LoadedNet ln = trainer::loadNet(weights, model_cfg).take();
  trainer::InferOptions io;
  io.decode.conf = 0.0;  // every score: the distribution is reported
  io.decode.max_det = 1;
  io.imgsz = imgsz;
  io.rect = rect;
  // Scores do not depend on K: any camera will do (predictImages scales it to each image).
  const auto dets = trainer::predictImages(ln, images, geometry::PinholeCamera::fromIntrinsics(500, 500, 319.5, 239.5, 640, 480), io).take();
  std::vector<double> max_scores;
  for (const auto& d : dets) {
    double m = 0;
    for (const auto& x : d) m = std::max(m, x.score);
    max_scores.push_back(m);
  }
  return max_scores;
}

// yk6d bench infer: trainer::benchInfer (bench_infer.hpp) on the network as predict runs it, printed.
void registerBenchNetwork(CLI::App& bench) {
  auto* cmd = bench.add_subcommand("infer", "Inference ms per image: preprocess, network, postprocess; LibTorch against OpenCV DNN (ONNX)");
  struct Opts {
    std::string model = "yk6d11n", weights, device = "auto", memory_format = "auto";
    std::vector<int> imgsz{640, 320};
    int batch = 1, iters = 20, threads = 0;
    bool json = false, onnx = true, fuse = true;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--model", o->model, "Network config (untrained, one class) when no --weights")->capture_default_str();
  cmd->add_option("--weights", o->weights, "Checkpoint to time instead (its objects and pose coding)");
  cmd->add_option("--imgsz", o->imgsz, "Input sides")->capture_default_str()->expected(1, 8);
  cmd->add_option("--batch", o->batch, "Images per forward pass")->capture_default_str()->check(CLI::Range(1, 256));
  cmd->add_option("--iters", o->iters, "Timed passes (after 3 warm-up passes)")->capture_default_str()->check(CLI::Range(1, 100000));
  cmd->add_option("--threads", o->threads, "LibTorch threads (0 = cores)")->capture_default_str();
  cmd->add_option("--device", o->device, "auto (CUDA if available), cpu or cuda")->capture_default_str()->check(CLI::IsMember({"auto", "cpu", "cuda"}));
  cmd->add_flag("!--no-onnx", o->onnx, "Skip the ONNX / OpenCV DNN timing");
  cmd->add_flag("!--no-fuse", o->fuse, "Keep BatchNorm separate from the convolutions (as in training)");
  cmd->add_option("--memory-format", o->memory_format, "Weights' and input's layout: auto (what predict uses: channels-last on the CPU, contiguous on a GPU), contiguous or channels-last")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "contiguous", "channels-last"}));
  cmd->add_flag("--json", o->json, "Print JSON only");
  cmd->callback([o]() {
    for (int s : o->imgsz)
      if (s < 64 || s % trainer::kMaxStride) throw Failure("--imgsz " + std::to_string(s) + ": must be a multiple of 32, at least 64");
    trainer::setTorchThreads(o->threads);
    trainer::LoadedNet ln;
    if (!o->weights.empty()) {
      if (fs::path(o->weights).extension() == ".onnx") throw Failure(o->weights + ": bench infer times a .pt checkpoint (it exports the ONNX itself)");
      if (!o->fuse) throw Failure("--no-fuse: only with --model (a checkpoint loads with BatchNorm folded, as predict runs it)");
      ln = trainer::loadNet(o->weights).take();
    } else {
      ln = trainer::untrainedBenchNet(o->model);
    }
    const bool cuda = o->device == "cuda" || (o->device == "auto" && torch::cuda::is_available());
    if (cuda && !torch::cuda::is_available()) throw Failure("--device cuda: this LibTorch has no CUDA or no GPU is visible");
    const torch::Device device = cuda ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
    ln.net->to(device);
    ln.net->eval();
    const auto format = trainer::memoryFormatFor(o->memory_format, device);
    ln.setMemoryFormat(format, /*fold=*/o->fuse);  // after the move: the folded weights follow the device and the format
    trainer::BenchInferOptions bo;
    bo.imgsz = o->imgsz;
    bo.batch = o->batch;
    bo.iters = o->iters;
    bo.onnx = o->onnx;
    bo.format = format;
    nlohmann::ordered_json runs = nlohmann::ordered_json::array();
    for (const trainer::BenchInferRun& run : trainer::benchInfer(ln, bo)) {
      nlohmann::ordered_json r;
      r["imgsz"] = run.imgsz;
      r["input"] = run.input;
      r["preprocess_ms"] = run.preprocess_ms;
      r["network_ms"] = run.network_ms;
      r["postprocess_ms"] = run.postprocess_ms;
      r["total_ms"] = run.total_ms;
      r["square_input"] = run.square_input;
      r["square_network_ms"] = run.square_network_ms;
      r["square_total_ms"] = run.square_total_ms;
      if (run.opencv_dnn_network_ms >= 0) {
        r["opencv_dnn_network_ms"] = run.opencv_dnn_network_ms;
        r["libtorch_over_opencv_dnn"] = run.square_network_ms / run.opencv_dnn_network_ms;  // the same square input
      }
      runs.push_back(r);
    }
    nlohmann::ordered_json j;
    j["bench"] = "infer";
    j["model"] = o->weights.empty() ? o->model : o->weights;
    j["batch"] = o->batch;
    j["device"] = device.str();
    j["threads"] = at::get_num_threads();
    j["batchnorm_folded"] = o->fuse;
    j["memory_format"] = trainer::weightLayout(ln.net);
    j["opencv_threads"] = cv::getNumThreads();
    j["image"] = "640x480";
    j["runs"] = runs;
    if (o->json) {
      std::cout << j.dump(2) << "\n";
      return;
    }
    for (const auto& r : runs) {
      std::printf("infer %s at %d (input %s) on %s (%d threads): preprocess %.2f + network %.1f + postprocess %.2f = %.1f ms per image"
                  "; square %s: %.1f ms",
                  j["model"].get<std::string>().c_str(), r["imgsz"].get<int>(), r["input"].get<std::string>().c_str(), device.str().c_str(),
                  at::get_num_threads(), r["preprocess_ms"].get<double>(), r["network_ms"].get<double>(), r["postprocess_ms"].get<double>(),
                  r["total_ms"].get<double>(), r["square_input"].get<std::string>().c_str(), r["square_total_ms"].get<double>());
      if (r.contains("opencv_dnn_network_ms"))
        std::printf("; OpenCV DNN network %.1f ms on the square input (LibTorch / DNN %.2f)", r["opencv_dnn_network_ms"].get<double>(),
                    r["libtorch_over_opencv_dnn"].get<double>());
      std::printf("\n");
    }
  });
}

void registerExport(CLI::App& app) {
  auto* cmd = app.add_subcommand("export", "Export a checkpoint for deployment: ONNX, up to the raw head outputs (docs/deploy.md), or pt: weights only");
  struct Opts {
    std::string weights, format = "onnx", out;
    int imgsz = 0;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--weights", o->weights, "Checkpoint (weights/best.pt)")->required();
  cmd->add_option("--format", o->format, "onnx, or pt: the weights alone (a last.pt's EMA, as best.pt keeps them; no optimiser)")
      ->capture_default_str()
      ->check(CLI::IsMember({"onnx", "pt"}));
  cmd->add_option("--imgsz", o->imgsz, "Static input side (default: the training one)");
  cmd->add_option("--out", o->out, "Output file (default: the weights' path with .onnx, or NAME_weights.pt)");
  cmd->callback([o]() {
    if (o->format == "pt") {
      // Ultralytics' strip_optimizer: a checkpoint that fine-tuning and predict read, a quarter of last.pt.
      const trainer::CheckpointMeta meta = trainer::readCheckpointMeta(o->weights).take();
      trainer::Yk6dNet net(trainer::specOf(meta));
      const bool ema = trainer::loadWeights(o->weights, net, "ema").ok();
      if (!ema) trainer::loadWeights(o->weights, net, "model").take();
      const fs::path w(o->weights);
      const std::string out = o->out.empty() ? (w.parent_path() / (w.stem().string() + "_weights.pt")).string() : o->out;
      if (fs::weakly_canonical(out) == fs::weakly_canonical(w)) throw Failure(out + ": is the input; name another --out");
      trainer::saveCheckpoint(out, meta, net, nullptr, nullptr).take();
      std::printf("export: %s (%s weights of %s, epoch %d, %lld bytes)\n", out.c_str(), ema ? "EMA" : "raw", o->weights.c_str(), meta.epoch,
                  static_cast<long long>(fs::file_size(out)));
      return;
    }
    trainer::LoadedNet ln = trainer::loadNet(o->weights).take();
    const std::string out = o->out.empty() ? trainer::defaultOnnxPath(o->weights) : o->out;
    trainer::exportOnnx(ln, out, o->imgsz).take();
    if (ln.meta.rect)
      std::fprintf(stderr, "warning: %s: trained and calibrated on inputs padded to multiples of 32; the ONNX input is square "
                           "(imgsz x imgsz), so its scores, and the recorded threshold, may differ a little\n", out.c_str());
    // Read back through OpenCV DNN and compared with LibTorch on one input: an export that runs differently
    // is an error, not a file.
    trainer::LoadedNet back = trainer::loadNet(out).take();
    torch::NoGradGuard ng;
    const int s = back.meta.imgsz;
    const torch::Tensor x = torch::rand({1, 3, s, s}, torch::TensorOptions().dtype(torch::kFloat));
    const trainer::HeadOutput a = ln.forward(x), b = back.forward(x);
    // Relative to each output's largest value: trained logits run to tens.
    double max_diff = 0;
    const std::vector<std::pair<torch::Tensor, torch::Tensor>> pairs{{a.box, b.box}, {a.cls, b.cls}, {a.rot, b.rot}, {a.depth, b.depth}, {a.kp, b.kp}};
    for (const auto& [ta, tb] : pairs)
      if (ta.defined())
        max_diff = std::max(max_diff, (ta - tb).abs().max().item<double>() / std::max(1.0, ta.abs().max().item<double>()));
    if (!(max_diff < 1e-3)) {
      fs::remove(out);
      throw Failure(out + ": OpenCV DNN's outputs differ from LibTorch's by " + std::to_string(max_diff) + " of the largest (removed)");
    }
    std::printf("export: %s (imgsz %d, %lld bytes); OpenCV DNN matches LibTorch to %.2g of the largest output\n", out.c_str(), s,
                static_cast<long long>(fs::file_size(out)), max_diff);
  });
}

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
    auto gc = generator::loadConfig(cfg.generate, cfg.gen_overrides).take();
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

// The machine's float GEMM rate on the training threads: square matmuls repeated for about `seconds`.
double gemmPeakGflops(double seconds) {
  torch::NoGradGuard ng;
  constexpr std::int64_t n = 1024;
  const torch::Tensor a = torch::rand({n, n}), b = torch::rand({n, n});
  torch::Tensor c = torch::mm(a, b);  // warm-up: threads and buffers
  const auto t0 = std::chrono::steady_clock::now();
  int reps = 0;
  double elapsed = 0;
  while (elapsed < seconds) {
    torch::mm_out(c, a, b);
    ++reps;
    elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  return 2.0 * static_cast<double>(n * n * n) * reps / elapsed / 1e9;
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
    const generator::GeneratorConfig gen = generator::loadConfig(c0.generate, c0.gen_overrides).take();
    const geometry::Letterbox lb = c0.rect ? geometry::Letterbox::computeRect(gen.width, gen.height, c0.imgsz, trainer::kMaxStride)
                                           : geometry::Letterbox::compute(gen.width, gen.height, c0.imgsz, c0.imgsz);
    trainer::Yk6dNet net(trainer::runModelSpec(c0, 1).take());
    const double fwd_gflops_square = trainer::summarize(net, c0.imgsz).gflops;
    const double train_gflops_per_image =
        3.0 * fwd_gflops_square * (static_cast<double>(lb.dst_width) * lb.dst_height) / (static_cast<double>(c0.imgsz) * c0.imgsz);
    const double peak = gemmPeakGflops(1.0);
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
    nlohmann::json j = sweep.front();
    j.update({{"model", c0.model}, {"imgsz", c0.imgsz}, {"input", std::to_string(lb.dst_width) + "x" + std::to_string(lb.dst_height)},
              {"threads", at::get_num_threads()}, {"memory_format", first.r.memory_format}, {"omp_wait_policy", wait_policy ? wait_policy : "default"},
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

void registerTrain(CLI::App& app) {
  auto* cmd = app.add_subcommand("train", "Train Yolo-Key-6D on the generator's stream and/or BOP datasets (runs/train/<name>/)");
  struct Opts {
    std::vector<std::string> overrides, configs;
    std::string resume;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("OVERRIDES", o->overrides, "key=value settings (configs/train.yaml; generator keys as gen.KEY=value)");
  cmd->add_option("--config", o->configs, "Train config YAML (keys of configs/train.yaml); repeat to merge several in order (dataset, recipe)")
      ->allow_extra_args(false);  // one file per --config; what follows is an override
  cmd->add_option("--resume", o->resume, "Continue a run from its weights/last.pt (OVERRIDES may change epochs and time)");
  cmd->callback([o]() {
    trainer::TrainResult r;
    if (!o->resume.empty()) {
      if (!o->configs.empty()) throw Failure("train: --resume takes the run's own config; drop --config");
      r = trainer::resumeTraining(o->resume, o->overrides, trainer::trainHooksFromEnvironment()).take();
    } else {
      const trainer::TrainConfig cfg = trainer::loadTrainConfig(o->configs, o->overrides).take();
      trainer::setTorchThreads(cfg.threads);
      r = trainer::train(cfg, trainer::trainHooksFromEnvironment()).take();
    }
    if (!r.run_dir.empty())  // data-parallel: rank 0's
      std::printf("train: %d epochs done, best fitness %.4f, results in %s (weights/best.pt, weights/last.pt, results.csv, results.png)\n",
                  r.epochs_done, r.best_fitness, r.run_dir.c_str());
  });
}

volatile std::sig_atomic_t g_interrupted = 0;
extern "C" void onInterrupt(int) { g_interrupted = 1; }

namespace {

// predict's --source list: image files and folders' images, and videos or camera indices, in the order given.
void splitSources(const std::vector<std::string>& sources, std::vector<std::string>& images, std::vector<std::string>& streams) {
  for (const auto& s : sources) {
    if (fs::is_directory(s)) {
      auto list = generator::listImages(s).take();
      if (list.empty()) throw Failure(s + ": no images in this folder");
      images.insert(images.end(), list.begin(), list.end());
    } else if (trainer::isVideoSource(s)) {
      if (!trainer::isCameraIndex(s) && !fs::exists(s)) throw Failure(s + ": no such video file");
      streams.push_back(s);
    } else if (fs::exists(s)) {
      images.push_back(s);
    } else {
      throw Failure(s + ": no such image or folder");
    }
  }
}

}  // namespace

void registerPredict(CLI::App& app) {
  auto* cmd = app.add_subcommand("predict", "Estimate 6D poses on images, videos or a camera and draw their 3D boxes (runs/predict/<name>/)");
  struct Opts {
    std::string weights, camera, model, project = "runs/predict", name = "exp", pose = "head";
    std::vector<std::string> sources;
    double conf = -1;  // the checkpoint's calibrated threshold, else 0.25
    int imgsz = 0;
    std::int64_t max_frames = 0;
    bool save_csv = false, square = false, rect = false, no_save = false, no_draw = false;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--weights", o->weights, "Checkpoint (weights/best.pt)")->required();
  cmd->add_option("--source", o->sources, "Image files or folders, video files (.mp4, .avi, ...) or a camera index (0)")->required();
  cmd->add_option("--camera", o->camera, "Intrinsics: fx,fy,cx,cy,width,height or a BOP camera.json")->required();
  cmd->add_option("--model", o->model, "Network config to rebuild (default: the one in the checkpoint)");
  cmd->add_option("--conf", o->conf, "Minimum detection score (default: the checkpoint's calibrated one, which keeps 99% of the true detections on held-out images; else 0.25)");
  cmd->add_option("--imgsz", o->imgsz, "Network input side (default: the training one)");
  auto* sq = cmd->add_flag("--square", o->square, "Pad every image to imgsz x imgsz (default: as the checkpoint was trained; square before 2026-12-20)");
  cmd->add_flag("--rect", o->rect, "Pad each side only to a multiple of 32, 640 x 480 runs as 640 x 480 (default: as the checkpoint was trained)")->excludes(sq);
  cmd->add_option("--pose", o->pose, "Pose from the head (the paper), pnp (solvePnP on the keypoints) or fused (PnP from the head's pose)")
      ->capture_default_str()
      ->check(CLI::IsMember({"head", "pnp", "fused"}));
  cmd->add_option("--max-frames", o->max_frames, "Videos and cameras: stop after this many frames (0 = the whole video; a camera until Ctrl-C)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--no-save", o->no_save, "Videos and cameras: no annotated video, only the poses (the .jsonl lines)");
  cmd->add_flag("--no-draw", o->no_draw, "Videos and cameras: the video without 3D boxes");
  cmd->add_flag("--save-csv", o->save_csv, "Also write results.csv (BOP results: images are scene 0 with im_id their index, the k-th video scene k, im_id its frame)");
  cmd->add_option("--project", o->project, "Output project folder")->capture_default_str();
  cmd->add_option("--name", o->name, "Run name")->capture_default_str();
  cmd->callback([o]() {
    const geometry::PinholeCamera cam = parseCamera(o->camera);
    std::vector<std::string> images, streams;
    splitSources(o->sources, images, streams);
    trainer::setTorchThreads(0);
    trainer::LoadedNet ln = trainer::loadNet(o->weights, o->model).take();
    trainer::InferOptions io;
    io.rect = letterboxChoice(o->square, o->rect);
    if (auto imgsz = trainer::runInputSize(ln, o->imgsz, io.rect); !imgsz) throw Failure(o->weights + ": " + imgsz.error());
    else io.imgsz = imgsz.value();  // checked before any video is opened or a line printed
    io.decode.conf = trainer::runScoreThreshold(ln.meta, o->conf);
    const std::string from = o->conf >= 0                      ? ""
                             : ln.meta.score_threshold < 0        ? " (the checkpoint has no calibrated threshold)"
                             : ln.meta.score_calibration.empty() ? " (the checkpoint's calibrated threshold)"
                                                                  : " (the checkpoint's, from its " + ln.meta.score_calibration + ")";
    std::fprintf(stderr, "predict: detections from score %.4g%s\n", io.decode.conf, from.c_str());
    io.decode.pose = trainer::parsePoseSource(o->pose).take();
    io.overlay_dir = trainer::newRunDir(o->project, o->name);
    std::vector<trainer::PoseEstimate> rows;  // --save-csv
    auto addRows = [&](int scene_id, std::int64_t im_id, const std::vector<trainer::Detection>& dets, double secs) {
      for (const auto& d : dets) {
        trainer::PoseEstimate e;
        e.scene_id = scene_id;
        e.im_id = static_cast<int>(im_id);
        e.obj_id = d.obj_id;
        e.score = d.score;
        e.pose = d.pose;
        e.time_s = secs;
        rows.push_back(e);
      }
    };

    if (!images.empty()) {
      const auto dets = trainer::predictImages(ln, images, cam, io).take();
      nlohmann::json j = nlohmann::json::array();
      for (size_t i = 0; i < images.size(); ++i) {
        for (const auto& d : dets[i]) {
          nlohmann::json R = nlohmann::json::array(), t = nlohmann::json::array();
          for (int k = 0; k < 9; ++k) R.push_back(d.pose.R_m2c(k / 3, k % 3));
          for (int k = 0; k < 3; ++k) t.push_back(d.pose.t_m2c[k]);
          j.push_back({{"image", images[i]}, {"obj_id", d.obj_id}, {"score", d.score}, {"R_m2c", R}, {"t_m2c", t},
                       {"box_xyxy", {d.box[0], d.box[1], d.box[2], d.box[3]}}});
        }
        addRows(0, static_cast<std::int64_t>(i), dets[i], -1);
        std::printf("%s: %zu object(s)\n", images[i].c_str(), dets[i].size());
      }
      writeTextAtomic((fs::path(io.overlay_dir) / "predictions.json").string(), j.dump(2) + "\n").take();
      std::printf("predict: overlays and predictions.json (t in metres) in %s\n", io.overlay_dir.c_str());
    }

    std::signal(SIGINT, onInterrupt);  // a camera runs until Ctrl-C: finish the files cleanly
    for (size_t k = 0; k < streams.size(); ++k) {
      const std::string& s = streams[k];
      const std::string stem = trainer::isCameraIndex(s) ? "camera" + s : fs::path(s).stem().string();
      trainer::StreamOptions so;
      if (!o->no_save) so.video_out = (fs::path(io.overlay_dir) / (stem + ".mp4")).string();
      so.draw = !o->no_draw;
      so.jsonl_out = (fs::path(io.overlay_dir) / (stem + ".jsonl")).string();
      so.max_frames = o->max_frames;
      so.stop = [] { return g_interrupted != 0; };
      double secs = 0;
      std::int64_t dropped = 0;
      const std::int64_t n = trainer::predictStream(ln, s, cam, io, so, [&](const trainer::StreamFrame& f) {
                               addRows(static_cast<int>(k + 1), f.index, f.dets, f.seconds);
                               secs += f.seconds;
                               dropped += f.dropped;
                               if (f.index % 30 == 29) std::fprintf(stderr, "predict: %s frame %lld, %.1f ms per frame\n", s.c_str(),
                                                                    static_cast<long long>(f.index + 1), 1000 * secs / static_cast<double>(f.index + 1));
                             }).take();
      std::printf("%s: %lld frame(s), %.1f ms per frame%s -> %s%s\n", s.c_str(), static_cast<long long>(n), 1000 * secs / static_cast<double>(n),
                  trainer::isCameraIndex(s) ? (", " + std::to_string(dropped) + " dropped while the network was busy").c_str() : "",
                  so.video_out.empty() ? "" : (so.video_out + ", ").c_str(), so.jsonl_out.c_str());
    }
    std::signal(SIGINT, SIG_DFL);
    if (o->save_csv) {
      const std::string csv = (fs::path(io.overlay_dir) / "results.csv").string();
      trainer::writeBopResultsCsv(csv, rows).take();
      std::printf("predict: %zu pose(s) in %s (BOP results)\n", rows.size(), csv.c_str());
    }
  });
}

}  // namespace yk6d::app
