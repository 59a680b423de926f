// Shared by the fuzz targets: a scratch folder for readers that take file names, and the rule every target
// checks: bad input ends in a clear error (one non-empty line), never a crash, a hang or another exception.
#pragma once

#include <stdlib.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "yk6d/core/result.hpp"

namespace yk6d::fuzz {

// A per-process folder under TMPDIR (or /tmp), removed at exit.
inline const std::filesystem::path& scratch() {
  static const std::filesystem::path dir = [] {
    const char* tmp = std::getenv("TMPDIR");
    std::string pattern = std::string(tmp && *tmp ? tmp : "/tmp") + "/yk6d_fuzz_XXXXXX";
    if (!::mkdtemp(pattern.data())) std::abort();
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(scratch(), ec);
    });
    return std::filesystem::path(pattern);
  }();
  return dir;
}

inline std::filesystem::path writeScratch(const std::filesystem::path& rel, const std::string& bytes) {
  const std::filesystem::path p = scratch() / rel;
  std::filesystem::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary | std::ios::trunc).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return p;
}

// An error message must be one line that says something.
inline void checkMessage(const std::string& msg) {
  if (msg.empty() || msg.find('\n') != std::string::npos) {
    std::fprintf(stderr, "fuzz: not a one-line error: '%s'\n", msg.c_str());
    std::abort();
  }
}

template <typename T>
void checkResult(const Result<T>& r) {
  if (!r) checkMessage(r.error());
}

// Runs fn(); a yk6d::Failure is a clean error (the CLI prints it), anything else escapes and is a finding.
template <typename F>
void expectClean(F&& fn) {
  try {
    fn();
  } catch (const Failure& e) {
    checkMessage(e.what());
  }
}

}  // namespace yk6d::fuzz
