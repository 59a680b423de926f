#include "yk6d/generator/shard.hpp"

#include <cstdlib>
#include <limits>
#include <sstream>

#include "yk6d/core/csv.hpp"

namespace yk6d::generator {

std::optional<std::string> processEnv(const std::string& name) {
  const char* v = std::getenv(name.c_str());
  if (!v) return std::nullopt;
  return std::string(v);
}

Result<int> intEnv(const EnvLookup& env, const std::string& name, int lo, int hi, const std::string& who, std::optional<int> fallback) {
  const auto v = env(name);
  if (!v) {
    if (fallback) return *fallback;
    return makeError(who + ": " + name + " is not set");
  }
  int n = 0;
  if (!csv::parseInt(*v, n) || n < lo || n > hi)
    return makeError(who + ": " + name + "='" + clipped(*v, 20) + "' is not a whole number in " + std::to_string(lo) + ".." + std::to_string(hi));
  return n;
}

namespace {

// A scheduler variable as a whole number >= 0.
Result<int> schedulerVar(const EnvLookup& env, const std::string& name, std::optional<int> fallback = std::nullopt) {
  return intEnv(env, name, 0, std::numeric_limits<int>::max(), "--shard auto", fallback);
}

Result<Shard> checked(long long index, int count, int shards, std::string source) {
  if (count < 1 || count > 1000000) return makeError("--shard auto: " + source + ": shard count " + std::to_string(count) + " must be in 1..1000000");
  if (index >= count) return makeError("--shard auto: " + source + ": shard " + std::to_string(index) + " is not below the count " + std::to_string(count));
  if (shards > 0 && shards != count)
    return makeError("--shard auto: " + source + " gives " + std::to_string(count) + " shards, but --shards is " + std::to_string(shards));
  return Shard{static_cast<int>(index), count, std::move(source)};
}

}  // namespace

Result<Shard> resolveShard(const std::string& spec, int shards, const EnvLookup& env) {
  if (shards < 0) return makeError("--shards " + std::to_string(shards) + ": must be at least 1");
  if (spec != "auto") {
    Shard sh;
    char slash = 0;
    std::istringstream in(spec);
    if (!(in >> sh.index >> slash >> sh.count) || slash != '/' || sh.count < 1 || sh.index < 0 || sh.index >= sh.count || !in.eof())
      return makeError("--shard: expected I/N with 0 <= I < N, or auto, got '" + clipped(spec, 40) + "'");
    if (shards > 0 && shards != sh.count)
      return makeError("--shard " + spec + " and --shards " + std::to_string(shards) + " disagree on the shard count");
    sh.source = "--shard " + spec;
    return sh;
  }
  if (env("SLURM_ARRAY_TASK_ID")) {
    auto id = schedulerVar(env, "SLURM_ARRAY_TASK_ID");
    auto count = schedulerVar(env, "SLURM_ARRAY_TASK_COUNT");
    auto min = schedulerVar(env, "SLURM_ARRAY_TASK_MIN", 0);
    auto step = schedulerVar(env, "SLURM_ARRAY_TASK_STEP", 1);
    for (const auto* r : {&id, &count, &min, &step})
      if (!*r) return Error{r->error()};
    if (step.value() < 1) return makeError("--shard auto: SLURM_ARRAY_TASK_STEP must be at least 1");
    const long long offset = static_cast<long long>(id.value()) - min.value();
    if (offset < 0 || offset % step.value() != 0)
      return makeError("--shard auto: SLURM_ARRAY_TASK_ID " + std::to_string(id.value()) + " is not MIN " + std::to_string(min.value()) +
                       " plus a multiple of STEP " + std::to_string(step.value()) + " (use a contiguous --array=0-N)");
    return checked(offset / step.value(), count.value(), shards,
                   "Slurm array task " + std::to_string(id.value()) + " of " + std::to_string(count.value()));
  }
  if (env("JOB_COMPLETION_INDEX")) {
    auto index = schedulerVar(env, "JOB_COMPLETION_INDEX");
    if (!index) return Error{index.error()};
    if (shards <= 0) return makeError("--shard auto: JOB_COMPLETION_INDEX is set (a Kubernetes Indexed Job) but not --shards N (the Job's completions)");
    return checked(index.value(), shards, shards, "Kubernetes Indexed Job, completion index " + std::to_string(index.value()));
  }
  return makeError(
      "--shard auto: no scheduler variables (a Slurm job array's SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT, or a "
      "Kubernetes Indexed Job's JOB_COMPLETION_INDEX with --shards N); give --shard I/N");
}

}  // namespace yk6d::generator
