// Resident memory of this process, for the soak benchmarks (bench generate --frames, bench train).
#pragma once

#include <unistd.h>

#include <cstdint>
#include <fstream>

namespace yk6d {

// Resident set size in bytes (Linux /proc/self/statm), or 0 where it cannot be read.
inline std::int64_t residentBytes() {
  std::ifstream in("/proc/self/statm");
  std::int64_t pages_total = 0, pages_resident = 0;
  if (!(in >> pages_total >> pages_resident)) return 0;
  return pages_resident * static_cast<std::int64_t>(::sysconf(_SC_PAGESIZE));
}

// Resident memory after the first `after_images` images and at the end; growth is the relative change.
struct MemoryTrace {
  std::int64_t after_images = 1000;
  std::int64_t rss_at_mark = 0, rss_end = 0, rss_peak = 0;  // bytes
  void sample(std::int64_t images_done) {
    const std::int64_t now = residentBytes();
    if (rss_at_mark == 0 && images_done >= after_images) rss_at_mark = now;
    if (now > rss_peak) rss_peak = now;
    rss_end = now;
  }
  double growth() const { return rss_at_mark > 0 ? static_cast<double>(rss_end - rss_at_mark) / static_cast<double>(rss_at_mark) : 0.0; }
};

}  // namespace yk6d
