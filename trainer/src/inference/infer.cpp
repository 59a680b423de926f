// Running a trained network on BOP splits, image files, videos and cameras (decoding: src/network/data.cpp).
#include "yk6d/trainer/inference/infer.hpp"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <numeric>
#include <optional>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <nlohmann/json.hpp>

#include "yk6d/core/progress.hpp"
#include "yk6d/core/thread_nice.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/viz/overlay.hpp"
#include "yk6d/viz/video.hpp"

namespace fs = std::filesystem;

namespace yk6d::trainer {

// ------------------------------------------------------------------------------------------------ running

Result<int> runInputSize(const LoadedNet& net, int requested, std::optional<bool> rect) {
  const int imgsz = requested > 0 ? requested : net.meta.imgsz;
  if (imgsz % kMaxStride != 0 || imgsz < 64)
    return makeError("--imgsz " + std::to_string(imgsz) + ": must be a multiple of 32, at least 64");
  if (net.onnx && imgsz != net.meta.imgsz)
    return makeError("--imgsz " + std::to_string(imgsz) + ": this ONNX export has a static input of " + std::to_string(net.meta.imgsz) +
                     " (export again with --imgsz)");
  if (net.onnx && rect.value_or(false))
    return makeError("rect letterbox: an ONNX export has a static imgsz x imgsz input (run the .pt checkpoint for rect)");
  return imgsz;
}

namespace {

// Input size and decoding settings for a run; creates its overlay folder.
Result<std::pair<int, DecodeOptions>> prepareRun(const LoadedNet& net, const InferOptions& opts) {
  auto imgsz = runInputSize(net, opts.imgsz, opts.rect);
  if (!imgsz) return Error{imgsz.error()};
  DecodeOptions dopts = opts.decode;
  dopts.coding = net.meta.coding;
  if (!opts.overlay_dir.empty()) {
    std::error_code ec;
    fs::create_directories(opts.overlay_dir, ec);
    if (ec) return makeError(opts.overlay_dir, "cannot create folder: " + ec.message());
  }
  return std::pair<int, DecodeOptions>{imgsz.value(), dopts};
}

void drawDetections(cv::Mat& img, const geometry::PinholeCamera& cam, const std::vector<Detection>& dets, const ObjectTable& objects) {
  for (const auto& d : dets) {
    if (d.cls < 0 || d.cls >= static_cast<int>(objects.objects.size())) continue;
    const auto& o = objects.objects[static_cast<size_t>(d.cls)];
    viz::drawBox3d(img, cam, d.pose, o.box, {255, 0, 255}, 2);
    viz::drawAxes(img, cam, d.pose, 0.5 * o.box.size().minCoeff());
    char buf[96];
    std::snprintf(buf, sizeof buf, "%s %.2f  z %.3f m", o.name.c_str(), d.score, d.pose.t_m2c.z());
    cv::putText(img, buf, cv::Point(static_cast<int>(d.box.x()), std::max(14, static_cast<int>(d.box.y()) - 5)), cv::FONT_HERSHEY_SIMPLEX, 0.5,
                {255, 0, 255}, 1, cv::LINE_AA);
  }
}

struct Pending {
  cv::Mat bgr;
  geometry::PinholeCamera cam;
  int scene_id = 0, im_id = 0;
  std::string path;
  std::vector<generator::bop::GtInstance> gt;
};

// Forward + decode for a group of images; `stages` (may be null) gets the letterbox, network and heads' decode.
std::vector<std::vector<Detection>> runGroup(LoadedNet& net, const std::vector<Pending>& group, int imgsz, bool rect,
                                             const DecodeOptions& dopts, double& seconds, StageSeconds* stages = nullptr) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  std::vector<torch::Tensor> images;
  std::vector<cv::Size> sizes;
  for (const auto& p : group) sizes.push_back(p.bgr.size());
  const std::vector<geometry::Letterbox> lbs = batchLetterboxes(sizes, imgsz, rect && !net.onnx);  // ONNX: static square
  std::vector<geometry::PinholeCamera> cams;
  for (size_t i = 0; i < group.size(); ++i) {
    const auto& p = group[i];
    const auto& lb = lbs[i];
    cams.push_back(p.cam);
    images.push_back(imageTensor(p.bgr, lb));
  }
  torch::NoGradGuard ng;
  const torch::Tensor x = torch::stack(images);
  const auto t1 = Clock::now();
  const HeadOutput out = net.forward(x);
  const auto t2 = Clock::now();
  auto dets = decode(out, lbs, cams, net.meta.objects, dopts);
  const auto t3 = Clock::now();
  seconds = std::chrono::duration<double>(t3 - t0).count();
  if (stages) {
    stages->letterbox = std::chrono::duration<double>(t1 - t0).count();
    stages->network = std::chrono::duration<double>(t2 - t1).count();
    stages->heads = std::chrono::duration<double>(t3 - t2).count();
  }
  return dets;
}

}  // namespace

Result<std::vector<eval::PoseEstimate>> predictBop(LoadedNet& net, const std::string& dataset_dir, const std::string& split,
                                             const InferOptions& opts) {
  auto split_dir = eval::findSplit(dataset_dir, split);
  if (!split_dir) return Error{split_dir.error()};
  auto reader = generator::bop::Reader::open(split_dir.value());
  if (!reader) return Error{reader.error()};
  auto run = prepareRun(net, opts);
  if (!run) return Error{run.error()};
  const auto [imgsz, dopts] = run.value();
  std::vector<generator::bop::ImageGt> all;
  for (int sid : reader.value().sceneIds()) {
    auto s = reader.value().scene(sid);
    if (!s) return Error{s.error()};
    for (auto& im : s.value())
      if (opts.images.empty() || std::find(opts.images.begin(), opts.images.end(), std::make_pair(im.scene_id, im.im_id)) != opts.images.end())
        all.push_back(std::move(im));
  }
  if (all.empty()) return makeError(split_dir.value(), "none of the listed images is in this split");
  if (const std::string w = generator::bop::cameraFallbackWarning(split_dir.value(), all); !w.empty()) std::fprintf(stderr, "%s\n", w.c_str());
  std::vector<eval::PoseEstimate> est;
  ProgressBar bar("predict", static_cast<std::int64_t>(all.size()), "img");
  int overlays = 0;
  // Groups of up to opts.batch consecutive images of one size: a rect input then depends on its own image only
  // (batchLetterboxes pads a mixed group to its largest member).
  const size_t batch = static_cast<size_t>(std::max(1, opts.batch));
  std::vector<Pending> group;
  std::optional<Pending> carry;  // the image that did not fit the group before it: it starts the next one
  for (size_t n = 0; n <= all.size(); ++n) {
    if (n < all.size()) {
      Pending p;
      p.bgr = cv::imread(all[n].rgb_path, cv::IMREAD_COLOR);
      if (p.bgr.empty()) return makeError(all[n].rgb_path, "cannot read image");
      p.cam = all[n].camera;
      p.cam.width = p.bgr.cols;
      p.cam.height = p.bgr.rows;
      p.scene_id = all[n].scene_id;
      p.im_id = all[n].im_id;
      p.gt = all[n].instances;
      const bool fits = group.empty() || (group.size() < batch && group.front().bgr.size() == p.bgr.size());
      if (fits) {
        group.push_back(std::move(p));
        continue;
      }
      carry = std::move(p);
    }
    if (group.empty()) break;
    double secs = 0;
    const auto dets = runGroup(net, group, imgsz, opts.rect.value_or(net.meta.rect), dopts, secs);
    for (size_t j = 0; j < group.size(); ++j) {
      for (const auto& d : dets[j]) {
        eval::PoseEstimate e;
        e.scene_id = group[j].scene_id;
        e.im_id = group[j].im_id;
        e.obj_id = d.obj_id;
        e.score = d.score;
        e.pose = d.pose;
        e.time_s = secs / static_cast<double>(group.size());
        est.push_back(e);
      }
      if (!opts.overlay_dir.empty() && overlays < opts.max_overlays) {
        cv::Mat img = group[j].bgr.clone();
        for (const auto& g : group[j].gt) {
          const int c = net.meta.objects.classOf(g.obj_id);
          if (c >= 0) viz::drawBox3d(img, group[j].cam, g.pose, net.meta.objects.objects[static_cast<size_t>(c)].box, {0, 200, 0}, 1);
        }
        drawDetections(img, group[j].cam, detectionsToDraw(dets[j], 0.25), net.meta.objects);
        char name[64];
        std::snprintf(name, sizeof name, "%06d_%06d.jpg", group[j].scene_id, group[j].im_id);
        cv::imwrite((fs::path(opts.overlay_dir) / name).string(), img);
        ++overlays;
      }
    }
    bar.tick(static_cast<std::int64_t>(group.size()));
    group.clear();
    if (carry) {
      group.push_back(std::move(*carry));
      carry.reset();
    }
  }
  bar.finish();
  return est;
}

namespace {

// One image with a run's settings already checked (prepareRun): what predictImage, predictImages and
// predictStream share, so a video does not re-check its options on every frame.
Result<std::vector<Detection>> predictPrepared(LoadedNet& net, const cv::Mat& bgr, const geometry::PinholeCamera& camera, int imgsz, bool rect,
                                               const DecodeOptions& dopts, double* seconds, StageSeconds* stages = nullptr) {
  if (bgr.empty() || bgr.depth() != CV_8U || bgr.channels() != 3) return makeError("predict: need an 8-bit, 3-channel BGR image");
  Pending p;
  p.bgr = bgr;
  p.cam = (bgr.cols == camera.width && bgr.rows == camera.height) ? camera : camera.resized(bgr.cols, bgr.rows);
  double secs = 0;
  auto dets = runGroup(net, {p}, imgsz, rect, dopts, secs, stages);
  if (seconds) *seconds = secs;
  return std::move(dets[0]);
}

}  // namespace

Result<std::vector<Detection>> predictImage(LoadedNet& net, const cv::Mat& bgr, const geometry::PinholeCamera& camera,
                                            const InferOptions& opts, double* seconds) {
  auto run = prepareRun(net, opts);
  if (!run) return Error{run.error()};
  return predictPrepared(net, bgr, camera, run->first, opts.rect.value_or(net.meta.rect), run->second, seconds);
}

void drawPredictions(cv::Mat& bgr, const geometry::PinholeCamera& camera, const std::vector<Detection>& dets, const ObjectTable& objects) {
  const geometry::PinholeCamera cam = (bgr.cols == camera.width && bgr.rows == camera.height) ? camera : camera.resized(bgr.cols, bgr.rows);
  drawDetections(bgr, cam, dets, objects);
}

Result<std::vector<std::vector<Detection>>> predictImages(LoadedNet& net, const std::vector<std::string>& images,
                                                         const geometry::PinholeCamera& camera, const InferOptions& opts) {
  auto run = prepareRun(net, opts);  // checks the options and makes the overlay folder once
  if (!run) return Error{run.error()};
  std::vector<std::vector<Detection>> all;
  for (const auto& path : images) {
    const cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
    if (bgr.empty()) return makeError(path, "cannot read image");
    auto dets = predictPrepared(net, bgr, camera, run->first, opts.rect.value_or(net.meta.rect), run->second, nullptr);
    if (!dets) return makeError(path, dets.error());
    if (!opts.overlay_dir.empty()) {
      cv::Mat img = bgr.clone();
      drawPredictions(img, camera, dets.value(), net.meta.objects);
      const std::string out = (fs::path(opts.overlay_dir) / (fs::path(path).stem().string() + ".jpg")).string();
      if (!cv::imwrite(out, img)) return makeError(out, "cannot write overlay");
    }
    all.push_back(std::move(dets.value()));
  }
  return all;
}

bool isCameraIndex(const std::string& source) {
  return !source.empty() && source.size() <= 4 &&
         std::all_of(source.begin(), source.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
}

bool isVideoSource(const std::string& source) {
  if (isCameraIndex(source)) return true;
  std::string ext = fs::path(source).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  for (const char* e : {".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv"})
    if (ext == e) return true;
  return false;
}

namespace {

nlohmann::ordered_json detectionJson(const Detection& d, const ObjectTable& objects) {
  nlohmann::ordered_json R = nlohmann::ordered_json::array(), t = nlohmann::ordered_json::array();
  for (int k = 0; k < 9; ++k) R.push_back(d.pose.R_m2c(k / 3, k % 3));
  for (int k = 0; k < 3; ++k) t.push_back(d.pose.t_m2c[k]);
  nlohmann::ordered_json j;
  j["obj_id"] = d.obj_id;
  j["name"] = objects.objects.at(static_cast<size_t>(d.cls)).name;
  j["score"] = d.score;
  j["R_m2c"] = R;
  j["t_m2c"] = t;
  j["box_xyxy"] = {d.box[0], d.box[1], d.box[2], d.box[3]};
  return j;
}

}  // namespace

namespace {

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// The reader: frames from the source on their own thread (pipelined) or on the caller's. A file fills a bounded
// queue (nothing dropped; decoding overlaps the network). A live source keeps only its newest frame: one that
// the network has not taken by the time the next arrives is dropped, so a pose is never more than a frame old.
class FrameReader {
 public:
  // idle: the thread under SCHED_IDLE (a file only: a camera's frame is read the moment it arrives). fresh: a
  // live source's stale frame waits for its successor (StreamOptions::fresh).
  FrameReader(FrameSource src, bool threaded, bool idle, bool fresh) : src_(std::move(src)), threaded_(threaded), fresh_(fresh) {
    if (threaded_)
      thread_ = std::thread([this, idle] {
        if (idle && !src_.live) setThisThreadIdle();
        run();
      });
  }
  ~FrameReader() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    if (thread_.joinable()) thread_.join();
  }
  // The next frame, when it was read, and how many frames were dropped before it; false at the end.
  bool next(cv::Mat& frame, Clock::time_point& read_at, double& read_s, std::int64_t& dropped) {
    if (!threaded_) {  // sequential: read now
      const auto t = Clock::now();
      if (!src_.read(frame) || frame.empty()) return false;
      read_at = Clock::now();  // the frame is in
      read_s = std::chrono::duration<double>(read_at - t).count();
      dropped = 0;
      return true;
    }
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return !queue_.empty() || ended_; });
    if (src_.live && fresh_ && !queue_.empty() && period_ > 0) {
      // The network is free and the newest frame is over half a period old: its successor is due in less than
      // half a period, and a pose of it comes out sooner after its frame. A camera that stalls costs a period.
      const double age = std::chrono::duration<double>(Clock::now() - queue_.front().read_at).count();
      if (age > 0.5 * period_) {
        const std::int64_t seen = arrivals_;
        cv_.wait_for(lock, std::chrono::duration<double>(period_), [&] { return arrivals_ != seen || ended_ || stop_; });
      }
    }
    if (queue_.empty()) return false;
    Item it = std::move(queue_.front());
    queue_.pop_front();
    frame = std::move(it.frame);
    read_at = it.read_at;
    read_s = it.read_s;
    dropped = dropped_ - reported_;
    reported_ = dropped_;
    lock.unlock();
    cv_.notify_all();
    return true;
  }
  std::int64_t dropped() {
    std::lock_guard<std::mutex> lock(mu_);
    return dropped_;
  }

 private:
  struct Item {
    cv::Mat frame;
    Clock::time_point read_at;
    double read_s = 0;
  };
  void run() {
    for (;;) {
      Item it;
      const auto t = Clock::now();
      const bool ok = src_.read(it.frame) && !it.frame.empty();
      it.read_at = Clock::now();  // the frame is in (a camera's read waits for it)
      it.read_s = std::chrono::duration<double>(it.read_at - t).count();
      std::unique_lock<std::mutex> lock(mu_);
      if (stop_) return;
      if (!ok) {
        ended_ = true;
        lock.unlock();
        cv_.notify_all();
        return;
      }
      if (src_.live) {
        dropped_ += static_cast<std::int64_t>(queue_.size());  // not taken in time: only the newest counts
        queue_.clear();
        if (arrivals_ > 0) {  // the camera's period: a running mean of the gaps between its frames
          const double gap = std::chrono::duration<double>(it.read_at - last_arrival_).count();
          period_ = period_ > 0 ? 0.8 * period_ + 0.2 * gap : gap;
        }
        last_arrival_ = it.read_at;
        ++arrivals_;
      } else {
        cv_.wait(lock, [&] { return queue_.size() < kDepth || stop_; });
        if (stop_) return;
      }
      queue_.push_back(std::move(it));
      lock.unlock();
      cv_.notify_all();
    }
  }
  static constexpr size_t kDepth = 4;  // frames decoded ahead of the network
  FrameSource src_;
  bool threaded_, fresh_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Item> queue_;
  bool ended_ = false, stop_ = false;
  std::int64_t dropped_ = 0, reported_ = 0;
  std::int64_t arrivals_ = 0;       // a live source's frames so far
  Clock::time_point last_arrival_;  // when its last one came
  double period_ = 0;               // s between its frames (0 until two came)
  std::thread thread_;
};

// The outputs of a stream, written under ".partial" names and renamed by finish(): the annotated video and
// the JSON lines, frame by frame in order.
class StreamOutputs {
 public:
  StreamOutputs(const StreamOptions& so, const geometry::PinholeCamera& camera, const ObjectTable& objects, double conf, double fps)
      : so_(so), camera_(camera), objects_(objects), conf_(conf), fps_(fps) {
    // The temporary video keeps its extension: OpenCV picks the container from it.
    const fs::path vpath(so.video_out);
    video_tmp_ = (vpath.parent_path() / (vpath.stem().string() + ".partial" + vpath.extension().string())).string();
    jsonl_tmp_ = so.jsonl_out + ".partial";
  }
  Result<bool> open() {
    if (!so_.jsonl_out.empty()) {
      jsonl_.open(jsonl_tmp_);
      if (!jsonl_) return makeError(jsonl_tmp_, "cannot write");
    }
    return true;
  }
  Result<bool> write(const cv::Mat& frame, StreamFrame& f) {
    if (!so_.video_out.empty()) {
      auto t = Clock::now();
      if (!writer_.isOpened()) {
        const bool mp4 = fs::path(so_.video_out).extension() == ".mp4";
        const int fourcc = mp4 ? cv::VideoWriter::fourcc('m', 'p', '4', 'v') : cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
        if (!writer_.open(video_tmp_, fourcc, fps_, frame.size()))
          return makeError(so_.video_out, mp4 ? "cannot write an mp4v video (try a .avi name: MJPG)" : "cannot write an MJPG video here");
      }
      cv::Mat img = frame;
      if (so_.draw) {
        img = frame.clone();
        drawPredictions(img, camera_, detectionsToDraw(f.dets, conf_), objects_);
      }
      f.stages.draw = secondsSince(t);
      t = Clock::now();
      writer_.write(img);
      f.stages.encode = secondsSince(t);
    }
    const auto t_json = Clock::now();
    if (jsonl_.is_open()) {
      nlohmann::ordered_json j;
      j["frame"] = f.index;
      j["time_s"] = f.seconds;
      j["poses"] = nlohmann::ordered_json::array();
      for (const auto& d : f.dets) j["poses"].push_back(detectionJson(d, objects_));
      jsonl_ << j.dump() << "\n";
      jsonl_.flush();
      if (!jsonl_) return makeError(jsonl_tmp_, "write failed");
    }
    f.stages.json = secondsSince(t_json);
    return true;
  }
  Result<bool> finish() {
    writer_.release();
    if (jsonl_.is_open()) {
      jsonl_.close();
      std::error_code ec;
      fs::rename(jsonl_tmp_, so_.jsonl_out, ec);
      if (ec) return makeError(so_.jsonl_out, "cannot rename from .partial: " + ec.message());
    }
    if (!so_.video_out.empty() && fs::exists(video_tmp_)) {
      std::error_code ec;
      fs::rename(video_tmp_, so_.video_out, ec);
      if (ec) return makeError(so_.video_out, "cannot rename from .partial: " + ec.message());
    }
    return true;
  }

 private:
  const StreamOptions& so_;
  geometry::PinholeCamera camera_;
  const ObjectTable& objects_;
  double conf_, fps_;
  std::string video_tmp_, jsonl_tmp_;
  std::ofstream jsonl_;
  cv::VideoWriter writer_;
};

}  // namespace

Result<std::int64_t> predictFrames(LoadedNet& net, const FrameSource& source, const std::string& name, const geometry::PinholeCamera& camera,
                                   const InferOptions& opts, const StreamOptions& stream,
                                   const std::function<void(const StreamFrame&)>& on_frame) {
  auto run = prepareRun(net, opts);
  if (!run) return Error{run.error()};
  StreamOutputs out(stream, camera, net.meta.objects, opts.decode.conf, source.fps > 0 && source.fps < 1000 ? source.fps : 30);
  if (auto r = out.open(); !r) return Error{r.error()};
  // The writer: drawing, encoding and the JSON line on their own thread, in frame order, beside the network.
  struct Done {
    cv::Mat frame;
    StreamFrame f;
  };
  std::mutex mu;
  std::condition_variable cv;
  std::deque<Done> done;
  bool closing = false;
  std::optional<Error> write_error;
  auto writeOne = [&](Done& d) -> bool {
    if (auto r = out.write(d.frame, d.f); !r) {
      write_error = Error{r.error()};
      return false;
    }
    if (on_frame) on_frame(d.f);
    return true;
  };
  std::thread writer;
  if (stream.pipeline)
    writer = std::thread([&] {
      if (stream.idle_io) setThisThreadIdle();
      for (;;) {
        std::unique_lock<std::mutex> lock(mu);
        cv.wait(lock, [&] { return !done.empty() || closing; });
        if (done.empty()) return;
        Done d = std::move(done.front());
        done.pop_front();
        lock.unlock();
        cv.notify_all();
        const bool ok = writeOne(d);
        if (!ok) {
          std::lock_guard<std::mutex> g(mu);
          closing = true;
          done.clear();
          cv.notify_all();
          return;
        }
      }
    });
  auto stopWriter = [&] {
    if (!writer.joinable()) return;
    {
      std::lock_guard<std::mutex> lock(mu);
      closing = true;
    }
    cv.notify_all();
    writer.join();
  };
  std::int64_t n = 0;
  std::optional<Error> error;
  {
    FrameReader reader(source, stream.pipeline, stream.idle_io, stream.fresh);
    cv::Mat frame;
    while ((stream.max_frames <= 0 || n < stream.max_frames) && !(stream.stop && stream.stop())) {
      Clock::time_point read_at;
      StreamFrame f;
      if (!reader.next(frame, read_at, f.stages.read, f.dropped)) break;
      if (frame.channels() != 3) cv::cvtColor(frame, frame, frame.channels() == 4 ? cv::COLOR_BGRA2BGR : cv::COLOR_GRAY2BGR);
      f.index = n;
      auto dets = predictPrepared(net, frame, camera, run->first, opts.rect.value_or(net.meta.rect), run->second, &f.seconds, &f.stages);
      if (!dets) {
        error = makeError(name, "frame " + std::to_string(n) + ": " + dets.error());
        break;
      }
      f.dets = std::move(dets.value());
      f.latency = secondsSince(read_at);  // frame in (read returned) -> pose out
      ++n;
      Done d{stream.video_out.empty() ? cv::Mat() : frame.clone(), std::move(f)};
      if (!stream.pipeline) {
        if (!writeOne(d)) break;
        continue;
      }
      std::unique_lock<std::mutex> lock(mu);
      cv.wait(lock, [&] { return done.size() < 4 || closing; });  // the writer at most 4 frames behind
      if (closing) break;                                           // it failed
      done.push_back(std::move(d));
      lock.unlock();
      cv.notify_all();
    }
  }
  stopWriter();
  if (write_error) return *write_error;
  if (error) return *error;
  if (n == 0) return makeError(name, "no frame could be read");
  if (auto r = out.finish(); !r) return Error{r.error()};
  return n;
}

Result<std::int64_t> predictStream(LoadedNet& net, const std::string& source, const geometry::PinholeCamera& camera,
                                   const InferOptions& opts, const StreamOptions& stream,
                                   const std::function<void(const StreamFrame&)>& on_frame) {
  const bool is_camera = isCameraIndex(source);
  if (!is_camera && !fs::exists(source)) return makeError(source, "no such video file");
  auto cap = std::make_shared<cv::VideoCapture>();
  if (!viz::openVideoQuietly(*cap, source, is_camera)) return makeError(source, is_camera ? "cannot open this camera" : "cannot open as a video (OpenCV VideoCapture)");
  FrameSource src;
  src.read = [cap](cv::Mat& frame) { return cap->read(frame); };
  src.live = is_camera;
  src.fps = cap->get(cv::CAP_PROP_FPS);  // cameras often report 0: predictFrames takes 30
  return predictFrames(net, src, source, camera, opts, stream, on_frame);
}

}  // namespace yk6d::trainer
