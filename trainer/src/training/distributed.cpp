// Data-parallel rendezvous and collectives (distributed.hpp).
#include "yk6d/trainer/training/distributed.hpp"

#include <algorithm>
#include <chrono>
#include <limits>
#include <mutex>
#include <thread>

#include "yk6d/core/csv.hpp"

#ifdef YK6D_HAVE_GLOO
#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#endif

namespace yk6d::trainer {

namespace {

Result<int> intVar(const generator::EnvLookup& env, const std::string& name, int lo, int hi, std::optional<int> fallback = std::nullopt) {
  return generator::intEnv(env, name, lo, hi, "distributed", fallback);
}

}  // namespace

Result<DistEnv> resolveDistEnv(const generator::EnvLookup& env) {
  DistEnv d;
  const bool torchrun = env("WORLD_SIZE").has_value();
  const bool slurm_step = !torchrun && env("SLURM_STEP_ID").has_value() && env("SLURM_NTASKS").has_value();
  if (!torchrun && !slurm_step) return d;
  const char* world_var = torchrun ? "WORLD_SIZE" : "SLURM_NTASKS";
  const char* rank_var = torchrun ? "RANK" : "SLURM_PROCID";
  const char* local_var = torchrun ? "LOCAL_RANK" : "SLURM_LOCALID";
  auto world = intVar(env, world_var, 1, 65536);
  if (!world) return Error{world.error()};
  d.world_size = *world;
  auto rank = intVar(env, rank_var, 0, d.world_size - 1, d.world_size == 1 ? std::optional<int>(0) : std::nullopt);
  if (!rank) return Error{rank.error() + (rank.error().find("not set") != std::string::npos ? "" : " (below " + std::string(world_var) + ")")};
  d.rank = *rank;
  auto local = intVar(env, local_var, 0, 65535, d.rank);
  if (!local) return Error{local.error()};
  d.local_rank = *local;
  d.source = torchrun ? "torchrun variables (RANK, WORLD_SIZE)" : "Slurm step (SLURM_PROCID, SLURM_NTASKS)";
  if (d.world_size == 1) return d;
  const auto addr = env("MASTER_ADDR");
  if (!addr || addr->empty())
    return makeError(std::string("distributed: ") + world_var + "=" + std::to_string(d.world_size) +
                     " but MASTER_ADDR is not set (rank 0's host name or address)");
  d.master_addr = *addr;
  auto port = intVar(env, "MASTER_PORT", 1, 65535, 29500);
  if (!port) return Error{port.error()};
  d.master_port = *port;
  return d;
}

#ifdef YK6D_HAVE_GLOO

bool distributedAvailable() { return true; }

struct Distributed::Impl {
  c10::intrusive_ptr<c10d::TCPStore> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> pg;
  std::chrono::milliseconds timeout{300000};
  std::int64_t calls = 0;  // collectives so far: names the one that failed
};

Distributed::Distributed(std::unique_ptr<Impl> impl, int rank, int world) : impl_(std::move(impl)), rank_(rank), world_(world) {}
Distributed::~Distributed() = default;

Result<std::shared_ptr<Distributed>> Distributed::connect(const DistEnv& env, const std::string& config_hash, double timeout_s) {
  const std::string where = env.master_addr + ":" + std::to_string(env.master_port);
  auto impl = std::make_unique<Impl>();
  impl->timeout = std::chrono::milliseconds(static_cast<std::int64_t>(std::max(1.0, timeout_s) * 1000));
  try {
    c10d::TCPStoreOptions so;
    so.port = static_cast<std::uint16_t>(env.master_port);
    so.isServer = env.rank == 0;
    so.numWorkers = env.world_size;
    so.waitWorkers = true;
    so.timeout = impl->timeout;
    impl->store = c10::make_intrusive<c10d::TCPStore>(env.master_addr, so);
  } catch (const std::exception& e) {
    std::string what = e.what();
    what = what.substr(0, what.find('\n'));
    return makeError("distributed: rank " + std::to_string(env.rank) + " of " + std::to_string(env.world_size) + ": no rendezvous at " + where +
                     " within " + std::to_string(static_cast<int>(timeout_s)) + " s (" + clipped(what, 160) + ")");
  }
  // Every rank's config hash, compared with rank 0's before any collective: ranks started with different configs
  // would otherwise train different things in lockstep.
  try {
    impl->store->set("yk6d/config/" + std::to_string(env.rank), std::vector<std::uint8_t>(config_hash.begin(), config_hash.end()));
    std::vector<std::string> keys;
    for (int r = 0; r < env.world_size; ++r) keys.push_back("yk6d/config/" + std::to_string(r));
    impl->store->wait(keys, impl->timeout);
    std::string differ;
    const auto h0 = impl->store->get(keys[0]);
    for (int r = 1; r < env.world_size; ++r)
      if (impl->store->get(keys[static_cast<size_t>(r)]) != h0) differ += (differ.empty() ? "" : ", ") + std::to_string(r);
    if (!differ.empty())
      return makeError("distributed: rank(s) " + differ + " were started with a different training config than rank 0 (config hashes differ): start every rank with the same command");
  } catch (const std::exception& e) {
    std::string what = e.what();
    return makeError("distributed: rank " + std::to_string(env.rank) + ": rendezvous at " + where + " failed (" + clipped(what.substr(0, what.find('\n')), 160) + ")");
  }
  try {
    auto opts = c10d::ProcessGroupGloo::Options::create();
    opts->timeout = impl->timeout;
    opts->devices.push_back(c10d::ProcessGroupGloo::createDefaultDevice());
    impl->pg = c10::make_intrusive<c10d::ProcessGroupGloo>(c10::make_intrusive<c10d::PrefixStore>("yk6d/gloo", impl->store), env.rank,
                                                           env.world_size, opts);
  } catch (const std::exception& e) {
    std::string what = e.what();
    return makeError("distributed: rank " + std::to_string(env.rank) + ": Gloo process group over " + where + " failed (" +
                     clipped(what.substr(0, what.find('\n')), 160) + ")");
  }
  return std::shared_ptr<Distributed>(new Distributed(std::move(impl), env.rank, env.world_size));
}

// A collective failed: a peer died (connection closed) or stopped answering (timeout). Each surviving rank says
// so in the store and waits briefly for the others; the ranks that did not answer are named. When rank 0 (the
// store's host) is the one gone, the store is gone with it.
void Distributed::lost(const std::string& what, const std::string& error) {
  const std::string first_line = error.substr(0, error.find('\n'));
  std::string missing;
  try {
    const std::string prefix = "yk6d/alive/" + std::to_string(impl_->calls) + "/";
    impl_->store->set(prefix + std::to_string(rank_), std::vector<std::uint8_t>{1});
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(3);
    std::vector<int> absent;
    do {
      absent.clear();
      for (int r = 0; r < world_; ++r)
        if (!impl_->store->check({prefix + std::to_string(r)})) absent.push_back(r);
      if (absent.empty()) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    } while (std::chrono::steady_clock::now() < until);
    for (int r : absent) missing += (missing.empty() ? "" : ", ") + std::to_string(r);
  } catch (const std::exception&) {
    missing = "0 (it hosts the rendezvous store)";
  }
  throw Failure("distributed: " + what + " failed on rank " + std::to_string(rank_) + ": " +
                (missing.empty() ? std::string("a peer failed") : "lost rank " + missing) + " (" + clipped(first_line, 160) + ")");
}

struct Distributed::Pending {
  std::vector<at::Tensor> tensors;
  c10::intrusive_ptr<c10d::Work> work;
};

std::shared_ptr<Distributed::Pending> Distributed::startSum(torch::Tensor flat) {
  auto p = std::make_shared<Pending>();
  p->tensors = {std::move(flat)};
  ++impl_->calls;
  try {
    p->work = impl_->pg->allreduce(p->tensors);
  } catch (const std::exception& e) {
    lost("gradient all-reduce", e.what());
  }
  return p;
}

void Distributed::wait(Pending& pending) {
  try {
    pending.work->wait(impl_->timeout);
  } catch (const std::exception& e) {
    lost("gradient all-reduce", e.what());
  }
}

void Distributed::sumInPlace(const std::vector<torch::Tensor>& flats) {
  std::vector<std::shared_ptr<Pending>> pending;
  for (const auto& f : flats)
    if (f.defined() && f.numel() > 0) pending.push_back(startSum(f));
  for (auto& p : pending) wait(*p);
}

std::vector<double> Distributed::allReduceSum(std::vector<double> values) {
  std::vector<at::Tensor> t{torch::tensor(values, torch::kFloat64)};
  ++impl_->calls;
  try {
    impl_->pg->allreduce(t)->wait(impl_->timeout);
  } catch (const std::exception& e) {
    lost("all-reduce", e.what());
  }
  const auto acc = t[0].accessor<double, 1>();
  for (size_t k = 0; k < values.size(); ++k) values[k] = acc[static_cast<std::int64_t>(k)];
  return values;
}

void Distributed::broadcast(const std::vector<torch::Tensor>& tensors) {
  for (const auto& t : tensors) {
    std::vector<at::Tensor> one{t.is_contiguous() ? t : t.contiguous()};
    ++impl_->calls;
    try {
      impl_->pg->broadcast(one)->wait(impl_->timeout);
    } catch (const std::exception& e) {
      lost("broadcast", e.what());
    }
    if (!t.is_contiguous()) t.copy_(one[0]);
  }
}

void Distributed::barrier() {
  ++impl_->calls;
  try {
    impl_->pg->barrier()->wait(impl_->timeout);
  } catch (const std::exception& e) {
    lost("barrier", e.what());
  }
}

#else  // no Gloo headers at build time

struct Distributed::Pending {};
std::shared_ptr<Distributed::Pending> Distributed::startSum(torch::Tensor) { lost("gradient all-reduce", "not built"); }
void Distributed::sumInPlace(const std::vector<torch::Tensor>&) { lost("gradient all-reduce", "not built"); }
void Distributed::wait(Pending&) { lost("gradient all-reduce", "not built"); }

bool distributedAvailable() { return false; }

struct Distributed::Impl {};
Distributed::Distributed(std::unique_ptr<Impl> impl, int rank, int world) : impl_(std::move(impl)), rank_(rank), world_(world) {}
Distributed::~Distributed() = default;

Result<std::shared_ptr<Distributed>> Distributed::connect(const DistEnv& env, const std::string&, double) {
  return makeError("distributed: WORLD_SIZE " + std::to_string(env.world_size) +
                   ", but this yk6d was built without ProcessGroupGloo (install libgloo-dev and rebuild)");
}
void Distributed::lost(const std::string& what, const std::string& error) { throw Failure("distributed: " + what + ": " + error); }
std::vector<double> Distributed::allReduceSum(std::vector<double>) { lost("all-reduce", "not built"); }
void Distributed::broadcast(const std::vector<torch::Tensor>&) { lost("broadcast", "not built"); }
void Distributed::barrier() { lost("barrier", "not built"); }

#endif

// ------------------------------------------------------------------------------------------------ GradientSum

struct Distributed::GradientSum::State {
  struct Bucket {
    std::vector<size_t> params;  // indices into `params`, last parameter first
    std::vector<std::int64_t> offsets;
    torch::Tensor flat;          // the bucket's gradients, concatenated
    size_t arrived = 0;          // gradients copied in (autograd calls a leaf's hook once per backward)
    std::shared_ptr<Pending> pending;
  };
  Distributed* dist = nullptr;
  std::vector<torch::Tensor> params;
  std::vector<std::pair<size_t, size_t>> where;  // parameter -> (bucket, slot)
  std::vector<Bucket> buckets;
  size_t next = 0;                               // the next bucket to start: buckets start in order on every rank
  std::vector<unsigned> hooks;
  std::mutex mu;

  void startReady() {
    while (next < buckets.size() && buckets[next].arrived == buckets[next].params.size()) {
      buckets[next].pending = dist->startSum(buckets[next].flat);
      ++next;
    }
  }
  void arrive(size_t p, const torch::Tensor& grad) {
    std::lock_guard<std::mutex> lock(mu);
    const auto [b, k] = where[p];
    Bucket& bk = buckets[b];
    torch::NoGradGuard ng;
    bk.flat.narrow(0, bk.offsets[k], grad.numel()).copy_(grad.reshape({-1}));
    ++bk.arrived;
    startReady();
  }
};

Distributed::GradientSum::GradientSum(Distributed& dist, const std::vector<torch::Tensor>& params, std::int64_t bucket_bytes)
    : state_(std::make_shared<State>()) {
  State& st = *state_;
  st.dist = &dist;
  st.params = params;
  st.where.resize(params.size());
  std::int64_t bytes = 0;  // in the last bucket
  for (size_t q = params.size(); q-- > 0;) {
    const std::int64_t n = params[q].numel(), b = n * static_cast<std::int64_t>(params[q].element_size());
    if (st.buckets.empty() || bytes + b > bucket_bytes) {
      st.buckets.emplace_back();
      bytes = 0;
    }
    auto& bk = st.buckets.back();
    const std::int64_t at = bk.offsets.empty() ? 0 : bk.offsets.back() + params[bk.params.back()].numel();
    st.where[q] = {st.buckets.size() - 1, bk.params.size()};
    bk.params.push_back(q);
    bk.offsets.push_back(at);
    bytes += b;
  }
  for (auto& bk : st.buckets) {
    const std::int64_t n = bk.offsets.back() + params[bk.params.back()].numel();
    bk.flat = torch::zeros({n}, params[bk.params.front()].options().requires_grad(false));
  }
  std::weak_ptr<State> weak = state_;
  for (size_t q = 0; q < params.size(); ++q)
    st.hooks.push_back(params[q].register_hook([weak, q](const torch::Tensor& grad) {
      if (auto s = weak.lock()) s->arrive(q, grad);
    }));
}

Distributed::GradientSum::~GradientSum() {
  for (size_t q = 0; q < state_->params.size(); ++q) state_->params[q].remove_hook(state_->hooks[q]);
  // A bucket started but not waited for (finish() threw, or was never called): its buffer must outlive the work.
  for (auto& bk : state_->buckets)
    if (bk.pending) try {
        state_->dist->wait(*bk.pending);
      } catch (const std::exception&) {
      }
}

void Distributed::GradientSum::finish() {
  State& st = *state_;
  {
    std::lock_guard<std::mutex> lock(st.mu);
    for (auto& bk : st.buckets) bk.arrived = bk.params.size();  // the missing ones stay zero
    st.startReady();
  }
  torch::NoGradGuard ng;
  for (auto& bk : st.buckets) {
    st.dist->wait(*bk.pending);
    bk.pending.reset();
    for (size_t k = 0; k < bk.params.size(); ++k) {
      torch::Tensor& p = st.params[bk.params[k]];
      const torch::Tensor sum = bk.flat.narrow(0, bk.offsets[k], p.numel()).view_as(p);
      if (p.grad().defined()) p.mutable_grad().copy_(sum);
      else p.mutable_grad() = sum.clone();
    }
  }
}

}  // namespace yk6d::trainer
