// Instance, validation messenger, device choice and the logical device: the roles vk-bootstrap's
// InstanceBuilder, PhysicalDeviceSelector and DeviceBuilder play.
#pragma once

#include <vulkan/vulkan.h>

#include <atomic>
#include <cstdint>
#include <string>

#include "deletion_queue.hpp"
#include "yk6d/renderer/renderer.hpp"

namespace yk6d::renderer {

struct VulkanInstance {
  VkInstance instance = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger = VK_NULL_HANDLE;  // only with validation
};

// With `validation`, enables the Khronos layer and a messenger that counts warnings and errors into
// *message_count (the renderer's own counter; it must outlive the instance).
VulkanInstance createInstance(bool validation, std::atomic<int>* message_count, DeletionQueue& deletion);

struct PhysicalDevice {
  VkPhysicalDevice handle = VK_NULL_HANDLE;
  std::uint32_t queue_family = 0;  // the first family with graphics
  DeviceInfo info;
  VkPhysicalDeviceMemoryProperties mem_props{};
};

// Describes every physical device to selectDevice (device_selector.hpp), then checks that the chosen one can
// render to the target formats.
PhysicalDevice pickPhysicalDevice(VkInstance instance, const std::string& preference);

// The logical device and what the rest of the renderer needs from it (plain handles, destroyed by the queue).
struct DeviceContext {
  VkDevice device = VK_NULL_HANDLE;
  VkQueue queue = VK_NULL_HANDLE;
  std::uint32_t queue_family = 0;
  VkPhysicalDeviceMemoryProperties mem_props{};
  VkCommandPool pool = VK_NULL_HANDLE;
  VkCommandBuffer cmd = VK_NULL_HANDLE;  // frames are recorded here
  VkFence fence = VK_NULL_HANDLE;        // shared by frame submissions and uploads, which never overlap
  bool independent_blend = false;        // attachments may differ in blend state and write mask
  bool geometry_stage = false;           // mesh.geom clamps depth to each triangle (see there)
};

// Enables independentBlend and geometryShader where supported ($YK6D_VK_NO_GEOMETRY_STAGE=1 turns the latter
// off), one queue, a command pool with one command buffer, and a fence.
DeviceContext createDevice(const PhysicalDevice& physical, DeletionQueue& deletion);

}  // namespace yk6d::renderer
