// yk6d bench predict: the predict path on a clip, stage by stage (issue 44), against the network alone.
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <numeric>
#include <thread>
#include <unistd.h>

#include "commands.hpp"
#include "yk6d/core/result.hpp"
#include "yk6d/core/wxh.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/trainer/inference/bench_infer.hpp"
#include "yk6d/trainer/inference/infer.hpp"
#include "yk6d/trainer/inference/threads.hpp"
#include "yk6d/trainer/network/data.hpp"
#include "yk6d/trainer/network/model.hpp"
#include "yk6d/trainer/network/strides.hpp"
#include "yk6d/trainer/weights/checkpoint.hpp"
#include "yk6d/trainer/weights/load_net.hpp"

namespace yk6d::app {

namespace fs = std::filesystem;

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}
double mean(const std::vector<double>& v) { return v.empty() ? 0 : std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size()); }

// The default clip: `frames` images of woodToy over the bundled photos, as MJPG: the demo's camera (320 x 240),
// or its field of view at another size.
geometry::PinholeCamera renderClip(const fs::path& path, int frames, int width, int height) {
  const double scale = width / 320.0;  // the demo's focal lengths, scaled with the width
  auto cfg = generator::loadConfig("", {"width=" + std::to_string(width), "height=" + std::to_string(height), "fx=" + std::to_string(286.2 * scale),
                                        "fy=" + std::to_string(286.8 * scale), "cx=" + std::to_string(0.5 * width - 0.5),
                                        "cy=" + std::to_string(0.5 * height - 0.5), "objects=[woodToy]", "views=upright", "distractors_per_image=2",
                                        "renderers=1"})
                 .take();
  auto gen = generator::Generator::create(cfg, /*seed=*/44).take();
  std::vector<std::int64_t> idx(static_cast<size_t>(frames));
  std::iota(idx.begin(), idx.end(), 0);
  const auto samples = gen.generate(idx).take();
  cv::VideoWriter w(path.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30, cv::Size(cfg.width, cfg.height));
  if (!w.isOpened()) throw Failure(path.string() + ": cannot write an MJPG video");
  for (const auto& sample : samples) w.write(sample.rgb);
  return geometry::PinholeCamera::fromIntrinsics(cfg.fx, cfg.fy, cfg.cx, cfg.cy, cfg.width, cfg.height);
}

struct ModeResult {
  std::vector<trainer::StageSeconds> stages;
  std::vector<double> latency;
  double wall = 0;
  std::int64_t frames = 0, dropped = 0;
};

nlohmann::ordered_json modeJson(const ModeResult& r) {
  nlohmann::ordered_json j;
  using S = trainer::StageSeconds;
  const std::vector<std::pair<const char*, double S::*>> keys = {{"read", &S::read},     {"letterbox", &S::letterbox}, {"network", &S::network},
                                                                 {"heads", &S::heads},   {"draw", &S::draw},           {"encode", &S::encode},
                                                                 {"json", &S::json}};
  nlohmann::ordered_json med, avg, p90, worst;
  double sum_mean = 0;
  for (const auto& [name, field] : keys) {
    std::vector<double> v;
    for (const auto& s : r.stages) v.push_back(1000 * (s.*field));
    med[std::string(name) + "_ms"] = median(v);
    avg[std::string(name) + "_ms"] = mean(v);
    p90[std::string(name) + "_ms"] = quantile(v, 0.9);
    worst[std::string(name) + "_ms"] = quantile(v, 1.0);
    sum_mean += mean(v);
  }
  j["median"] = med;
  j["mean"] = avg;
  j["p90"] = p90;  // the spread: a median hides the slow frames that a camera loop feels
  j["max"] = worst;
  j["stages_sum_ms"] = sum_mean;                                    // the mean stages, added up
  j["frame_ms"] = 1000 * r.wall / std::max<std::int64_t>(1, r.frames);  // wall time per frame, the video opened and closed
  j["fps"] = static_cast<double>(r.frames) / std::max(1e-9, r.wall);
  std::vector<double> lat;
  for (double l : r.latency) lat.push_back(1000 * l);
  j["latency_ms"] = median(lat);  // frame in (read returned) -> pose out; a file's includes its wait in the read-ahead queue
  j["latency_p90_ms"] = quantile(lat, 0.9);
  j["frames"] = r.frames;
  j["dropped"] = r.dropped;
  return j;
}

// The network alone on the clip's first frame, letterboxed: bench infer's network_ms, in this run (median ms).
double networkAloneMs(trainer::LoadedNet& ln, const std::string& source, int imgsz, int iters, std::string& input) {
  cv::Mat first;
  {
    cv::VideoCapture cap(source, cv::CAP_FFMPEG);
    if (!cap.read(first) || first.empty()) throw Failure(source + ": no frame could be read");
  }
  return trainer::networkMs(ln, first, imgsz, iters, &input);
}

enum class Mode { Sequential, PosesOnly, Annotated, Live };

// One pass of the predict path over the clip in `mode`, its outputs in tmp.
ModeResult runPredictMode(Mode mode, trainer::LoadedNet& ln, const std::string& source, const geometry::PinholeCamera& cam,
                          const trainer::InferOptions& io, const fs::path& tmp, int frames, double live_fps, bool idle_io, bool fresh) {
  trainer::StreamOptions so;
  so.idle_io = idle_io;
  so.fresh = fresh;
  so.jsonl_out = (tmp / (mode == Mode::Annotated ? "annotated.jsonl" : "poses.jsonl")).string();
  if (mode == Mode::Annotated || mode == Mode::Sequential) so.video_out = (tmp / "annotated.avi").string();
  so.pipeline = mode != Mode::Sequential;  // one thread: every stage on it, so they add up to the frame time
  so.max_frames = frames;
  ModeResult r;
  const auto onFrame = [&r](const trainer::StreamFrame& f) {
    r.stages.push_back(f.stages);
    r.latency.push_back(f.latency);
    r.dropped += f.dropped;
  };
  const auto t0 = std::chrono::steady_clock::now();
  if (mode == Mode::Live) {  // the clip as a camera: a frame every 1 / live_fps s, only the newest taken
    auto cap = std::make_shared<cv::VideoCapture>(source, cv::CAP_FFMPEG);
    trainer::FrameSource src;
    src.live = true;
    const auto period = std::chrono::duration<double>(1.0 / live_fps);
    auto next = std::make_shared<std::chrono::steady_clock::time_point>(std::chrono::steady_clock::now());
    src.read = [cap, period, next](cv::Mat& f) {
      std::this_thread::sleep_until(*next);  // a camera's read blocks until its next frame
      *next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
      return cap->read(f);
    };
    so.max_frames = 0;
    r.frames = trainer::predictFrames(ln, src, source, cam, io, so, onFrame).take();
  } else {
    r.frames = trainer::predictStream(ln, source, cam, io, so, onFrame).take();
  }
  r.wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

// bench predict's text output, from its JSON.
void printBenchPredict(const nlohmann::ordered_json& j, const ModeResult& live) {
  const double network_ms = j["network_ms"].get<double>(), rate = 1000.0 / network_ms;
  const std::string input = j["input"].get<std::string>();
  std::printf("predict on %s (%s, input %s, %d threads): network alone %.1f ms (%.0f frames/s)\n", j["source"].get<std::string>().c_str(),
              j["size"].get<std::string>().c_str(), input.c_str(), trainer::torchThreads(), network_ms, rate);
  for (const char* mode : {"sequential", "poses_only", "annotated", "live"}) {
    const auto& m = j[mode];
    const auto& md = m["median"];
    std::printf("%-10s %.1f frames/s, latency %.1f ms; median ms: read %.2f, letterbox %.2f, network %.2f, heads %.2f, draw %.2f, encode %.2f, json %.2f "
                "(stages %.1f of %.1f ms per frame)\n",
                mode, m["fps"].get<double>(), m["latency_ms"].get<double>(), md["read_ms"].get<double>(), md["letterbox_ms"].get<double>(),
                md["network_ms"].get<double>(), md["heads_ms"].get<double>(), md["draw_ms"].get<double>(), md["encode_ms"].get<double>(),
                md["json_ms"].get<double>(), m["stages_sum_ms"].get<double>(), m["frame_ms"].get<double>());
  }
  std::printf("poses only at %.2f x the network's rate; annotated at %.2f x poses only; as a camera: latency %.2f x the network, %lld of %lld frames dropped\n",
              j["poses_only_fps_over_network_rate"].get<double>(), j["annotated_fps_over_poses_only"].get<double>(),
              j["live_latency_over_network"].get<double>(), static_cast<long long>(live.dropped), static_cast<long long>(live.dropped + live.frames));
}

}  // namespace

void registerBenchPredict(CLI::App& bench) {
  auto* cmd = bench.add_subcommand("predict", "The predict path on a clip: each stage's median ms per frame, frames/s and latency, against the network alone");
  struct Opts {
    std::string source, weights, model = "yk6d11n", camera_json;
    int imgsz = 256, frames = 60, threads = 0, iters = 30, cv_threads = -1;
    double live_fps = 30;
    bool json = false, idle_io = false, no_fresh = false;
    std::string clip_size = "320x240";
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--source", o->source, "Video file (default: a clip rendered from the bundled assets, --clip-size)");
  cmd->add_option("--weights", o->weights, "Checkpoint (default: an untrained --model with one 10 cm cube)");
  cmd->add_option("--clip-size", o->clip_size, "WxH of the rendered clip (the demo camera's field of view)")->capture_default_str();
  cmd->add_option("--model", o->model, "Network config when no --weights")->capture_default_str();
  cmd->add_option("--imgsz", o->imgsz, "Input side")->capture_default_str();
  cmd->add_option("--frames", o->frames, "Frames of the rendered clip, or the most read from --source")->capture_default_str()->check(CLI::Range(2, 100000));
  cmd->add_option("--threads", o->threads, "LibTorch threads (0 = cores)")->capture_default_str();
  cmd->add_option("--live-fps", o->live_fps, "The clip replayed as a camera at this rate (the live mode's latency and drops)")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 1000.0));
  cmd->add_option("--cv-threads", o->cv_threads, "OpenCV's threads (decode, resize, encode): -1 = OpenCV's default, 0 or 1 = none beside the caller")
      ->capture_default_str();
  cmd->add_option("--iters", o->iters, "Timed passes of the network alone (after 3 warm-up passes)")->capture_default_str()->check(CLI::Range(1, 100000));
  cmd->add_flag("--idle-io", o->idle_io, "The reader and writer threads under SCHED_IDLE (StreamOptions::idle_io; predict's default is normal)");
  cmd->add_flag("--no-fresh", o->no_fresh, "The live mode runs the newest frame at once, however old (StreamOptions::fresh off)");
  cmd->add_flag("--json", o->json, "Print JSON only");
  cmd->callback([o]() {
    if (o->imgsz < 64 || o->imgsz % trainer::kMaxStride) throw Failure("--imgsz " + std::to_string(o->imgsz) + ": must be a multiple of 32, at least 64");
    if (!o->source.empty() && !fs::exists(o->source)) throw Failure(o->source + ": no such video file");
    trainer::setTorchThreads(o->threads);
    if (o->cv_threads >= 0) cv::setNumThreads(o->cv_threads);
    const fs::path tmp = fs::temp_directory_path() / ("yk6d_bench_predict_" + std::to_string(::getpid()));
    fs::create_directories(tmp);
    struct Cleanup {
      fs::path p;
      ~Cleanup() {
        std::error_code ec;
        fs::remove_all(p, ec);
      }
    } cleanup{tmp};
    std::string source = o->source;
    geometry::PinholeCamera cam;
    if (source.empty()) {
      source = (tmp / "clip.avi").string();
      const auto size = parseWxH(o->clip_size);
      if (!size || size->first < 32 || size->second < 32 || size->first > 4096 || size->second > 4096)
        throw Failure("--clip-size " + o->clip_size + ": expected WxH, 32 to 4096 each, e.g. 640x480");
      cam = renderClip(source, o->frames, size->first, size->second);
    } else {
      cv::VideoCapture cap(source, cv::CAP_FFMPEG);
      if (!cap.isOpened()) throw Failure(source + ": cannot open as a video (OpenCV VideoCapture)");
      const int w = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_WIDTH)), h = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_HEIGHT));
      cam = geometry::PinholeCamera::fromIntrinsics(0.9 * w, 0.9 * w, 0.5 * w - 0.5, 0.5 * h - 0.5, w, h);  // poses need not be right to be timed
    }
    trainer::LoadedNet ln = o->weights.empty() ? trainer::untrainedBenchNet(o->model) : trainer::loadNet(o->weights).take();
    if (o->weights.empty()) {
      trainer::placeBenchNet(ln, "cpu", "auto", /*fold=*/true).take();  // as a loaded checkpoint runs
    }
    trainer::InferOptions io;
    io.imgsz = o->imgsz;
    io.decode.conf = 0.25;

    std::string input;
    const double network_before_ms = networkAloneMs(ln, source, o->imgsz, o->iters, input);

    auto runMode = [&](Mode mode) { return runPredictMode(mode, ln, source, cam, io, tmp, o->frames, o->live_fps, o->idle_io, !o->no_fresh); };
    runMode(Mode::PosesOnly);  // warm-up: the first frames pay for allocations and the decoder's start
    const ModeResult sequential = runMode(Mode::Sequential), poses = runMode(Mode::PosesOnly), annotated = runMode(Mode::Annotated),
                     live = runMode(Mode::Live);
    // The network alone again after the modes: the host's speed drifts over a run, and the ratios below compare
    // the modes with the mean of both measurements, not with whichever end happened to be faster.
    const double network_after_ms = networkAloneMs(ln, source, o->imgsz, o->iters, input);
    const double network_ms = 0.5 * (network_before_ms + network_after_ms);

    nlohmann::ordered_json j;
    j["bench"] = "predict";
    j["source"] = o->source.empty() ? "rendered woodToy clip" : o->source;
    j["size"] = std::to_string(cam.width) + "x" + std::to_string(cam.height);
    j["imgsz"] = o->imgsz;
    j["input"] = input;
    j["threads"] = trainer::torchThreads();
    j["cv_threads"] = cv::getNumThreads();
    const char* wait = std::getenv("OMP_WAIT_POLICY");
    j["omp_wait_policy"] = wait ? wait : "default";
    const char* spin = std::getenv("GOMP_SPINCOUNT");
    j["gomp_spincount"] = spin ? spin : "default";
    j["idle_io"] = o->idle_io;
    j["fresh"] = !o->no_fresh;  // the live mode's policy (StreamOptions::fresh)
    j["network_ms"] = network_ms;  // the network alone (bench infer's figure): the mean of before and after the modes
    j["network_before_ms"] = network_before_ms;
    j["network_after_ms"] = network_after_ms;
    j["sequential"] = modeJson(sequential);  // annotated, on one thread: the stage split adds up
    j["poses_only"] = modeJson(poses);        // pipelined from here on
    j["annotated"] = modeJson(annotated);
    j["live"] = modeJson(live);  // the clip read as a camera: latency is the camera's
    j["live_latency_over_network"] = j["live"]["latency_ms"].get<double>() / network_ms;  // issue 44: <= 1.5 (+ decode)
    const double rate = 1000.0 / network_ms;
    j["poses_only_fps_over_network_rate"] = j["poses_only"]["fps"].get<double>() / rate;  // issue 44's target: >= 0.9
    j["annotated_fps_over_poses_only"] = j["annotated"]["fps"].get<double>() / j["poses_only"]["fps"].get<double>();  // >= 0.7
    if (o->json) {
      std::cout << j.dump(2) << "\n";
      return;
    }
    printBenchPredict(j, live);
  });
}

}  // namespace yk6d::app
