// Progress bar on stderr with rate and ETA, safe to tick from several threads. On a terminal it redraws one
// line (at most 10 times a second); in logs it prints a line every 10% or 30 s.
#pragma once

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <mutex>
#include <string>

namespace yk6d {

class ProgressBar {
 public:
  ProgressBar(std::string label, std::int64_t total, std::string unit = "it")
      : label_(std::move(label)), unit_(std::move(unit)), total_(total), tty_(isatty(STDERR_FILENO) != 0),
        start_(Clock::now()), last_draw_(start_) {}

  void tick(std::int64_t n = 1) {
    const std::int64_t done = done_.fetch_add(n) + n;
    const auto now = Clock::now();
    std::unique_lock<std::mutex> lock(mu_, std::try_to_lock);
    if (!lock.owns_lock()) return;
    const double since = seconds(last_draw_, now);
    const bool decile = total_ > 0 && done * 10 / total_ != last_decile_;
    if ((tty_ && since >= 0.1) || (!tty_ && (decile || since >= 30.0)) || done == total_) {
      last_draw_ = now;
      if (total_ > 0) last_decile_ = done * 10 / total_;
      draw(done, now, false);
    }
  }

  // Final line with the totals.
  void finish() {
    std::lock_guard<std::mutex> lock(mu_);
    if (!tty_ && last_drawn_ == done_.load()) return;  // that line is already in the log
    draw(done_.load(), Clock::now(), true);
  }

  // Text shown after the ETA (losses, say); thread-safe.
  void setSuffix(std::string s) {
    std::lock_guard<std::mutex> lock(mu_);
    suffix_ = std::move(s);
  }

  double elapsed() const { return seconds(start_, Clock::now()); }
  std::int64_t done() const { return done_.load(); }

 private:
  using Clock = std::chrono::steady_clock;
  static double seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }
  static std::string hms(double s) {
    if (!(s >= 0) || s > 1e7) return "?";
    char buf[32];
    const long t = static_cast<long>(s + 0.5);
    if (t >= 3600) std::snprintf(buf, sizeof buf, "%ld:%02ld:%02ld", t / 3600, (t / 60) % 60, t % 60);
    else std::snprintf(buf, sizeof buf, "%ld:%02ld", t / 60, t % 60);
    return buf;
  }
  void draw(std::int64_t done, Clock::time_point now, bool final) {
    last_drawn_ = done;
    const double el = seconds(start_, now);
    const double rate = el > 0 ? done / el : 0.0;
    const double frac = total_ > 0 ? static_cast<double>(done) / total_ : 0.0;
    constexpr int kWidth = 24;
    std::string bar(kWidth, ' ');
    for (int i = 0; i < static_cast<int>(frac * kWidth + 1e-9) && i < kWidth; ++i) bar[i] = '#';
    const std::string eta = rate > 0 && total_ > 0 ? hms((total_ - done) / rate) : "?";
    std::fprintf(stderr, "%s%s [%s] %lld/%lld %3.0f%%  %.2f %s/s  %s  ETA %s%s%s%s", tty_ ? "\r" : "", label_.c_str(), bar.c_str(),
                 static_cast<long long>(done), static_cast<long long>(total_), 100.0 * frac, rate, unit_.c_str(),
                 hms(el).c_str(), final ? "0:00" : eta.c_str(), suffix_.empty() ? "" : "  ", suffix_.c_str(),
                 (tty_ && !final) ? "\x1b[K" : "\n");
    std::fflush(stderr);
  }

  std::string label_, unit_, suffix_;
  std::int64_t total_;
  bool tty_;
  Clock::time_point start_;
  Clock::time_point last_draw_;
  std::int64_t last_decile_ = 0;
  std::int64_t last_drawn_ = -1;
  std::atomic<std::int64_t> done_{0};
  mutable std::mutex mu_;
};

}  // namespace yk6d
