// yk6d bench render: frames/s and per-stage ms of the renderer on a fixed, representative scene.
#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <cstdlib>
#include <iostream>
#include <random>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "commands.hpp"
#include "scene_util.hpp"
#include "yk6d/core/memory.hpp"
#include "yk6d/core/progress.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/pipeline.hpp"
#include "yk6d/model/assets.hpp"

namespace yk6d::app {

namespace {

struct BenchRenderOpts {
  std::string model = "woodToy";
  int width = 640, height = 480;
  int frames = 400;
  int batch = 8;
  int lights = 3;
  bool background = true;
  std::string bg_mode = "copy";
  bool draw_model = true;
  bool json = false;
};

nlohmann::json benchRender(const BenchRenderOpts& o) {
  // lavapipe sizes its rasteriser thread pool from LP_NUM_THREADS when the device is created.
  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  setenv("LP_NUM_THREADS", std::to_string(cores).c_str(), /*overwrite=*/0);
  const model::Model m = model::loadModelByNameOrPath(o.model).take();
  renderer::Renderer r = renderer::RendererBuilder().maxFramesInFlight(o.batch).build().take();
  const renderer::MeshHandle mh = r.addMesh(m.mesh).take();
  const renderer::TextureHandle bg = uploadBackgroundFile(r, defaultBackgroundPath());
  // The generator's way: the photo is cropped and resized to the frame on CPU threads, then copied in.
  cv::Mat bg_bgr = cv::imread(defaultBackgroundPath(), cv::IMREAD_COLOR), bg_rgba;
  cv::resize(bg_bgr, bg_bgr, cv::Size(o.width, o.height), 0, 0, cv::INTER_AREA);
  cv::cvtColor(bg_bgr, bg_rgba, cv::COLOR_BGR2RGBA);
  // A fixed stream of random poses: the object fills 10-40% of the image height.
  std::mt19937 rng(0);
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> u(0.3, 0.7), dist(2.0, 5.0);
  std::vector<renderer::Frame> frames(static_cast<size_t>(o.batch));
  const geometry::PinholeCamera cam = defaultCamera(o.width, o.height);
  auto fill = [&](renderer::Frame& f) {
    f.camera = cam;
    f.background = o.background && o.bg_mode == "texture" ? bg : renderer::kNoBackground;
    f.background_pixels = o.background && o.bg_mode == "copy" ? bg_rgba.data : nullptr;
    f.lights = defaultLights(o.lights);
    f.instances.resize(o.draw_model ? 1 : 0);
    if (!o.draw_model) return;
    f.instances[0].mesh = mh;
    f.instances[0].pose.R_m2c = Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized().toRotationMatrix();
    f.instances[0].pose.t_m2c = cam.backProject({u(rng) * o.width, u(rng) * o.height}, dist(rng) * m.diameter);
  };
  std::vector<renderer::FrameResult> out;
  for (auto& f : frames) fill(f);
  r.render(frames, out).take();  // warm-up: allocates targets, JITs shaders
  double record = 0, gpu = 0, readback = 0;
  int done = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while (done < o.frames) {
    for (auto& f : frames) fill(f);
    r.render(frames, out).take();
    const auto& t = r.lastTimings();
    record += t.record_ms * t.frames;
    gpu += t.gpu_ms * t.frames;
    readback += t.readback_ms * t.frames;
    done += t.frames;
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  nlohmann::json j;
  j["bench"] = "render";
  j["device"] = r.device().name;
  j["device_type"] = r.device().type;
  j["cores"] = cores;
  j["lp_num_threads"] = std::getenv("LP_NUM_THREADS");
  j["width"] = o.width;
  j["height"] = o.height;
  j["model"] = m.name;
  j["triangles"] = m.mesh.triangleCount();
  j["textured"] = m.textured;
  j["lights"] = o.lights;
  j["background"] = o.background ? o.bg_mode : "none";
  j["frames_per_submit"] = o.batch;
  j["frames"] = done;
  j["fps"] = done / secs;
  j["ms_per_frame"] = {{"record", record / done}, {"gpu", gpu / done}, {"readback", readback / done}, {"total", 1e3 * secs / done}};
  j["readback"] = "rgba8 + depth f32 + ids u16";
  return j;
}

struct BenchGenerateOpts {
  std::int64_t count = 400;
  std::int64_t frames = 0;  // > 0: a soak of this many streamed frames instead (resident memory)
  std::string config;
  std::vector<std::string> overrides;
  bool json = false;
};

// Streams `frames` images in memory, as training consumes them, and traces resident memory: a leak per image
// shows as growth between the 1000th frame and the last.
nlohmann::json soakGenerate(const BenchGenerateOpts& o, const generator::GeneratorConfig& cfg, std::shared_ptr<generator::Generator> gen) {
  using Clock = std::chrono::steady_clock;
  MemoryTrace mem;
  nlohmann::json samples = nlohmann::json::array();
  const std::int64_t every = std::max<std::int64_t>(1, o.frames / 20);
  ProgressBar bar("soak", o.frames, "img");
  const auto t0 = Clock::now();
  std::int64_t done = 0;
  {
    generator::Stream stream(gen, 0, o.frames, cfg.threads);
    while (stream.next()) {
      ++done;
      mem.sample(done);
      if (done % every == 0 || done == 1000) samples.push_back({{"frames", done}, {"rss_mb", mem.rss_end / 1048576.0}, {"heap_mb", heapInUseBytes() / 1048576.0}});
      bar.tick();
    }
  }
  bar.finish();
  const double s = std::chrono::duration<double>(Clock::now() - t0).count();
  if (done != o.frames) throw Failure("bench generate: the stream ended after " + std::to_string(done) + " of " + std::to_string(o.frames) + " frames");
  return {{"bench", "generate_soak"}, {"device", gen->deviceName()}, {"width", cfg.width}, {"height", cfg.height},
          {"frames", done}, {"seconds", s}, {"fps", done / s}, {"rss_mb_at_1000", mem.rss_at_mark / 1048576.0},
          {"rss_mb_end", mem.rss_end / 1048576.0}, {"rss_mb_peak", mem.rss_peak / 1048576.0}, {"growth", mem.growth()},
          {"samples", samples}};
}

nlohmann::json benchGenerate(const BenchGenerateOpts& o) {
  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  setenv("LP_NUM_THREADS", std::to_string(cores).c_str(), /*overwrite=*/0);
  const generator::GeneratorConfig cfg = generator::loadConfig(o.config, o.overrides).take();
  auto gen = std::make_shared<generator::Generator>(generator::Generator::create(cfg, /*seed=*/0).take());
  using Clock = std::chrono::steady_clock;
  auto secs = [](Clock::time_point a) { return std::chrono::duration<double>(Clock::now() - a).count(); };
  gen->generate({0}).take();  // warm-up: shader JIT, background decode
  if (o.frames > 0) return soakGenerate(o, cfg, gen);
  // 1. In-memory stream, as the trainer consumes it.
  auto t0 = Clock::now();
  {
    generator::Stream stream(gen, 0, o.count, cfg.threads);
    while (stream.next()) {
    }
  }
  const double stream_s = secs(t0);
  const auto& st = gen->stats();
  const double n_images = static_cast<double>(st.images.load());
  nlohmann::json stages = {{"render_thread_ms", st.render_us.load() / 1e3 / n_images},
                           {"sampling_and_backgrounds_ms", st.background_us.load() / 1e3 / n_images},
                           {"labels_and_augment_ms", st.finish_us.load() / 1e3 / n_images},
                           {"amodal_renders_per_image", st.amodal_renders.load() / n_images}};
  // 2. BOP files into a temporary folder (removed afterwards).
  char tmpl[] = "/tmp/yk6d-bench-XXXXXX";
  if (!mkdtemp(tmpl)) throw Failure("bench generate: cannot create a temporary folder in /tmp");
  const std::string dir = tmpl;
  const auto writer = gen->createWriter(dir).take();
  std::vector<std::int64_t> idx(static_cast<size_t>(o.count));
  for (std::int64_t i = 0; i < o.count; ++i) idx[static_cast<size_t>(i)] = i;
  t0 = Clock::now();
  auto r = generator::runPipeline(*gen, idx, cfg.threads, [&](generator::Sample&& s) { return writer.write(s); });
  const double bop_s = secs(t0);
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  std::move(r).take();
  nlohmann::json j;
  j["bench"] = "generate";
  j["device"] = gen->deviceName();
  j["cores"] = cores;
  j["width"] = cfg.width;
  j["height"] = cfg.height;
  j["targets_per_image"] = gen->config().targets_per_image;  // resolved (0 = automatic)
  j["distractors_per_image"] = cfg.distractors_per_image;
  j["objects"] = cfg.objects;
  j["images"] = o.count;
  j["stream_fps"] = o.count / stream_s;
  j["stream_ms_per_image"] = stages;
  j["bop_fps"] = o.count / bop_s;
  j["bop_format"] = cfg.jpeg_quality > 0 ? "rgb jpg q" + std::to_string(cfg.jpeg_quality) + ", depth/mask png" : "rgb/depth/mask png";
  return j;
}

}  // namespace

void registerBench(CLI::App& app) {
  auto* bench = app.add_subcommand("bench", "Benchmarks (JSON with --json)");
  bench->require_subcommand(1);
  auto* render = bench->add_subcommand("render", "Renderer frames/s and per-stage ms: one textured model over a background");
  auto o = std::make_shared<BenchRenderOpts>();
  render->add_option("--model", o->model, "Model file or bundled name")->capture_default_str();
  render->add_option("--width", o->width, "Image width")->capture_default_str()->check(CLI::PositiveNumber);
  render->add_option("--height", o->height, "Image height")->capture_default_str()->check(CLI::PositiveNumber);
  render->add_option("--frames", o->frames, "Frames to time (after a warm-up batch)")->capture_default_str()->check(CLI::PositiveNumber);
  render->add_option("--batch", o->batch, "Frames per submission")->capture_default_str()->check(CLI::Range(1, 64));
  render->add_option("--lights", o->lights, "Point lights (1-4)")->capture_default_str()->check(CLI::Range(1, 4));
  render->add_flag("!--no-model", o->draw_model, "Draw no model (measures clears, background and readback alone)");
  render->add_flag("!--no-background", o->background, "Clear colour instead of a background photo");
  render->add_option("--background-mode", o->bg_mode, "copy: frame-sized pixels copied in; texture: photo sampled by a shader")
      ->capture_default_str()->check(CLI::IsMember({"copy", "texture"}));
  render->add_flag("--json", o->json, "Print JSON only");
  registerBenchInfer(*bench);
  registerBenchData(*bench);
  registerBenchTrain(*bench);
  registerBenchPredict(*bench);
  auto* gen = bench->add_subcommand("generate", "Generator images/s: in-memory stream and BOP writing (temporary folder)");
  auto og = std::make_shared<BenchGenerateOpts>();
  gen->add_option("--count", og->count, "Images per measurement")->capture_default_str()->check(CLI::PositiveNumber);
  gen->add_option("--frames", og->frames, "Soak instead: stream this many frames and report resident memory at 1000 and at the end")
      ->check(CLI::PositiveNumber);
  gen->add_option("--config", og->config, "Generator YAML (default: configs/generate.yaml)");
  gen->add_option("overrides", og->overrides, "key=value config overrides");
  gen->add_flag("--json", og->json, "Print JSON only");
  gen->callback([og]() {
    const nlohmann::json j = benchGenerate(*og);
    if (og->json) {
      std::cout << j.dump(2) << "\n";
      return;
    }
    if (og->frames > 0) {
      std::printf("soak: %lld frames at %.1f img/s; resident memory %.0f MB at 1000 frames, %.0f MB at the end (%+.2f%%), peak %.0f MB\n",
                  static_cast<long long>(j["frames"].get<std::int64_t>()), j["fps"].get<double>(), j["rss_mb_at_1000"].get<double>(),
                  j["rss_mb_end"].get<double>(), 100 * j["growth"].get<double>(), j["rss_mb_peak"].get<double>());
      return;
    }
    std::printf("generate %dx%d, %d target + %d distractors, on %s (%u cores): stream %.1f img/s, BOP writing %.1f img/s\n",
                j["width"].get<int>(), j["height"].get<int>(), j["targets_per_image"].get<int>(), j["distractors_per_image"].get<int>(),
                j["device"].get<std::string>().c_str(), j["cores"].get<unsigned>(), j["stream_fps"].get<double>(), j["bop_fps"].get<double>());
  });
  render->callback([o]() {
    const nlohmann::json j = benchRender(*o);
    if (o->json) {
      std::cout << j.dump(2) << "\n";
      return;
    }
    std::printf("render %dx%d on %s (%u cores): %.1f frames/s  [record %.2f ms, gpu %.2f ms, readback %.2f ms per frame]\n",
                o->width, o->height, j["device"].get<std::string>().c_str(), j["cores"].get<unsigned>(), j["fps"].get<double>(),
                j["ms_per_frame"]["record"].get<double>(), j["ms_per_frame"]["gpu"].get<double>(),
                j["ms_per_frame"]["readback"].get<double>());
  });
}

}  // namespace yk6d::app
