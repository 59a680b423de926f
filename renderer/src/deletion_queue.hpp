// vkguide's deletion queue: every create call pushes its destroy call here, and flush() runs them newest first,
// so each Vulkan object outlives the objects made from it.
#pragma once

#include <deque>
#include <functional>
#include <utility>

namespace yk6d::renderer {

struct DeletionQueue {
  std::deque<std::function<void()>> fns;
  void push(std::function<void()> f) { fns.push_back(std::move(f)); }
  void flush() {
    while (!fns.empty()) {
      fns.back()();
      fns.pop_back();
    }
  }
};

}  // namespace yk6d::renderer
