// Data-parallel training on PyTorch's c10d: one process per rank, a TCPStore on rank 0 for the rendezvous and
// ProcessGroupGloo for the collectives (CPU). Each rank trains on its own share of the draws (sources.hpp,
// RankShare); after backward the ranks sum their gradients, so every rank takes the same optimiser step.
//   DistEnv env = resolveDistEnv().take();            // RANK / WORLD_SIZE / MASTER_ADDR / MASTER_PORT, or Slurm's
//   if (env.world_size > 1) dist = Distributed::connect(env, configHash, 300.0).take();
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"
#include "yk6d/generator/shard.hpp"

namespace yk6d::trainer {

struct DistEnv {
  int rank = 0, world_size = 1, local_rank = 0;
  std::string master_addr;  // rank 0's host: the TCPStore listens there
  int master_port = 29500;  // torchrun's default
  std::string source;       // where the values came from, for the log
};

// torchrun's variables first: WORLD_SIZE with RANK, MASTER_ADDR, MASTER_PORT (default 29500) and LOCAL_RANK
// (default RANK). Else Slurm inside an srun step (SLURM_STEP_ID set): SLURM_PROCID, SLURM_NTASKS, SLURM_LOCALID,
// with MASTER_ADDR (and MASTER_PORT) from the environment, as deploy/slurm/train.sbatch sets them; a batch script
// outside srun is one process. Neither: world size 1. Missing or malformed values are errors naming the variable.
Result<DistEnv> resolveDistEnv(const generator::EnvLookup& env = generator::processEnv);

// Whether this build has ProcessGroupGloo (the headers come with Debian's libgloo-dev).
bool distributedAvailable();

class Distributed {
 public:
  // Rendezvous of env.world_size ranks at MASTER_ADDR:MASTER_PORT, bounded by timeout_s (also the bound on every
  // collective: a rank that stops answering ends the others with an error, not a hang). Ranks whose
  // `config_hash` differs from rank 0's are refused, on every rank, naming the ranks.
  static Result<std::shared_ptr<Distributed>> connect(const DistEnv& env, const std::string& config_hash, double timeout_s);
  ~Distributed();
  Distributed(const Distributed&) = delete;
  Distributed& operator=(const Distributed&) = delete;

  int rank() const { return rank_; }
  int world() const { return world_; }

  // Sums over the ranks. Throws Failure naming the lost rank(s) when a peer is gone or does not answer within
  // the timeout (so do GradientSum and broadcast).
  std::vector<double> allReduceSum(std::vector<double> values);
  double allReduceSum(double value) { return allReduceSum(std::vector<double>{value}).front(); }
  // Sums each 1-D buffer over the ranks, in place (flat_params: the flat gradient buffers, no copies): all
  // started at once, then waited for.
  void sumInPlace(const std::vector<torch::Tensor>& flats);
  // Sums `params`' gradients over the ranks while backward runs (PyTorch DDP's scheme): the parameters go in
  // buckets of at most bucket_bytes, last parameter first (backward produces the head's gradients first), and a
  // hook on each parameter copies its gradient into its bucket; a full bucket's all-reduce starts at once, in
  // bucket order on every rank, and runs on Gloo's threads beside the rest of backward. Construct before
  // backward(), call finish() after it: gradients that never arrived (no positive on this rank) count as
  // zeros, and every p.grad() holds the sum. With kOneBucket, one all-reduce starts once every gradient is in.
  class GradientSum {
   public:
    static constexpr std::int64_t kOneBucket = std::numeric_limits<std::int64_t>::max();
    GradientSum(Distributed& dist, const std::vector<torch::Tensor>& params, std::int64_t bucket_bytes = 2 << 20);
    ~GradientSum();  // removes the hooks
    GradientSum(const GradientSum&) = delete;
    GradientSum& operator=(const GradientSum&) = delete;
    void finish();

   private:
    struct State;
    std::shared_ptr<State> state_;  // shared with the hooks
  };

  // Rank 0's values on every rank (the initial weights).
  void broadcast(const std::vector<torch::Tensor>& tensors);
  void barrier();

 private:
  struct Impl;
  explicit Distributed(std::unique_ptr<Impl> impl, int rank, int world);
  [[noreturn]] void lost(const std::string& what, const std::string& error);
  // An asynchronous in-place sum of one flat buffer (GradientSum's buckets); wait() throws as lost() does.
  struct Pending;
  std::shared_ptr<Pending> startSum(torch::Tensor flat);
  void wait(Pending& pending);
  std::unique_ptr<Impl> impl_;
  int rank_ = 0, world_ = 1;
};

}  // namespace yk6d::trainer
