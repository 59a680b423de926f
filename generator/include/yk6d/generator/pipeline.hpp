// Running the generator at speed: one render thread feeds CPU workers through a bounded queue.
//   runPipeline: every index once, samples handed to a sink on the workers (the BOP writer uses this).
//   Stream: the same samples, in index order, pulled one by one from a bounded buffer (the trainer uses this).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "yk6d/generator/generator.hpp"

namespace yk6d::generator {

// Renders `indices` in batches (one thread per renderer, the calling thread among them) and finishes them on
// `workers` threads, calling `sink` (from a worker; samples arrive out of order; the sink must not block).
// `before_render(first index of a batch)` may block to hold rendering back (the Stream's bound); `on_error` is
// called once, at the first error, so such a wait can be released. Stops at the first error (from rendering or
// the sink) or when `cancelled` returns true, and returns that error.
Result<bool> runPipeline(Generator& g, const std::vector<std::int64_t>& indices, int workers,
                         const std::function<Result<bool>(Sample&&)>& sink, const std::function<bool()>& cancelled = {},
                         const std::function<void(std::int64_t)>& before_render = {},
                         const std::function<void(const std::string&)>& on_error = {});

// In-memory stream of samples [first, first + count) (count < 0: endless), in index order, exactly those the
// BOP writer would write for the same config and seed. Producer threads run ahead by at most `capacity` samples.
class Stream {
 public:
  Stream(std::shared_ptr<Generator> g, std::int64_t first, std::int64_t count, int workers = 0, int capacity = 32);
  // The images next_index() returns, in that order (strictly increasing; called on the producer thread only):
  // a data-parallel rank's share of the indices, rendered by that rank alone. count < 0: endless.
  using IndexFn = std::function<std::int64_t()>;
  Stream(std::shared_ptr<Generator> g, IndexFn next_index, std::int64_t count, int workers = 0, int capacity = 32);
  ~Stream();
  Stream(const Stream&) = delete;
  Stream& operator=(const Stream&) = delete;

  // Next sample; nullopt once `count` samples were taken. Throws Failure if generation failed.
  std::optional<Sample> next();

 private:
  std::shared_ptr<Generator> g_;
  std::int64_t count_, taken_ = 0;
  int capacity_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::int64_t> order_;          // indices scheduled and not yet taken, in the order next() returns them
  std::map<std::int64_t, Sample> ready_;
  std::optional<std::string> error_;
  std::atomic<bool> stop_{false};
  std::thread producer_;
};

int defaultWorkers();

}  // namespace yk6d::generator
