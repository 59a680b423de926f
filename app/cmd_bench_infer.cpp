// yk6d bench infer: the network's ms per image as predict runs it, LibTorch against OpenCV DNN.
#include <nlohmann/json.hpp>

#include <cstdio>
#include <filesystem>
#include <iostream>

#include <opencv2/core.hpp>

#include "commands.hpp"
#include "yk6d/trainer/inference/bench_infer.hpp"
#include "yk6d/trainer/inference/threads.hpp"
#include "yk6d/trainer/weights/load_net.hpp"
#include "yk6d/trainer/network/model.hpp"

namespace fs = std::filesystem;

namespace yk6d::app {

// yk6d bench infer: trainer::benchInfer (bench_infer.hpp) on the network as predict runs it, printed.
void registerBenchInfer(CLI::App& bench) {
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
    const trainer::BenchPlacement place = trainer::placeBenchNet(ln, o->device, o->memory_format, /*fold=*/o->fuse).take();
    const std::string& device = place.device;
    trainer::BenchInferOptions bo;
    bo.imgsz = o->imgsz;
    bo.batch = o->batch;
    bo.iters = o->iters;
    bo.onnx = o->onnx;
    bo.format = place.format;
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
    j["device"] = device;
    j["threads"] = trainer::torchThreads();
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
                  j["model"].get<std::string>().c_str(), r["imgsz"].get<int>(), r["input"].get<std::string>().c_str(), device.c_str(),
                  trainer::torchThreads(), r["preprocess_ms"].get<double>(), r["network_ms"].get<double>(), r["postprocess_ms"].get<double>(),
                  r["total_ms"].get<double>(), r["square_input"].get<std::string>().c_str(), r["square_total_ms"].get<double>());
      if (r.contains("opencv_dnn_network_ms"))
        std::printf("; OpenCV DNN network %.1f ms on the square input (LibTorch / DNN %.2f)", r["opencv_dnn_network_ms"].get<double>(),
                    r["libtorch_over_opencv_dnn"].get<double>());
      std::printf("\n");
    }
  });
}

}  // namespace yk6d::app
