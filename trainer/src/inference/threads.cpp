#include "yk6d/trainer/inference/threads.hpp"

#include <algorithm>
#include <cstdlib>
#include <thread>

#include <dlfcn.h>

#include <ATen/Parallel.h>
#include <c10/util/Exception.h>

namespace yk6d::trainer {

bool keepBlasOnCallingThread() {
  if (std::getenv("OPENBLAS_NUM_THREADS")) return false;  // the user's choice stands
  // Looked up rather than linked: LibTorch may sit on another BLAS, which has no such pool.
  using SetThreads = void (*)(int);
  auto* set = reinterpret_cast<SetThreads>(::dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (!set) return false;
  set(1);
  return true;
}

void setTorchThreads(int threads) {
  static bool done = false;
  if (done) return;
  done = true;
  keepBlasOnCallingThread();
  const int n = threads > 0 ? threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  at::set_num_threads(n);
  try {
    at::set_num_interop_threads(1);
  } catch (const c10::Error&) {
    // already started: keep what it has
  }
}

int torchThreads() { return at::get_num_threads(); }

}  // namespace yk6d::trainer
