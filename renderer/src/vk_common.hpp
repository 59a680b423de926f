// What every Vulkan file of the renderer shares: the error type, check(), and the render-target formats
// (the device must support them, the render pass declares them, the slot images use them).
#pragma once

#include <vulkan/vulkan.h>

#include <string>

#include "vk_init.hpp"
#include "yk6d/core/result.hpp"

namespace yk6d::renderer {

// A Vulkan call failed; caught at the public API and returned as an Error.
class VkFailure : public Failure {
 public:
  using Failure::Failure;
};

inline void check(VkResult r, const char* what) {
  if (r != VK_SUCCESS) throw VkFailure(std::string("Vulkan: ") + what + " failed (" + vkinit::resultName(r) + ")");
}

// Attachments 0..2 are read back (colour, metric depth, instance id); 3 is the z-buffer, never read.
inline constexpr VkFormat kColorFormat = VK_FORMAT_R8G8B8A8_UNORM;
inline constexpr VkFormat kDepthMetricFormat = VK_FORMAT_R32_SFLOAT;  // metres, written by mesh.frag
inline constexpr VkFormat kIdFormat = VK_FORMAT_R16_UINT;
inline constexpr VkFormat kZBufferFormat = VK_FORMAT_D32_SFLOAT;
inline constexpr VkFormat kTextureFormat = VK_FORMAT_R8G8B8A8_UNORM;

}  // namespace yk6d::renderer
