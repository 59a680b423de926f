#include "yk6d/generator/pipeline.hpp"

#include <algorithm>
#include <deque>

#include "yk6d/core/memory.hpp"
#include "yk6d/core/thread_nice.hpp"

namespace yk6d::generator {

int defaultWorkers() { return static_cast<int>(std::max(1u, std::thread::hardware_concurrency())); }

Result<bool> runPipeline(Generator& g, const std::vector<std::int64_t>& indices, int workers,
                         const std::function<Result<bool>(Sample&&)>& sink, const std::function<bool()>& cancelled,
                         const std::function<void(std::int64_t)>& before_render,
                         const std::function<void(const std::string&)>& on_error) {
  constexpr size_t kBatch = 8;                // frames per renderer submission
  const size_t queue_cap = 2 * kBatch * static_cast<size_t>(g.renderers());  // rendered images waiting for a worker
  if (workers <= 0) workers = defaultWorkers();
  std::mutex mu;
  std::condition_variable cv_work, cv_space;
  std::deque<RenderedImage> queue;
  bool done_rendering = false;
  std::optional<std::string> error;
  auto fail = [&](const std::string& e) {
    bool first = false;
    {
      std::lock_guard<std::mutex> lock(mu);
      first = !error;
      if (first) error = e;
      cv_work.notify_all();
      cv_space.notify_all();
    }
    if (first && on_error) on_error(e);
  };
  // Images are made on the render threads and freed on the workers (or the stream's consumer), so glibc keeps
  // their pages in the freeing thread's arena; handing them back now and then keeps a long run's RSS flat
  // (docs/hardening.md, "Soak"). A trim costs a few ms.
  constexpr std::int64_t kTrimEvery = 2048;  // images handed to the sink
  std::atomic<std::int64_t> sunk{0};
  std::vector<std::thread> pool;
  for (int w = 0; w < workers; ++w) {
    pool.emplace_back([&]() {
      for (;;) {
        RenderedImage item;
        {
          std::unique_lock<std::mutex> lock(mu);
          cv_work.wait(lock, [&] { return !queue.empty() || done_rendering || error; });
          if (error || queue.empty()) return;
          item = std::move(queue.front());
          queue.pop_front();
          cv_space.notify_one();
        }
        try {
          auto r = sink(g.finish(std::move(item)));
          if (!r) fail(r.error());
          if (++sunk % kTrimEvery == 0) releaseFreeHeap();
        } catch (const std::exception& e) {
          fail(e.what());
        }
      }
    });
  }
  // Render threads, one per renderer, take batches in turn.
  std::atomic<size_t> next_batch{0};
  auto render_loop = [&](int renderer) {
    for (;;) {
      const size_t b = next_batch.fetch_add(kBatch);
      if (b >= indices.size()) return;
      {
        std::unique_lock<std::mutex> lock(mu);
        cv_space.wait(lock, [&] { return queue.size() < queue_cap || error; });
        if (error) return;
      }
      if (before_render) before_render(indices[b]);
      if (cancelled && cancelled()) {
        fail("cancelled");
        return;
      }
      const std::vector<std::int64_t> batch(indices.begin() + static_cast<std::ptrdiff_t>(b),
                                            indices.begin() + static_cast<std::ptrdiff_t>(std::min(indices.size(), b + kBatch)));
      try {
        auto rendered = g.render(batch, renderer);
        if (!rendered) {
          fail(rendered.error());
          return;
        }
        std::lock_guard<std::mutex> lock(mu);
        for (auto& r : rendered.value()) queue.push_back(std::move(r));
        cv_work.notify_all();
      } catch (const std::exception& e) {  // out of memory, OpenCV errors: an error, not std::terminate
        fail(std::string("render: ") + e.what());
        return;
      }
    }
  };
  std::vector<std::thread> renderers;
  for (int k = 1; k < g.renderers(); ++k) renderers.emplace_back(render_loop, k);
  render_loop(0);
  for (auto& t : renderers) t.join();
  {
    std::lock_guard<std::mutex> lock(mu);
    done_rendering = true;
    cv_work.notify_all();
  }
  for (auto& t : pool) t.join();
  if (error) return Error{*error};
  return true;
}

Stream::Stream(std::shared_ptr<Generator> g, std::int64_t first, std::int64_t count, int workers, int capacity)
    : Stream(std::move(g), [i = first]() mutable { return i++; }, count, workers, capacity) {}

Stream::Stream(std::shared_ptr<Generator> g, IndexFn next_index, std::int64_t count, int workers, int capacity)
    : g_(std::move(g)), count_(count), capacity_(std::max(1, capacity)) {
  producer_ = std::thread([this, workers, next_index = std::move(next_index)]() mutable {
    if (g_->config().nice > 0) setThisThreadNice(g_->config().nice);  // its workers and renderers inherit it
    // Endless streams are produced in long chunks.
    constexpr std::int64_t kChunk = 1 << 16;
    std::int64_t scheduled = 0;  // indices handed to the pipeline so far
    while (!stop_) {
      const std::int64_t n = count_ < 0 ? kChunk : std::min<std::int64_t>(kChunk, count_ - scheduled);
      if (n <= 0) break;
      std::vector<std::int64_t> idx(static_cast<size_t>(n));
      for (auto& i : idx) i = next_index();
      {
        std::lock_guard<std::mutex> lock(mu_);
        order_.insert(order_.end(), idx.begin(), idx.end());
      }
      const std::int64_t base = scheduled;
      auto r = runPipeline(*g_, idx, workers,
                           [this](Sample&& s) -> Result<bool> {
                             std::lock_guard<std::mutex> lock(mu_);
                             const std::int64_t key = s.index;
                             ready_.emplace(key, std::move(s));
                             cv_.notify_all();
                             return true;
                           },
                           [this] { return stop_.load(); },
                           // The bound applies before rendering, never to workers: blocking a worker on a late
                           // index could starve the one the consumer waits for.
                           [this, &idx, base](std::int64_t batch_first) {
                             const auto at = std::lower_bound(idx.begin(), idx.end(), batch_first) - idx.begin();
                             std::unique_lock<std::mutex> lock(mu_);
                             cv_.wait(lock, [&] { return stop_ || error_ || base + at < taken_ + capacity_; });
                           },
                           [this](const std::string& e) {  // release the consumer and the wait above at once
                             std::lock_guard<std::mutex> lock(mu_);
                             if (!error_ && !stop_) error_ = e;
                             cv_.notify_all();
                           });
      if (!r) {
        std::lock_guard<std::mutex> lock(mu_);
        if (!stop_) error_ = r.error();
        cv_.notify_all();
        return;
      }
      scheduled += n;
    }
  });
}

Stream::~Stream() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
    cv_.notify_all();
  }
  if (producer_.joinable()) producer_.join();
}

std::optional<Sample> Stream::next() {
  std::unique_lock<std::mutex> lock(mu_);
  if (count_ >= 0 && taken_ >= count_) return std::nullopt;
  cv_.wait(lock, [&] { return (!order_.empty() && ready_.count(order_.front())) || error_; });
  if (order_.empty() || !ready_.count(order_.front())) throw Failure(*error_);
  const std::int64_t index = order_.front();
  order_.pop_front();
  Sample s = std::move(ready_.at(index));
  ready_.erase(index);
  ++taken_;
  cv_.notify_all();
  return s;
}

}  // namespace yk6d::generator
