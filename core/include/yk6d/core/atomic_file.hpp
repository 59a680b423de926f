// Writes that never leave a half-written file: to a temporary name beside the target, then rename(2).
#pragma once

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <string>
#include <thread>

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

}  // namespace yk6d
