// yk6d predict: poses and 3D boxes on images, videos and cameras (runs/predict/<name>/).
#include <nlohmann/json.hpp>

#include <csignal>
#include <cstdio>
#include <filesystem>

#include "commands.hpp"
#include "yk6d/core/atomic_file.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/trainer/inference/infer.hpp"
#include "yk6d/trainer/inference/threads.hpp"
#include "yk6d/trainer/training/train.hpp"
#include "yk6d/trainer/weights/load_net.hpp"

namespace fs = std::filesystem;

namespace yk6d::app {

volatile std::sig_atomic_t g_interrupted = 0;
extern "C" void onInterrupt(int) { g_interrupted = 1; }

namespace {

// fx,fy,cx,cy,width,height or a BOP camera.json.
geometry::PinholeCamera parseCamera(const std::string& s) { return generator::bop::parseCameraSpec(s).take(); }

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
    std::string weights, camera, model, project = "runs/predict", name = "exp", pose = "head", depth = "sigma";
    std::vector<std::string> sources;
    double conf = -1;  // the checkpoint's calibrated threshold, else 0.25
    int imgsz = 0;
    std::int64_t max_frames = 0;
    bool save_csv = false, square = false, rect = false, no_save = false, no_draw = false, no_fresh = false;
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
  cmd->add_option("--depth", o->depth, "The head pose's depth from sigma (the paper), box (the detection box's size given the rotation) or nearer "
                                       "(the nearer of the two)")
      ->capture_default_str()
      ->check(CLI::IsMember({"sigma", "box", "nearer"}));
  cmd->add_option("--max-frames", o->max_frames, "Videos and cameras: stop after this many frames (0 = the whole video; a camera until Ctrl-C)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--no-save", o->no_save, "Videos and cameras: no annotated video, only the poses (the .jsonl lines)");
  cmd->add_flag("--no-draw", o->no_draw, "Videos and cameras: the video without 3D boxes");
  cmd->add_flag("--no-fresh", o->no_fresh, "Cameras: run the newest frame at once, however old (default: wait for the next one when it is over half a period old)");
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
    io.decode.depth = trainer::parseDepthSource(o->depth).take();
    io.overlay_dir = trainer::newRunDir(o->project, o->name);
    std::vector<eval::PoseEstimate> rows;  // --save-csv
    auto addRows = [&](int scene_id, std::int64_t im_id, const std::vector<trainer::Detection>& dets, double secs) {
      for (const auto& d : dets) {
        eval::PoseEstimate e;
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
      so.fresh = !o->no_fresh;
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
      eval::writeBopResultsCsv(csv, rows).take();
      std::printf("predict: %zu pose(s) in %s (BOP results)\n", rows.size(), csv.c_str());
    }
  });
}

}  // namespace yk6d::app
