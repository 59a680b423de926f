// A fresh folder under the system temp dir for one test, removed when the test ends (also after a failed ASSERT).
#pragma once

#include <unistd.h>

#include <gtest/gtest.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <string>
#include <vector>

namespace yk6d::test {

// Paths a test program made under the temp dir, removed when the program exits if every test passed; kept for
// looking at when one failed or YK6D_KEEP_TEST_DATA is set (then named on stderr). ctest runs each test as its own
// process, so a test's checkpoints and datasets (tens of MB each) go when it ends rather than filling the disk
// run after run.
class ScratchPaths {
 public:
  static ScratchPaths& instance() {
    static ScratchPaths paths;  // destroyed at exit, after the tests ran
    return paths;
  }
  void add(const std::filesystem::path& p) {
    std::lock_guard<std::mutex> lock(mutex_);
    paths_.push_back(p);
  }
  ~ScratchPaths() {
    const bool keep = std::getenv("YK6D_KEEP_TEST_DATA") != nullptr || !::testing::UnitTest::GetInstance()->Passed();
    for (const auto& p : paths_) {
      std::error_code ec;
      if (!std::filesystem::exists(p, ec)) continue;
      if (keep) {
        std::fprintf(stderr, "test data kept: %s\n", p.c_str());
      } else {
        std::filesystem::remove_all(p, ec);
      }
    }
  }

 private:
  ScratchPaths() = default;
  std::mutex mutex_;
  std::vector<std::filesystem::path> paths_;
};

// Marks `p` (a file or a folder) for removal at exit as above; returns it.
inline std::filesystem::path removeAtExit(const std::filesystem::path& p) {
  ScratchPaths::instance().add(p);
  return p;
}

class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "yk6d_test") {
    static std::atomic<int> counter{0};
    path_ = std::filesystem::temp_directory_path() / (prefix + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  std::string file(const std::string& name) const { return (path_ / name).string(); }
  std::string write(const std::string& name, const std::string& content) const {
    const std::string p = file(name);
    std::ofstream out(p, std::ios::binary);
    out << content;
    return p;
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

}  // namespace yk6d::test
