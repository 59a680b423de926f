#include "device.hpp"

#include <dlfcn.h>
#include <link.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <set>
#include <string>
#include <vector>

#include "device_selector.hpp"
#include "vk_common.hpp"

namespace yk6d::renderer {

static_assert(kRequiredApiVersion == VK_API_VERSION_1_2, "device_selector.hpp spells out VK_API_VERSION_1_2");

namespace {

// pUserData is the counter of the renderer that owns the messenger, so each renderer counts only its own.
VKAPI_ATTR VkBool32 VKAPI_CALL debugCallback(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                             VkDebugUtilsMessageTypeFlagsEXT, const VkDebugUtilsMessengerCallbackDataEXT* data,
                                             void* user) {
  if (severity >= VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT) {
    static_cast<std::atomic<int>*>(user)->fetch_add(1);
    std::fprintf(stderr, "vulkan validation: %s\n", data->pMessage);
  }
  return VK_FALSE;
}

// The shared objects mapped into this process, by path.
std::set<std::string> loadedLibraries() {
  std::set<std::string> names;
  dl_iterate_phdr(
      [](dl_phdr_info* info, size_t, void* out) -> int {
        if (info->dlpi_name && *info->dlpi_name) static_cast<std::set<std::string>*>(out)->insert(info->dlpi_name);
        return 0;
      },
      &names);
  return names;
}

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif
#else
constexpr bool kAddressSanitizer = false;
#endif

// Sanitizer builds only: the Vulkan loader unloads the driver and layers at vkDestroyInstance, and what they keep
// until exit then reads in LeakSanitizer as "<unknown module>", which no suppression can name. The libraries that
// vkCreateInstance brought in are marked RTLD_NODELETE, so they stay mapped and tests/sanitizers/lsan.supp names
// them. Normal builds leave the loader alone.
void keepDriverLibrariesMapped(const std::set<std::string>& before) {
  if (!kAddressSanitizer) return;
  for (const std::string& name : loadedLibraries())
    if (!before.count(name)) (void)dlopen(name.c_str(), RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
}

std::string deviceTypeName(VkPhysicalDeviceType t) {
  switch (t) {
    case VK_PHYSICAL_DEVICE_TYPE_CPU: return "cpu";
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU: return "discrete-gpu";
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU: return "integrated-gpu";
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU: return "virtual-gpu";
    default: return "other";
  }
}

// Index of the first queue family with graphics, or -1.
int graphicsQueueFamily(VkPhysicalDevice d) {
  std::uint32_t n = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(d, &n, nullptr);
  std::vector<VkQueueFamilyProperties> families(n);
  vkGetPhysicalDeviceQueueFamilyProperties(d, &n, families.data());
  for (std::uint32_t i = 0; i < n; ++i)
    if (families[i].queueFlags & VK_QUEUE_GRAPHICS_BIT) return static_cast<int>(i);
  return -1;
}

void requireTargetFormats(VkPhysicalDevice d, const std::string& name) {
  for (VkFormat f : {kColorFormat, kDepthMetricFormat, kIdFormat}) {
    VkFormatProperties fp;
    vkGetPhysicalDeviceFormatProperties(d, f, &fp);
    if (!(fp.optimalTilingFeatures & VK_FORMAT_FEATURE_COLOR_ATTACHMENT_BIT))
      throw VkFailure("Vulkan: device '" + name + "' cannot render to a needed format (" + std::to_string(f) + ")");
  }
  VkFormatProperties zp;
  vkGetPhysicalDeviceFormatProperties(d, kZBufferFormat, &zp);
  if (!(zp.optimalTilingFeatures & VK_FORMAT_FEATURE_DEPTH_STENCIL_ATTACHMENT_BIT))
    throw VkFailure("Vulkan: device '" + name + "' has no D32_SFLOAT depth buffer");
}

}  // namespace

VulkanInstance createInstance(bool validation, std::atomic<int>* message_count, DeletionQueue& deletion) {
  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.pApplicationName = "yk6d";
  app.pEngineName = "yk6d";
  app.apiVersion = VK_API_VERSION_1_2;
  std::vector<const char*> layers, exts;
  if (validation) {
    std::uint32_t n = 0;
    vkEnumerateInstanceLayerProperties(&n, nullptr);
    std::vector<VkLayerProperties> props(n);
    vkEnumerateInstanceLayerProperties(&n, props.data());
    const bool have = std::any_of(props.begin(), props.end(), [](const VkLayerProperties& p) {
      return std::strcmp(p.layerName, "VK_LAYER_KHRONOS_validation") == 0;
    });
    if (!have) throw VkFailure("Vulkan: validation requested but VK_LAYER_KHRONOS_validation is not installed (package vulkan-validationlayers)");
    layers.push_back("VK_LAYER_KHRONOS_validation");
    exts.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
  }
  VkInstanceCreateInfo ci{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  ci.pApplicationInfo = &app;
  ci.enabledLayerCount = static_cast<std::uint32_t>(layers.size());
  ci.ppEnabledLayerNames = layers.data();
  ci.enabledExtensionCount = static_cast<std::uint32_t>(exts.size());
  ci.ppEnabledExtensionNames = exts.data();
  VulkanInstance out;
  const std::set<std::string> libraries_before = kAddressSanitizer ? loadedLibraries() : std::set<std::string>{};
  const VkResult r = vkCreateInstance(&ci, nullptr, &out.instance);
  keepDriverLibrariesMapped(libraries_before);
  if (r == VK_ERROR_INCOMPATIBLE_DRIVER || r == VK_ERROR_INITIALIZATION_FAILED)
    throw VkFailure("Vulkan: no usable driver (install mesa-vulkan-drivers for the CPU driver lavapipe)");
  check(r, "vkCreateInstance");
  const VkInstance inst = out.instance;
  deletion.push([inst]() { vkDestroyInstance(inst, nullptr); });
  if (validation) {
    auto create = reinterpret_cast<PFN_vkCreateDebugUtilsMessengerEXT>(vkGetInstanceProcAddr(inst, "vkCreateDebugUtilsMessengerEXT"));
    auto destroy = reinterpret_cast<PFN_vkDestroyDebugUtilsMessengerEXT>(vkGetInstanceProcAddr(inst, "vkDestroyDebugUtilsMessengerEXT"));
    VkDebugUtilsMessengerCreateInfoEXT mi{VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
    mi.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
    mi.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                     VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT;
    mi.pfnUserCallback = debugCallback;
    mi.pUserData = message_count;
    if (create && destroy) {
      check(create(inst, &mi, nullptr, &out.messenger), "vkCreateDebugUtilsMessengerEXT");
      const VkDebugUtilsMessengerEXT m = out.messenger;
      deletion.push([inst, m, destroy]() { destroy(inst, m, nullptr); });
    }
  }
  return out;
}

PhysicalDevice pickPhysicalDevice(VkInstance instance, const std::string& preference) {
  std::uint32_t n = 0;
  vkEnumeratePhysicalDevices(instance, &n, nullptr);
  std::vector<VkPhysicalDevice> devices(n);
  vkEnumeratePhysicalDevices(instance, &n, devices.data());
  std::vector<VkPhysicalDeviceProperties> props(n);
  std::vector<int> families(n);
  std::vector<DeviceCandidate> candidates(n);
  for (std::uint32_t i = 0; i < n; ++i) {
    vkGetPhysicalDeviceProperties(devices[i], &props[i]);
    families[i] = graphicsQueueFamily(devices[i]);
    candidates[i] = {props[i].deviceName, deviceTypeName(props[i].deviceType), props[i].apiVersion, families[i] >= 0};
  }
  const Result<std::size_t> chosen = selectDevice(candidates, preference);
  if (!chosen) throw VkFailure(chosen.error());
  const std::size_t i = chosen.value();
  const VkPhysicalDeviceProperties& p = props[i];
  PhysicalDevice out;
  out.handle = devices[i];
  out.queue_family = static_cast<std::uint32_t>(families[i]);
  out.info.name = p.deviceName;
  out.info.type = candidates[i].type;
  out.info.api_version = p.apiVersion;
  out.info.max_image_size = std::min(p.limits.maxImageDimension2D, std::min(p.limits.maxFramebufferWidth, p.limits.maxFramebufferHeight));
  VkPhysicalDeviceDriverProperties drv{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES};
  VkPhysicalDeviceProperties2 p2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2};
  p2.pNext = &drv;
  vkGetPhysicalDeviceProperties2(out.handle, &p2);
  out.info.driver = drv.driverName;
  vkGetPhysicalDeviceMemoryProperties(out.handle, &out.mem_props);
  requireTargetFormats(out.handle, out.info.name);
  return out;
}

DeviceContext createDevice(const PhysicalDevice& physical, DeletionQueue& deletion) {
  DeviceContext ctx;
  ctx.queue_family = physical.queue_family;
  ctx.mem_props = physical.mem_props;
  VkPhysicalDeviceFeatures supported;
  vkGetPhysicalDeviceFeatures(physical.handle, &supported);
  VkPhysicalDeviceFeatures enabled{};
  ctx.independent_blend = supported.independentBlend == VK_TRUE;
  enabled.independentBlend = supported.independentBlend;
  // $YK6D_VK_NO_GEOMETRY_STAGE=1 forces the fallback path (for comparison and for drivers with a slow one).
  const char* no_gs = std::getenv("YK6D_VK_NO_GEOMETRY_STAGE");
  ctx.geometry_stage = supported.geometryShader == VK_TRUE && !(no_gs && std::string(no_gs) == "1");
  enabled.geometryShader = ctx.geometry_stage ? VK_TRUE : VK_FALSE;
  const float priority = 1.0f;
  VkDeviceQueueCreateInfo qi{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
  qi.queueFamilyIndex = ctx.queue_family;
  qi.queueCount = 1;
  qi.pQueuePriorities = &priority;
  VkDeviceCreateInfo ci{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
  ci.queueCreateInfoCount = 1;
  ci.pQueueCreateInfos = &qi;
  ci.pEnabledFeatures = &enabled;
  check(vkCreateDevice(physical.handle, &ci, nullptr, &ctx.device), "vkCreateDevice");
  const VkDevice dev = ctx.device;
  deletion.push([dev]() { vkDestroyDevice(dev, nullptr); });
  vkGetDeviceQueue(dev, ctx.queue_family, 0, &ctx.queue);

  VkCommandPoolCreateInfo pi{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
  pi.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
  pi.queueFamilyIndex = ctx.queue_family;
  check(vkCreateCommandPool(dev, &pi, nullptr, &ctx.pool), "vkCreateCommandPool");
  const VkCommandPool pool = ctx.pool;
  deletion.push([dev, pool]() { vkDestroyCommandPool(dev, pool, nullptr); });
  VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
  ai.commandPool = ctx.pool;
  ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  ai.commandBufferCount = 1;
  check(vkAllocateCommandBuffers(dev, &ai, &ctx.cmd), "vkAllocateCommandBuffers");
  VkFenceCreateInfo fi{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
  check(vkCreateFence(dev, &fi, nullptr, &ctx.fence), "vkCreateFence");
  const VkFence fence = ctx.fence;
  deletion.push([dev, fence]() { vkDestroyFence(dev, fence, nullptr); });
  return ctx;
}

}  // namespace yk6d::renderer
