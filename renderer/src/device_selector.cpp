#include "device_selector.hpp"

namespace yk6d::renderer {

namespace {

// Higher is better; negative: not acceptable under this preference.
int score(const DeviceCandidate& c, const std::string& preference) {
  const bool is_cpu = c.type == "cpu";
  if (preference == "cpu") return is_cpu ? 10 : -1;
  if (preference == "gpu") return is_cpu ? -1 : (c.type == "discrete-gpu" ? 10 : 5);
  if (!preference.empty() && preference != "auto") return c.name.find(preference) != std::string::npos ? 10 : -1;
  if (c.type == "discrete-gpu") return 4;
  if (c.type == "integrated-gpu") return 3;
  if (c.type == "virtual-gpu") return 2;
  return 1;
}

}  // namespace

Result<std::size_t> selectDevice(const std::vector<DeviceCandidate>& candidates, const std::string& preference) {
  if (candidates.empty())
    return Error{"Vulkan: no device found (install mesa-vulkan-drivers for the CPU driver lavapipe)"};
  int best_score = -1;
  std::size_t best = candidates.size();
  std::string names;
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    const DeviceCandidate& c = candidates[i];
    names += (names.empty() ? "" : ", ") + c.name;
    if (!c.has_graphics_queue || c.api_version < kRequiredApiVersion) continue;
    const int s = score(c, preference);
    if (s > best_score) {
      best_score = s;
      best = i;
    }
  }
  if (best == candidates.size()) return Error{"Vulkan: no device matches '" + preference + "' (devices: " + names + ")"};
  return best;
}

}  // namespace yk6d::renderer
