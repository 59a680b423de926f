// One writer per folder: an advisory lock on a file (flock(2)). The kernel drops it when the holder exits,
// however it exits, so a killed run never leaves a lock that blocks the next one. An exclusive holder writes
// who it is into the file, for the message another run prints.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>

#include "yk6d/core/result.hpp"

namespace yk6d {

class FileLock {
 public:
  enum class Mode { kExclusive, kShared };

  FileLock() = default;
  FileLock(FileLock&& o) noexcept { *this = std::move(o); }
  FileLock& operator=(FileLock&& o) noexcept {
    if (this != &o) {
      release();
      fd_ = std::exchange(o.fd_, -1);
      path_ = std::move(o.path_);
      mode_ = o.mode_;
    }
    return *this;
  }
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;
  ~FileLock() { release(); }

  // Takes the lock without waiting; if another process holds it, the error names that process when it can
  // (`holder`, e.g. "yk6d generate --shard 0/4", is what this process writes for others to read).
  static Result<FileLock> acquire(const std::filesystem::path& path, Mode mode, const std::string& holder) {
    for (int attempt = 0; attempt < 100; ++attempt) {
      const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
      if (fd < 0) return makeError(path.string(), std::string("cannot create lock file (") + std::strerror(errno) + ")");
      if (::flock(fd, (mode == Mode::kExclusive ? LOCK_EX : LOCK_SH) | LOCK_NB) != 0) {
        const int err = errno;
        ::close(fd);
        if (err != EWOULDBLOCK) return makeError(path.string(), std::string("cannot lock (") + std::strerror(err) + ")");
        return makeError(path.string(), "in use by " + describeHolder(path) + "; wait for it to finish or use another folder");
      }
      // A releasing holder unlinks the file: if ours is no longer the one at `path`, lock the new one.
      struct stat held {}, now {};
      if (::fstat(fd, &held) != 0 || ::stat(path.c_str(), &now) != 0 || held.st_ino != now.st_ino || held.st_dev != now.st_dev) {
        ::close(fd);
        continue;
      }
      FileLock lock;
      lock.fd_ = fd;
      lock.path_ = path;
      lock.mode_ = mode;
      if (mode == Mode::kExclusive) {
        const std::string line = holderLine(holder);
        if (::ftruncate(fd, 0) != 0 || ::pwrite(fd, line.data(), line.size(), 0) != static_cast<ssize_t>(line.size()))
          return makeError(path.string(), std::string("cannot write lock file (") + std::strerror(errno) + ")");
      }
      return lock;
    }
    return makeError(path.string(), "lock file keeps being replaced");
  }

  bool held() const { return fd_ >= 0; }

  // Removes the file when no one else holds it (a shared holder checks by trying for the exclusive lock).
  void release() {
    if (fd_ < 0) return;
    if (mode_ == Mode::kExclusive || ::flock(fd_, LOCK_EX | LOCK_NB) == 0) ::unlink(path_.c_str());
    ::close(fd_);
    fd_ = -1;
  }

 private:
  static std::string holderLine(const std::string& holder) {
    char host[256] = {0};
    ::gethostname(host, sizeof(host) - 1);
    char when[32] = {0};
    const std::time_t now = std::time(nullptr);
    std::tm tm_utc{};
    ::gmtime_r(&now, &tm_utc);
    std::strftime(when, sizeof(when), "%Y-%m-%dT%H:%M:%SZ", &tm_utc);
    std::ostringstream os;
    os << ::getpid() << " " << host << " " << when << " " << holder << "\n";
    return os.str();
  }

  // "pid 123 on host since T (what)" from the file, or a generic phrase when the writer of the file is gone
  // (the lock is then held shared, by runs that do not write their names).
  static std::string describeHolder(const std::filesystem::path& path) {
    std::ifstream in(path);
    long pid = 0;
    std::string host, when, what;
    if (in >> pid >> host >> when) {
      std::getline(in, what);
      char me[256] = {0};
      ::gethostname(me, sizeof(me) - 1);
      const bool alive = host != me || ::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM;
      if (alive) {
        const size_t b = what.find_first_not_of(' ');
        what = b == std::string::npos ? "" : what.substr(b);
        return "pid " + std::to_string(pid) + " on " + host + " since " + when + (what.empty() ? "" : " (" + what + ")");
      }
    }
    return "another process (shared: other shard runs)";
  }

  int fd_ = -1;
  std::filesystem::path path_;
  Mode mode_ = Mode::kExclusive;
};

}  // namespace yk6d
