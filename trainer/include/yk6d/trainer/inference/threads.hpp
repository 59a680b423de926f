// Who runs LibTorch's arithmetic: its thread counts and the BLAS under it. Set once per process, before the
// first network runs; every command and the C++ API call setTorchThreads (or keepBlasOnCallingThread alone).
#pragma once

namespace yk6d::trainer {

// Sets the LibTorch thread counts once (0 = cores; LibTorch here defaults to one thread): intra-op `threads`,
// inter-op 1. Also keepBlasOnCallingThread().
void setTorchThreads(int threads);

// OpenBLAS (Debian's LibTorch BLAS) to one thread, the caller's, unless OPENBLAS_NUM_THREADS is set. Its own
// pthread pool spins after every GEMM and so takes a core from LibTorch's OpenMP team; LibTorch parallelises
// around the GEMMs itself. On 2 cores: training batch 4 +22% images/s, the fixed cost per step 0.120 -> 0.077 s
// (docs/experiments.md, "OpenBLAS's own threads"). True where it was set.
bool keepBlasOnCallingThread();

// LibTorch's intra-op thread count, as setTorchThreads left it.
int torchThreads();

}  // namespace yk6d::trainer
