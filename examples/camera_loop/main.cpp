// A camera loop on yk6d's C++ API: one thread grabs frames and keeps only the newest, the main thread estimates
// poses on it and prints one JSON line per frame with its latency (frame grabbed -> poses out).
//   camera_loop CHECKPOINT SOURCE FX,FY,CX,CY [MAX_FRAMES]
// SOURCE: a camera index (0 = /dev/video0) or a video file. A camera delivers at its own pace: frames the
// network had no time for are dropped (and counted), and one over half a period old waits for the next, so a
// pose starts from a frame under half a period old. A file is read
// frame by frame, nothing dropped. Start it with OMP_WAIT_POLICY=PASSIVE GOMP_SPINCOUNT=3000 (docs/deploy.md:
// LibTorch's spinning threads otherwise fight the decoder's for the cores, and one frame in ten takes 10-15
// times as long).
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <exception>
#include <fstream>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>

#include <opencv2/videoio.hpp>
#include <yk6d/yk6d.hpp>

namespace {

using Clock = std::chrono::steady_clock;

// The newest frame of a live source, and how many were overwritten before anyone took them.
class LatestFrame {
 public:
  void put(cv::Mat frame) {
    std::lock_guard<std::mutex> lock(mu_);
    if (fresh_) ++dropped_;
    frame_ = std::move(frame);
    const Clock::time_point now = Clock::now();
    if (arrivals_ > 0) {  // the camera's period: a running mean of the gaps between its frames
      const double gap = std::chrono::duration<double>(now - at_).count();
      period_ = period_ > 0 ? 0.8 * period_ + 0.2 * gap : gap;
    }
    at_ = now;
    ++arrivals_;
    fresh_ = true;
    cv_.notify_one();
  }
  void end() {
    std::lock_guard<std::mutex> lock(mu_);
    ended_ = true;
    cv_.notify_one();
  }
  // Waits for a frame not taken yet; false once the source has ended and nothing is left. With `wait_stale`
  // (a camera), a frame over half a period old waits, at most one period, for its successor, which is due within
  // half a period: the pose then starts from a frame under half a period old (docs/deploy.md, the fresh policy;
  // yk6d predict does the same).
  bool take(cv::Mat& frame, Clock::time_point& at, long& dropped, bool wait_stale) {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return fresh_ || ended_; });
    if (!fresh_) return false;
    if (wait_stale && period_ > 0 && std::chrono::duration<double>(Clock::now() - at_).count() > 0.5 * period_) {
      const long seen = arrivals_;
      cv_.wait_for(lock, std::chrono::duration<double>(period_), [&] { return arrivals_ != seen || ended_; });
    }
    frame = std::move(frame_);
    at = at_;
    dropped = dropped_;
    fresh_ = false;
    return true;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  cv::Mat frame_;
  Clock::time_point at_;
  bool fresh_ = false, ended_ = false;
  long dropped_ = 0;
  long arrivals_ = 0;  // frames put so far
  double period_ = 0;  // s between them (0 until two came)
};

bool isIndex(const std::string& s) { return !s.empty() && s.find_first_not_of("0123456789") == std::string::npos; }

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4 && argc != 5) {
    std::fprintf(stderr, "usage: %s CHECKPOINT SOURCE FX,FY,CX,CY [MAX_FRAMES]\n", argv[0]);
    return 2;
  }
  try {
    double fx = 0, fy = 0, cx = 0, cy = 0;
    char c1 = 0, c2 = 0, c3 = 0;
    std::istringstream in(argv[3]);
    if (!(in >> fx >> c1 >> fy >> c2 >> cx >> c3 >> cy) || c1 != ',' || c2 != ',' || c3 != ',') {
      std::fprintf(stderr, "%s: expected FX,FY,CX,CY\n", argv[3]);
      return 2;
    }
    const long max_frames = argc == 5 ? std::stol(argv[4]) : 0;
    const std::string source = argv[2];
    const bool live = isIndex(source);
    if (!live && !std::ifstream(source)) {
      std::fprintf(stderr, "%s: cannot open as a video (no such file)\n", source.c_str());
      return 2;
    }
    cv::VideoCapture cap;
    if (live) cap.open(std::stoi(source), cv::CAP_V4L2);
    else cap.open(source, cv::CAP_FFMPEG);
    if (!cap.isOpened()) {
      std::fprintf(stderr, "%s: cannot open %s\n", source.c_str(), live ? "this camera" : "as a video");
      return 2;
    }
    Eigen::Matrix3d K;
    K << fx, 0, cx, 0, fy, cy, 0, 0, 1;
    auto est = yk6d::PoseEstimator::load(argv[1]);

    // The grabber: a camera overwrites the newest frame; a file waits until the loop took the last one.
    LatestFrame latest;
    std::atomic<bool> stop{false};
    std::atomic<long> taken{0};
    std::thread grabber([&] {
      long read = 0;
      for (cv::Mat f; !stop && cap.read(f) && !f.empty(); ++read) {
        if (!live)
          while (!stop && taken.load() < read) std::this_thread::sleep_for(std::chrono::microseconds(200));
        latest.put(f.clone());
      }
      latest.end();
    });

    long n = 0, dropped = 0;
    double latency_sum = 0;
    cv::Mat frame;
    Clock::time_point grabbed;
    while ((max_frames <= 0 || n < max_frames) && latest.take(frame, grabbed, dropped, /*wait_stale=*/live)) {
      const auto poses = est.estimate(frame, K);
      const double latency_ms = std::chrono::duration<double, std::milli>(Clock::now() - grabbed).count();
      latency_sum += latency_ms;
      std::printf("{\"frame\": %ld, \"latency_ms\": %.2f, \"dropped\": %ld, \"poses\": [", n, latency_ms, dropped);
      for (size_t i = 0; i < poses.size(); ++i) {
        const auto& p = poses[i];
        std::printf("%s{\"obj_id\": %d, \"score\": %.4f, \"t_m2c\": [%.5f, %.5f, %.5f]}", i ? ", " : "", p.obj_id, p.score, p.t_m2c.x(), p.t_m2c.y(),
                    p.t_m2c.z());
      }
      std::printf("]}\n");
      ++n;
      taken = n;
    }
    stop = true;
    grabber.join();
    if (n == 0) {
      std::fprintf(stderr, "%s: no frame could be read\n", source.c_str());
      return 2;
    }
    std::fprintf(stderr, "camera_loop: %ld frame(s), mean latency %.1f ms, %ld dropped\n", n, latency_sum / static_cast<double>(n), dropped);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  }
  return 0;
}
