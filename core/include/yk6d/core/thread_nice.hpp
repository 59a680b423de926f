// A thread's CPU priority. On Linux nice is per thread, and the threads it starts inherit it: a data thread at
// nice 10 gets the cores only where the training's own threads leave them.
#pragma once

#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

namespace yk6d {

// Sets the calling thread's nice value (0..19, higher yields more); false where the system refuses.
inline bool setThisThreadNice(int nice) {
  const auto tid = static_cast<id_t>(::syscall(SYS_gettid));
  return ::setpriority(PRIO_PROCESS, tid, nice) == 0;
}

// Puts the calling thread under SCHED_IDLE: it runs only on a core no normal thread wants, so it never takes a
// core from a team of OpenMP threads mid-pass (a preempted team member stalls the whole team at its next
// barrier). For small side work (decoding, encoding) beside a network. Any thread may lower itself so; false
// where the system refuses.
inline bool setThisThreadIdle() {
  sched_param param{};
  param.sched_priority = 0;
  return ::pthread_setschedparam(::pthread_self(), SCHED_IDLE, &param) == 0;
}

}  // namespace yk6d
