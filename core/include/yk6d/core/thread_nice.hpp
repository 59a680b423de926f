// A thread's CPU priority. On Linux nice is per thread, and the threads it starts inherit it: a data thread at
// nice 10 gets the cores only where the training's own threads leave them.
#pragma once

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

namespace yk6d {

// Sets the calling thread's nice value (0..19, higher yields more); false where the system refuses.
inline bool setThisThreadNice(int nice) {
  const auto tid = static_cast<id_t>(::syscall(SYS_gettid));
  return ::setpriority(PRIO_PROCESS, tid, nice) == 0;
}

}  // namespace yk6d
