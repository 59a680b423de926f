// Writes that never leave a half-written file: to a temporary name beside the target, then rename(2).
#pragma once

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "yk6d/core/result.hpp"

namespace yk6d {

// A temporary name unique to this process and thread, in the target's folder (so rename stays atomic).
inline std::string atomicTempName(const std::filesystem::path& p) {
  std::ostringstream os;
  os << p.string() << ".tmp." << ::getpid() << "." << std::this_thread::get_id();
  return os.str();
}

inline Result<bool> writeFileAtomic(const std::filesystem::path& path, const void* data, size_t size) {
  const std::string tmp = atomicTempName(path);
  FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) return makeError(path.string(), std::string("cannot write (") + std::strerror(errno) + ")");
  const size_t n = std::fwrite(data, 1, size, f);
  const int err_write = n == size ? 0 : errno;
  const int rc = std::fclose(f);
  if (n != size || rc != 0) {
    std::remove(tmp.c_str());
    return makeError(path.string(), std::string("write failed (") + std::strerror(err_write ? err_write : errno) + ")");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return makeError(path.string(), std::string("cannot rename into place (") + std::strerror(errno) + ")");
  }
  return true;
}

inline Result<bool> writeTextAtomic(const std::filesystem::path& path, const std::string& text) {
  return writeFileAtomic(path, text.data(), text.size());
}

// For writers that need a file name (LibTorch archives, video): write(tmp) fills a unique temporary beside
// `path` and returns Result<bool>; on success it is renamed into place, on failure (or a throw) removed.
template <class WriteFn>
Result<bool> writeAtomicWith(const std::filesystem::path& path, WriteFn&& write) {
  const std::string tmp = atomicTempName(path);
  Result<bool> r = makeError(path.string(), "not written");
  try {
    r = write(tmp);
  } catch (...) {
    std::remove(tmp.c_str());
    throw;
  }
  if (!r) {
    std::remove(tmp.c_str());
    return r;
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return makeError(path.string(), std::string("cannot rename into place (") + std::strerror(errno) + ")");
  }
  return true;
}

// Whether a file name is one of atomicTempName's: TARGET.tmp.PID.TID, both numbers decimal.
inline bool isAtomicTempName(const std::string& name) {
  const auto at = name.rfind(".tmp.");
  if (at == std::string::npos || at == 0) return false;
  const std::string ids = name.substr(at + 5);
  const auto dot = ids.find('.');
  const auto decimal = [](const std::string& s) {
    return !s.empty() && std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
  };
  return dot != std::string::npos && decimal(ids.substr(0, dot)) && decimal(ids.substr(dot + 1));
}

// Removes the temporaries under `dir` (recursively) that killed writers left: a SIGKILL between a temporary's
// open and its rename leaves one behind, which a resumed run would never overwrite. Call it only while no other
// writer can be writing there (with the folder's lock held). Returns how many it removed.
inline Result<int> removeAtomicTemps(const std::filesystem::path& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  std::vector<fs::path> stale;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator(); it.increment(ec))
    if (it->is_regular_file(ec) && isAtomicTempName(it->path().filename().string())) stale.push_back(it->path());
  if (ec) return makeError(dir.string(), "cannot list the folder (" + ec.message() + ")");
  for (const auto& p : stale)
    if (!fs::remove(p, ec) && ec) return makeError(p.string(), "cannot remove this temporary a killed run left (" + ec.message() + ")");
  return static_cast<int>(stale.size());
}

}  // namespace yk6d
