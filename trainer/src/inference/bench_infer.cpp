#include "yk6d/trainer/inference/bench_infer.hpp"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <numeric>
#include <thread>
#include <vector>

#include <unistd.h>

#include <opencv2/core.hpp>

#include "yk6d/core/result.hpp"
#include "yk6d/core/stats.hpp"
#include "yk6d/trainer/inference/infer.hpp"
#include "yk6d/trainer/inference/threads.hpp"
#include "yk6d/trainer/weights/export.hpp"

namespace fs = std::filesystem;

namespace yk6d::trainer {

LoadedNet untrainedBenchNet(const std::string& model_cfg) {
  LoadedNet ln;
  const ModelSpec spec = loadModelSpec(model_cfg, 1).take();
  ln.net = Yk6dNet(spec);
  ln.meta.model_name = spec.name;
  ln.meta.model_yaml = spec.yaml_text;
  ln.meta.scale = spec.scale;
  ln.meta.keypoints = spec.keypoints;
  ObjectInfo obj;  // a 10 cm cube
  obj.obj_id = 1;
  obj.name = "cube";
  obj.box.min = Eigen::Vector3d::Constant(-0.05);
  obj.box.max = Eigen::Vector3d::Constant(0.05);
  obj.diameter = 0.1 * std::sqrt(3.0);
  expandSymmetries(obj);
  ln.meta.objects.objects = {obj};
  ln.meta.coding.depth = {0.3, 1.5};
  return ln;
}

namespace {

using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

struct Timing {
  double pre = 0, net = 0, post = 0;
  std::string input;  // W x H of the network's input
};

// Medians over the timed passes, with predict's letterbox (rect: each side padded to a multiple of 32) or
// training's (imgsz x imgsz).
Timing timeRuns(LoadedNet& ln, const cv::Mat& bgr, const geometry::PinholeCamera& cam, const BenchInferOptions& o, int imgsz, bool rect) {
  DecodeOptions dopts;
  dopts.coding = ln.meta.coding;
  std::vector<double> pre, net, post;
  Timing t;
  for (int i = 0; i < 3 + o.iters; ++i) {
    auto t0 = Clock::now();
    std::vector<torch::Tensor> images;
    const std::vector<geometry::Letterbox> lbs = batchLetterboxes(std::vector<cv::Size>(static_cast<size_t>(o.batch), bgr.size()), imgsz, rect);
    const std::vector<geometry::PinholeCamera> cams(static_cast<size_t>(o.batch), cam);
    for (const auto& lb : lbs) images.push_back(imageTensor(bgr, lb));
    const torch::Tensor x = torch::stack(images).contiguous(o.format);
    const double t_pre = msSince(t0);
    t0 = Clock::now();
    const HeadOutput out = ln.forward(x);
    (void)out.box.sum().item<float>();  // waits for the device
    const double t_net = msSince(t0);
    t0 = Clock::now();
    const auto dets = decode(out, lbs, cams, ln.meta.objects, dopts);
    const double t_post = msSince(t0);
    if (i >= 3) {
      pre.push_back(t_pre / o.batch);
      net.push_back(t_net / o.batch);
      post.push_back(t_post / o.batch);
    }
    t.input = std::to_string(x.size(3)) + "x" + std::to_string(x.size(2));
  }
  t.pre = median(pre);
  t.net = median(net);
  t.post = median(post);
  return t;
}

}  // namespace

std::vector<BenchInferRun> benchInfer(LoadedNet& ln, const BenchInferOptions& o) {
  torch::InferenceMode im;
  cv::Mat bgr(480, 640, CV_8UC3);
  cv::theRNG().state = 1;
  cv::randu(bgr, cv::Scalar::all(0), cv::Scalar::all(255));
  const auto cam = geometry::PinholeCamera::fromIntrinsics(572.4, 573.6, 325.3, 242.0, 640, 480);
  std::vector<BenchInferRun> runs;
  for (int imgsz : o.imgsz) {
    const Timing rect = timeRuns(ln, bgr, cam, o, imgsz, /*rect=*/true), square = timeRuns(ln, bgr, cam, o, imgsz, /*rect=*/false);
    BenchInferRun r;
    r.imgsz = imgsz;
    r.input = rect.input;  // what predict, eval and the API feed the network
    r.preprocess_ms = rect.pre;
    r.network_ms = rect.net;
    r.postprocess_ms = rect.post;
    r.total_ms = rect.pre + rect.net + rect.post;
    r.square_input = square.input;  // training's letterbox, and an ONNX export's static input
    r.square_network_ms = square.net;
    r.square_total_ms = square.pre + square.net + square.post;
    if (o.onnx) {
      const fs::path tmp = fs::temp_directory_path() / ("yk6d_bench_" + std::to_string(::getpid()) + "_" + std::to_string(imgsz) + ".onnx");
      exportOnnx(ln, tmp.string(), imgsz).take();
      auto dnn = OnnxNet::load(tmp.string());
      fs::remove(tmp);
      if (!dnn) throw Failure(dnn.error());
      const torch::Tensor x = torch::stack({imageTensor(bgr, geometry::Letterbox::compute(bgr.cols, bgr.rows, imgsz, imgsz))});
      std::vector<double> onnx_net;
      for (int i = 0; i < 3 + o.iters; ++i) {
        const auto t0 = Clock::now();
        (void)dnn.value().forward(x);
        if (i >= 3) onnx_net.push_back(msSince(t0));
      }
      r.opencv_dnn_network_ms = median(onnx_net);
    }
    runs.push_back(r);
  }
  return runs;
}

Result<BenchPlacement> placeBenchNet(LoadedNet& ln, const std::string& device, const std::string& memory_format, bool fold) {
  const bool has_cuda = torch::cuda::is_available();
  const bool cuda = device == "cuda" || (device == "auto" && has_cuda);
  if (cuda && !has_cuda) return Error{"--device cuda: this LibTorch has no CUDA or no GPU is visible"};
  const torch::Device dev = cuda ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
  ln.net->to(dev);
  ln.net->eval();
  const torch::MemoryFormat format = memoryFormatFor(memory_format, dev);
  ln.setMemoryFormat(format, fold);  // after the move: the folded weights follow the device and the format
  return BenchPlacement{dev.str(), format};
}

double networkMs(LoadedNet& ln, const cv::Mat& bgr, int imgsz, int iters, std::string* input) {
  torch::InferenceMode im;
  const auto lbs = batchLetterboxes({bgr.size()}, imgsz, ln.meta.rect);
  const torch::Tensor x = torch::stack({imageTensor(bgr, lbs[0])});
  if (input) *input = std::to_string(x.size(3)) + "x" + std::to_string(x.size(2));
  std::vector<double> t;
  for (int i = 0; i < 3 + iters; ++i) {
    const auto t0 = Clock::now();
    const HeadOutput out = ln.forward(x);
    (void)out.box.sum().item<float>();  // waits for the device
    if (i >= 3) t.push_back(msSince(t0));
  }
  return median(t);
}

double gemmPeakGflops(double seconds) {
  torch::NoGradGuard ng;
  constexpr std::int64_t n = 1024;
  // One independent matmul loop per LibTorch thread, each on its own thread and core: the machine's peak,
  // whatever the BLAS's own threading (OpenBLAS runs on its caller, keepBlasOnCallingThread). Plain threads:
  // at::parallel_for ran the two loops one after the other here.
  const int threads = std::max(1, torchThreads());
  std::vector<double> flops(static_cast<size_t>(threads));
  std::vector<std::thread> pool;
  for (int k = 0; k < threads; ++k)
    pool.emplace_back([&flops, k, seconds] {
      torch::NoGradGuard guard;
      const torch::Tensor a = torch::rand({n, n}), b = torch::rand({n, n});
      torch::Tensor c = torch::mm(a, b);  // warm-up: buffers
      const auto t0 = Clock::now();
      int reps = 0;
      double elapsed = 0;
      while (elapsed < seconds) {
        torch::mm_out(c, a, b);
        ++reps;
        elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
      }
      flops[static_cast<size_t>(k)] = 2.0 * static_cast<double>(n * n * n) * reps / elapsed;
    });
  for (auto& t : pool) t.join();
  return std::accumulate(flops.begin(), flops.end(), 0.0) / 1e9;
}

}  // namespace yk6d::trainer
