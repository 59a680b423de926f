// Shards of a generated dataset: shard I of N writes the scenes k with k % N == I, so shards written anywhere
// merge by copying their scene folders. `--shard auto` takes I and N from the scheduler that started the task.
#pragma once

#include <functional>
#include <optional>
#include <string>

#include "yk6d/core/result.hpp"

namespace yk6d::generator {

struct Shard {
  int index = 0;  // I, in [0, count)
  int count = 1;  // N
  std::string source;  // where I and N came from, for the log ("--shard 2/4", "Slurm array task 3 of 4", ...)
};

// Reads one environment variable; nullopt when unset. The default reads the process environment.
using EnvLookup = std::function<std::optional<std::string>(const std::string& name)>;
// An environment variable as a whole number in lo..hi (the whole value: "3x" and "" are refused); unset gives
// `fallback`, or an error. Errors start with `who` ("--shard auto", "distributed") and name the variable.
Result<int> intEnv(const EnvLookup& env, const std::string& name, int lo, int hi, const std::string& who,
                   std::optional<int> fallback = std::nullopt);
std::optional<std::string> processEnv(const std::string& name);

// `spec` is "I/N" or "auto"; `shards` is --shards (0 = not given). For "auto", in this order:
//   Slurm job array: I = (SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN) / SLURM_ARRAY_TASK_STEP (MIN 0 and STEP 1
//     when unset), N = SLURM_ARRAY_TASK_COUNT; --shards, when given, must equal it;
//   Kubernetes Indexed Job: I = JOB_COMPLETION_INDEX, N = --shards (required: the pod is not told N).
// srun's SLURM_PROCID is not read: a batch script that runs once also has it, and would write one shard of N.
// Anything else, or values out of range, is an error that names the variables.
Result<Shard> resolveShard(const std::string& spec, int shards = 0, const EnvLookup& env = processEnv);

}  // namespace yk6d::generator
