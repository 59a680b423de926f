// Device choice as a pure function over plain descriptions, so the preference rules are unit-tested without
// Vulkan (tests/test_renderer.cpp). device.cpp fills the descriptions from the physical devices.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"

namespace yk6d::renderer {

// VK_API_VERSION_1_2 (static_assert-ed in device.cpp): the shaders are SPIR-V 1.5.
inline constexpr std::uint32_t kRequiredApiVersion = (1u << 22) | (2u << 12);

struct DeviceCandidate {
  std::string name;                 // VkPhysicalDeviceProperties::deviceName
  std::string type;                 // "cpu", "discrete-gpu", "integrated-gpu", "virtual-gpu", "other"
  std::uint32_t api_version = 0;
  bool has_graphics_queue = false;  // a queue family with VK_QUEUE_GRAPHICS_BIT
};

// Index of the candidate that best fits `preference` (as RendererBuilder::device documents it):
//   "cpu"           the CPU driver only
//   "gpu"           any GPU, a discrete one first
//   "" or "auto"    discrete > integrated > virtual GPU > anything else (the CPU driver)
//   anything else   a device whose name contains it
// Candidates without a graphics queue or Vulkan 1.2 never qualify; ties go to the first in the list.
// Error when none qualifies, naming the preference and every candidate.
Result<std::size_t> selectDevice(const std::vector<DeviceCandidate>& candidates, const std::string& preference);

}  // namespace yk6d::renderer
