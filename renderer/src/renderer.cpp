// Vulkan implementation of yk6d::renderer::Renderer. Layout of this file:
//   1. errors and the deletion queue       4. meshes and textures (upload once, reuse)
//   2. instance, device, validation        5. size-dependent targets (per frame slot)
//   3. pipelines                           6. render(): record N frames, one submit, read back
#include "yk6d/renderer/renderer.hpp"

#include <vulkan/vulkan.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <functional>
#include <opencv2/imgproc.hpp>

#include "gpu_types.hpp"
#include "vk_init.hpp"
#include "yk6d/renderer/projection.hpp"
#include "yk6d/shaders/background_frag.h"
#include "yk6d/shaders/background_vert.h"
#include "yk6d/shaders/mesh_frag.h"
#include "yk6d/shaders/mesh_frag_nogeom.h"
#include "yk6d/shaders/mesh_geom.h"
#include "yk6d/shaders/mesh_vert.h"

namespace yk6d::renderer {

namespace {

// ---------------------------------------------------------------------------------------------- 1. basics

class VkFailure : public Failure {
 public:
  using Failure::Failure;
};

void check(VkResult r, const char* what) {
  if (r != VK_SUCCESS) throw VkFailure(std::string("Vulkan: ") + what + " failed (" + vkinit::resultName(r) + ")");
}

// Destroys Vulkan objects in reverse creation order (vkguide's deletion queue).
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

struct Buffer {
  VkBuffer buffer = VK_NULL_HANDLE;
  VkDeviceMemory memory = VK_NULL_HANDLE;
  void* mapped = nullptr;
  VkDeviceSize size = 0;
  bool coherent = true;
};

struct Image {
  VkImage image = VK_NULL_HANDLE;
  VkDeviceMemory memory = VK_NULL_HANDLE;
  VkImageView view = VK_NULL_HANDLE;
};

constexpr VkFormat kColorFormat = VK_FORMAT_R8G8B8A8_UNORM;
constexpr VkFormat kDepthMetricFormat = VK_FORMAT_R32_SFLOAT;
constexpr VkFormat kIdFormat = VK_FORMAT_R16_UINT;
constexpr VkFormat kZBufferFormat = VK_FORMAT_D32_SFLOAT;
constexpr VkFormat kTextureFormat = VK_FORMAT_R8G8B8A8_UNORM;

std::atomic<int> g_validation_messages{0};

VKAPI_ATTR VkBool32 VKAPI_CALL debugCallback(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                             VkDebugUtilsMessageTypeFlagsEXT, const VkDebugUtilsMessengerCallbackDataEXT* data,
                                             void* user) {
  if (severity >= VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT) {
    static_cast<std::atomic<int>*>(user)->fetch_add(1);
    std::fprintf(stderr, "vulkan validation: %s\n", data->pMessage);
  }
  return VK_FALSE;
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

int mipLevels(int w, int h) {
  int levels = 1;
  while ((w > 1 || h > 1) && levels < 16) {
    w = std::max(1, w / 2);
    h = std::max(1, h / 2);
    ++levels;
  }
  return levels;
}

struct GpuTexture {
  Image image;
  VkDescriptorSet set = VK_NULL_HANDLE;
};

struct GpuSubMesh {
  std::uint32_t first_index = 0, index_count = 0;
  float diffuse[4];
  float specular[4];
  int texture = -1;  // index into Impl::textures
  bool blended = false;
};

struct GpuMesh {
  Buffer vertices, indices;
  std::vector<GpuSubMesh> submeshes;
};

// Images and buffers of one frame slot, all of the current target size.
struct Slot {
  Image color, depth_metric, ids, zbuffer;
  VkFramebuffer framebuffer = VK_NULL_HANDLE;
  Buffer readback;  // color | depth | ids, tightly packed
  Buffer upload;    // Frame::background_pixels staged for the copy into the colour target
  Buffer uniforms;  // FrameUniforms + DrawData[max_draws]
  VkDescriptorSet set0 = VK_NULL_HANDLE;
};

struct DrawItem {
  std::uint32_t mesh, submesh, draw_index;
  bool exact;  // through the geometry stage (Instance::exact_depth)
};

}  // namespace

// ------------------------------------------------------------------------------------------------- Impl

struct Renderer::Impl {
  DeviceInfo info;
  RenderTimings timings;
  int frames_in_flight = 8;
  int max_draws = 4096;
  bool independent_blend = false;
  bool geometry_stage = false;  // mesh.geom clamps depth to each triangle (see there)
  bool broken = false;          // a submission failed or timed out: the command buffer may still be pending

  VkInstance instance = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger = VK_NULL_HANDLE;
  VkPhysicalDevice physical = VK_NULL_HANDLE;
  VkPhysicalDeviceMemoryProperties mem_props{};
  VkDevice device = VK_NULL_HANDLE;
  VkQueue queue = VK_NULL_HANDLE;
  std::uint32_t queue_family = 0;
  VkCommandPool pool = VK_NULL_HANDLE;
  VkCommandBuffer cmd = VK_NULL_HANDLE;
  VkFence fence = VK_NULL_HANDLE;

  VkDescriptorSetLayout set0_layout = VK_NULL_HANDLE, set1_layout = VK_NULL_HANDLE;
  VkPipelineLayout pipeline_layout = VK_NULL_HANDLE;
  VkRenderPass render_pass = VK_NULL_HANDLE;       // clears every attachment
  VkRenderPass render_pass_load = VK_NULL_HANDLE;  // keeps the colour target (background copied in first)
  VkPipeline pipe_background = VK_NULL_HANDLE;
  struct MeshPipelines {
    VkPipeline opaque = VK_NULL_HANDLE, blend = VK_NULL_HANDLE;              // exact depth (geometry stage)
    VkPipeline opaque_fast = VK_NULL_HANDLE, blend_fast = VK_NULL_HANDLE;    // without it
  };
  MeshPipelines mesh_pipes[kMaxLights + 1];  // by light count (specialisation constant), built on first use
  VkShaderModule mesh_vs = VK_NULL_HANDLE, mesh_gs = VK_NULL_HANDLE, mesh_fs = VK_NULL_HANDLE, mesh_fs_fast = VK_NULL_HANDLE;
  VkSampler sampler_repeat = VK_NULL_HANDLE, sampler_clamp = VK_NULL_HANDLE;
  VkDescriptorPool slot_pool = VK_NULL_HANDLE;
  std::vector<VkDescriptorPool> texture_pools;
  int texture_pool_free = 0;

  std::vector<GpuTexture> textures;        // mesh textures and backgrounds; [0] = 1x1 white
  std::vector<std::uint32_t> backgrounds;  // TextureHandle -> index into textures
  std::vector<GpuMesh> meshes;

  VkExtent2D extent{0, 0};
  std::vector<Slot> slots;
  DeletionQueue targets_deletion;  // size-dependent, flushed on resize
  DeletionQueue deletion;          // everything else, flushed at destruction

  ~Impl() {
    if (broken) return;  // the device may never go idle: leak rather than hang
    if (device) vkDeviceWaitIdle(device);
    targets_deletion.flush();
    deletion.flush();
  }

  // ----------------------------------------------------------------------------------------- memory

  std::uint32_t memoryType(std::uint32_t bits, VkMemoryPropertyFlags want, VkMemoryPropertyFlags* got = nullptr) const {
    for (std::uint32_t i = 0; i < mem_props.memoryTypeCount; ++i) {
      if ((bits & (1u << i)) && (mem_props.memoryTypes[i].propertyFlags & want) == want) {
        if (got) *got = mem_props.memoryTypes[i].propertyFlags;
        return i;
      }
    }
    throw VkFailure("Vulkan: no memory type with the needed properties");
  }

  Buffer createBuffer(VkDeviceSize size, VkBufferUsageFlags usage, bool host_visible, DeletionQueue& dq) {
    Buffer b;
    b.size = size;
    auto ci = vkinit::buffer(size, usage);
    check(vkCreateBuffer(device, &ci, nullptr, &b.buffer), "vkCreateBuffer");
    VkMemoryRequirements req;
    vkGetBufferMemoryRequirements(device, b.buffer, &req);
    VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
    ai.allocationSize = req.size;
    VkMemoryPropertyFlags got = 0;
    if (host_visible) {
      // Prefer cached memory for readback (reading uncached memory on a discrete GPU is very slow).
      try {
        ai.memoryTypeIndex = memoryType(req.memoryTypeBits, VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_CACHED_BIT, &got);
      } catch (const VkFailure&) {
        ai.memoryTypeIndex = memoryType(req.memoryTypeBits, VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT, &got);
      }
    } else {
      ai.memoryTypeIndex = memoryType(req.memoryTypeBits, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT, &got);
    }
    check(vkAllocateMemory(device, &ai, nullptr, &b.memory), "vkAllocateMemory (buffer)");
    check(vkBindBufferMemory(device, b.buffer, b.memory, 0), "vkBindBufferMemory");
    if (host_visible) {
      check(vkMapMemory(device, b.memory, 0, VK_WHOLE_SIZE, 0, &b.mapped), "vkMapMemory");
      b.coherent = (got & VK_MEMORY_PROPERTY_HOST_COHERENT_BIT) != 0;
    }
    VkDevice dev = device;
    dq.push([dev, b]() {
      vkDestroyBuffer(dev, b.buffer, nullptr);
      vkFreeMemory(dev, b.memory, nullptr);  // unmaps implicitly
    });
    return b;
  }

  void flushBuffer(const Buffer& b) const {
    if (b.coherent) return;
    VkMappedMemoryRange r{VK_STRUCTURE_TYPE_MAPPED_MEMORY_RANGE};
    r.memory = b.memory;
    r.size = VK_WHOLE_SIZE;
    vkFlushMappedMemoryRanges(device, 1, &r);
  }
  void invalidateBuffer(const Buffer& b) const {
    if (b.coherent) return;
    VkMappedMemoryRange r{VK_STRUCTURE_TYPE_MAPPED_MEMORY_RANGE};
    r.memory = b.memory;
    r.size = VK_WHOLE_SIZE;
    vkInvalidateMappedMemoryRanges(device, 1, &r);
  }

  Image createImage(VkFormat format, VkImageUsageFlags usage, VkExtent2D ext, VkImageAspectFlags aspect, std::uint32_t mips,
                    DeletionQueue& dq) {
    Image img;
    auto ci = vkinit::image2d(format, usage, ext, mips);
    check(vkCreateImage(device, &ci, nullptr, &img.image), "vkCreateImage");
    VkMemoryRequirements req;
    vkGetImageMemoryRequirements(device, img.image, &req);
    VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
    ai.allocationSize = req.size;
    ai.memoryTypeIndex = memoryType(req.memoryTypeBits, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT);
    check(vkAllocateMemory(device, &ai, nullptr, &img.memory), "vkAllocateMemory (image)");
    check(vkBindImageMemory(device, img.image, img.memory, 0), "vkBindImageMemory");
    auto vi = vkinit::imageView2d(img.image, format, aspect, mips);
    check(vkCreateImageView(device, &vi, nullptr, &img.view), "vkCreateImageView");
    VkDevice dev = device;
    dq.push([dev, img]() {
      vkDestroyImageView(dev, img.view, nullptr);
      vkDestroyImage(dev, img.image, nullptr);
      vkFreeMemory(dev, img.memory, nullptr);
    });
    return img;
  }

  // Records into a one-off command buffer, submits and waits (uploads only; not on the frame path).
  void immediateSubmit(const std::function<void(VkCommandBuffer)>& record) {
    VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
    ai.commandPool = pool;
    ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
    ai.commandBufferCount = 1;
    VkCommandBuffer c;
    check(vkAllocateCommandBuffers(device, &ai, &c), "vkAllocateCommandBuffers");
    auto bi = vkinit::beginOneTime();
    vkBeginCommandBuffer(c, &bi);
    record(c);
    vkEndCommandBuffer(c);
    VkSubmitInfo si{VK_STRUCTURE_TYPE_SUBMIT_INFO};
    si.commandBufferCount = 1;
    si.pCommandBuffers = &c;
    check(vkQueueSubmit(queue, 1, &si, fence), "vkQueueSubmit (upload)");
    check(vkWaitForFences(device, 1, &fence, VK_TRUE, UINT64_MAX), "vkWaitForFences (upload)");
    vkResetFences(device, 1, &fence);
    vkFreeCommandBuffers(device, pool, 1, &c);
  }

  // ------------------------------------------------------------------------------ 2. instance, device

  void createInstance(bool validation) {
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
    const VkResult r = vkCreateInstance(&ci, nullptr, &instance);
    if (r == VK_ERROR_INCOMPATIBLE_DRIVER || r == VK_ERROR_INITIALIZATION_FAILED)
      throw VkFailure("Vulkan: no usable driver (install mesa-vulkan-drivers for the CPU driver lavapipe)");
    check(r, "vkCreateInstance");
    VkInstance inst = instance;
    deletion.push([inst]() { vkDestroyInstance(inst, nullptr); });
    if (validation) {
      auto create = reinterpret_cast<PFN_vkCreateDebugUtilsMessengerEXT>(vkGetInstanceProcAddr(instance, "vkCreateDebugUtilsMessengerEXT"));
      auto destroy = reinterpret_cast<PFN_vkDestroyDebugUtilsMessengerEXT>(vkGetInstanceProcAddr(instance, "vkDestroyDebugUtilsMessengerEXT"));
      VkDebugUtilsMessengerCreateInfoEXT mi{VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
      mi.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
      mi.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                       VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT;
      mi.pfnUserCallback = debugCallback;
      mi.pUserData = &g_validation_messages;
      if (create && destroy) {
        check(create(instance, &mi, nullptr, &messenger), "vkCreateDebugUtilsMessengerEXT");
        VkDebugUtilsMessengerEXT m = messenger;
        deletion.push([inst, m, destroy]() { destroy(inst, m, nullptr); });
      }
    }
  }

  void pickDevice(const std::string& preference) {
    std::uint32_t n = 0;
    vkEnumeratePhysicalDevices(instance, &n, nullptr);
    std::vector<VkPhysicalDevice> devs(n);
    vkEnumeratePhysicalDevices(instance, &n, devs.data());
    int best_score = -1;
    std::string names;
    for (VkPhysicalDevice d : devs) {
      VkPhysicalDeviceProperties p;
      vkGetPhysicalDeviceProperties(d, &p);
      names += (names.empty() ? "" : ", ") + std::string(p.deviceName);
      std::uint32_t qn = 0;
      vkGetPhysicalDeviceQueueFamilyProperties(d, &qn, nullptr);
      std::vector<VkQueueFamilyProperties> qf(qn);
      vkGetPhysicalDeviceQueueFamilyProperties(d, &qn, qf.data());
      int family = -1;
      for (std::uint32_t i = 0; i < qn; ++i)
        if (qf[i].queueFlags & VK_QUEUE_GRAPHICS_BIT) { family = static_cast<int>(i); break; }
      if (family < 0 || p.apiVersion < VK_API_VERSION_1_2) continue;  // shaders are SPIR-V 1.5 (Vulkan 1.2)
      const bool is_cpu = p.deviceType == VK_PHYSICAL_DEVICE_TYPE_CPU;
      int score;
      if (preference == "cpu") score = is_cpu ? 10 : -1;
      else if (preference == "gpu") score = is_cpu ? -1 : (p.deviceType == VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU ? 10 : 5);
      else if (!preference.empty() && preference != "auto") score = std::string(p.deviceName).find(preference) != std::string::npos ? 10 : -1;
      else score = p.deviceType == VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU ? 4
                 : p.deviceType == VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU ? 3
                 : p.deviceType == VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU ? 2 : 1;
      if (score > best_score) {
        best_score = score;
        physical = d;
        queue_family = static_cast<std::uint32_t>(family);
        info.name = p.deviceName;
        info.type = deviceTypeName(p.deviceType);
        info.api_version = p.apiVersion;
        info.max_image_size = std::min(p.limits.maxImageDimension2D, std::min(p.limits.maxFramebufferWidth, p.limits.maxFramebufferHeight));
      }
    }
    if (!physical) {
      if (devs.empty()) throw VkFailure("Vulkan: no device found (install mesa-vulkan-drivers for the CPU driver lavapipe)");
      throw VkFailure("Vulkan: no device matches '" + preference + "' (devices: " + names + ")");
    }
    VkPhysicalDeviceDriverProperties drv{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES};
    VkPhysicalDeviceProperties2 p2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2};
    p2.pNext = &drv;
    vkGetPhysicalDeviceProperties2(physical, &p2);
    info.driver = drv.driverName;
    vkGetPhysicalDeviceMemoryProperties(physical, &mem_props);
    for (VkFormat f : {kColorFormat, kDepthMetricFormat, kIdFormat}) {
      VkFormatProperties fp;
      vkGetPhysicalDeviceFormatProperties(physical, f, &fp);
      if (!(fp.optimalTilingFeatures & VK_FORMAT_FEATURE_COLOR_ATTACHMENT_BIT))
        throw VkFailure("Vulkan: device '" + info.name + "' cannot render to a needed format (" + std::to_string(f) + ")");
    }
    VkFormatProperties zp;
    vkGetPhysicalDeviceFormatProperties(physical, kZBufferFormat, &zp);
    if (!(zp.optimalTilingFeatures & VK_FORMAT_FEATURE_DEPTH_STENCIL_ATTACHMENT_BIT))
      throw VkFailure("Vulkan: device '" + info.name + "' has no D32_SFLOAT depth buffer");
  }

  void createDevice() {
    VkPhysicalDeviceFeatures supported;
    vkGetPhysicalDeviceFeatures(physical, &supported);
    VkPhysicalDeviceFeatures enabled{};
    independent_blend = supported.independentBlend == VK_TRUE;
    enabled.independentBlend = supported.independentBlend;
    // $YK6D_VK_NO_GEOMETRY_STAGE=1 forces the fallback path (for comparison and for drivers with a slow one).
    const char* no_gs = std::getenv("YK6D_VK_NO_GEOMETRY_STAGE");
    geometry_stage = supported.geometryShader == VK_TRUE && !(no_gs && std::string(no_gs) == "1");
    enabled.geometryShader = geometry_stage ? VK_TRUE : VK_FALSE;
    const float prio = 1.0f;
    VkDeviceQueueCreateInfo qi{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
    qi.queueFamilyIndex = queue_family;
    qi.queueCount = 1;
    qi.pQueuePriorities = &prio;
    VkDeviceCreateInfo ci{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
    ci.queueCreateInfoCount = 1;
    ci.pQueueCreateInfos = &qi;
    ci.pEnabledFeatures = &enabled;
    check(vkCreateDevice(physical, &ci, nullptr, &device), "vkCreateDevice");
    VkDevice dev = device;
    deletion.push([dev]() { vkDestroyDevice(dev, nullptr); });
    vkGetDeviceQueue(device, queue_family, 0, &queue);

    VkCommandPoolCreateInfo pi{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
    pi.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
    pi.queueFamilyIndex = queue_family;
    check(vkCreateCommandPool(device, &pi, nullptr, &pool), "vkCreateCommandPool");
    VkCommandPool p = pool;
    deletion.push([dev, p]() { vkDestroyCommandPool(dev, p, nullptr); });
    VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
    ai.commandPool = pool;
    ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
    ai.commandBufferCount = 1;
    check(vkAllocateCommandBuffers(device, &ai, &cmd), "vkAllocateCommandBuffers");
    VkFenceCreateInfo fi{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    check(vkCreateFence(device, &fi, nullptr, &fence), "vkCreateFence");
    VkFence f = fence;
    deletion.push([dev, f]() { vkDestroyFence(dev, f, nullptr); });
  }

  // ------------------------------------------------------------------------------------- 3. pipelines

  VkShaderModule shaderModule(const std::uint32_t* code, size_t bytes, const char* name, DeletionQueue& dq) {
    VkShaderModuleCreateInfo ci{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
    ci.codeSize = bytes;
    ci.pCode = code;
    VkShaderModule m;
    const VkResult r = vkCreateShaderModule(device, &ci, nullptr, &m);
    if (r != VK_SUCCESS) throw VkFailure(std::string("Vulkan: shader ") + name + " failed to load (" + vkinit::resultName(r) + ")");
    VkDevice dev = device;
    dq.push([dev, m]() { vkDestroyShaderModule(dev, m, nullptr); });
    return m;
  }

  void createLayouts() {
    VkDevice dev = device;
    VkDescriptorSetLayoutBinding b0[2]{};
    b0[0].binding = 0;
    b0[0].descriptorType = VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER;
    b0[0].descriptorCount = 1;
    b0[0].stageFlags = VK_SHADER_STAGE_VERTEX_BIT | VK_SHADER_STAGE_GEOMETRY_BIT | VK_SHADER_STAGE_FRAGMENT_BIT;
    b0[1] = b0[0];
    b0[1].binding = 1;
    b0[1].descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
    VkDescriptorSetLayoutCreateInfo li{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
    li.bindingCount = 2;
    li.pBindings = b0;
    check(vkCreateDescriptorSetLayout(device, &li, nullptr, &set0_layout), "vkCreateDescriptorSetLayout");
    VkDescriptorSetLayout l0 = set0_layout;
    deletion.push([dev, l0]() { vkDestroyDescriptorSetLayout(dev, l0, nullptr); });

    VkDescriptorSetLayoutBinding b1{};
    b1.binding = 0;
    b1.descriptorType = VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER;
    b1.descriptorCount = 1;
    b1.stageFlags = VK_SHADER_STAGE_FRAGMENT_BIT;
    li.bindingCount = 1;
    li.pBindings = &b1;
    check(vkCreateDescriptorSetLayout(device, &li, nullptr, &set1_layout), "vkCreateDescriptorSetLayout");
    VkDescriptorSetLayout l1 = set1_layout;
    deletion.push([dev, l1]() { vkDestroyDescriptorSetLayout(dev, l1, nullptr); });

    VkPushConstantRange pc{VK_SHADER_STAGE_VERTEX_BIT | VK_SHADER_STAGE_FRAGMENT_BIT, 0, sizeof(gpu::PushConstants)};
    VkDescriptorSetLayout sets[2] = {set0_layout, set1_layout};
    VkPipelineLayoutCreateInfo pi{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
    pi.setLayoutCount = 2;
    pi.pSetLayouts = sets;
    pi.pushConstantRangeCount = 1;
    pi.pPushConstantRanges = &pc;
    check(vkCreatePipelineLayout(device, &pi, nullptr, &pipeline_layout), "vkCreatePipelineLayout");
    VkPipelineLayout pl = pipeline_layout;
    deletion.push([dev, pl]() { vkDestroyPipelineLayout(dev, pl, nullptr); });

    for (VkSamplerAddressMode mode : {VK_SAMPLER_ADDRESS_MODE_REPEAT, VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE}) {
      auto si = vkinit::sampler(mode, 16.0f);
      VkSampler s;
      check(vkCreateSampler(device, &si, nullptr, &s), "vkCreateSampler");
      deletion.push([dev, s]() { vkDestroySampler(dev, s, nullptr); });
      (mode == VK_SAMPLER_ADDRESS_MODE_REPEAT ? sampler_repeat : sampler_clamp) = s;
    }
  }

  void createRenderPasses() {
    render_pass = createRenderPass(/*load_color=*/false);
    render_pass_load = createRenderPass(/*load_color=*/true);
  }

  VkRenderPass createRenderPass(bool load_color) {
    VkAttachmentDescription att[4]{};
    const VkFormat formats[4] = {kColorFormat, kDepthMetricFormat, kIdFormat, kZBufferFormat};
    for (int i = 0; i < 4; ++i) {
      att[i].format = formats[i];
      att[i].samples = VK_SAMPLE_COUNT_1_BIT;
      att[i].loadOp = VK_ATTACHMENT_LOAD_OP_CLEAR;
      att[i].storeOp = i < 3 ? VK_ATTACHMENT_STORE_OP_STORE : VK_ATTACHMENT_STORE_OP_DONT_CARE;
      att[i].stencilLoadOp = VK_ATTACHMENT_LOAD_OP_DONT_CARE;
      att[i].stencilStoreOp = VK_ATTACHMENT_STORE_OP_DONT_CARE;
      att[i].initialLayout = VK_IMAGE_LAYOUT_UNDEFINED;
      att[i].finalLayout = i < 3 ? VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL : VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL;
    }
    if (load_color) {
      att[0].loadOp = VK_ATTACHMENT_LOAD_OP_LOAD;
      att[0].initialLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
    }
    VkAttachmentReference color_refs[3] = {{0, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL},
                                           {1, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL},
                                           {2, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL}};
    VkAttachmentReference depth_ref{3, VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL};
    VkSubpassDescription sub{};
    sub.pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS;
    sub.colorAttachmentCount = 3;
    sub.pColorAttachments = color_refs;
    sub.pDepthStencilAttachment = &depth_ref;
    VkSubpassDependency deps[2]{};
    // Previous copies out of these images (and the background copy in) finish before the pass writes them.
    deps[0].srcSubpass = VK_SUBPASS_EXTERNAL;
    deps[0].dstSubpass = 0;
    deps[0].srcStageMask = VK_PIPELINE_STAGE_TRANSFER_BIT | VK_PIPELINE_STAGE_LATE_FRAGMENT_TESTS_BIT;
    deps[0].dstStageMask = VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT | VK_PIPELINE_STAGE_EARLY_FRAGMENT_TESTS_BIT;
    deps[0].srcAccessMask = VK_ACCESS_TRANSFER_READ_BIT | VK_ACCESS_TRANSFER_WRITE_BIT | VK_ACCESS_DEPTH_STENCIL_ATTACHMENT_WRITE_BIT;
    deps[0].dstAccessMask = VK_ACCESS_COLOR_ATTACHMENT_READ_BIT | VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT |
                            VK_ACCESS_DEPTH_STENCIL_ATTACHMENT_READ_BIT | VK_ACCESS_DEPTH_STENCIL_ATTACHMENT_WRITE_BIT;
    // Attachment writes finish before the copy to the readback buffer.
    deps[1].srcSubpass = 0;
    deps[1].dstSubpass = VK_SUBPASS_EXTERNAL;
    deps[1].srcStageMask = VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT;
    deps[1].dstStageMask = VK_PIPELINE_STAGE_TRANSFER_BIT;
    deps[1].srcAccessMask = VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT;
    deps[1].dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT;
    VkRenderPassCreateInfo ci{VK_STRUCTURE_TYPE_RENDER_PASS_CREATE_INFO};
    ci.attachmentCount = 4;
    ci.pAttachments = att;
    ci.subpassCount = 1;
    ci.pSubpasses = &sub;
    ci.dependencyCount = 2;
    ci.pDependencies = deps;
    VkRenderPass rp;
    check(vkCreateRenderPass(device, &ci, nullptr, &rp), "vkCreateRenderPass");
    VkDevice dev = device;
    deletion.push([dev, rp]() { vkDestroyRenderPass(dev, rp, nullptr); });
    return rp;
  }

  VkPipeline createPipeline(VkShaderModule vs, VkShaderModule gs, VkShaderModule fs, bool mesh, bool blend, int num_lights = 0) {
    VkPipelineShaderStageCreateInfo stages[3] = {vkinit::shaderStage(VK_SHADER_STAGE_VERTEX_BIT, vs),
                                                 vkinit::shaderStage(VK_SHADER_STAGE_FRAGMENT_BIT, fs),
                                                 vkinit::shaderStage(VK_SHADER_STAGE_GEOMETRY_BIT, gs)};
    const std::int32_t lights_const = num_lights;
    VkSpecializationMapEntry spec_entry{0, 0, sizeof(std::int32_t)};
    VkSpecializationInfo spec{1, &spec_entry, sizeof(std::int32_t), &lights_const};
    if (mesh) stages[1].pSpecializationInfo = &spec;
    VkVertexInputBindingDescription binding{0, sizeof(gpu::Vertex), VK_VERTEX_INPUT_RATE_VERTEX};
    VkVertexInputAttributeDescription attrs[4] = {
        {0, 0, VK_FORMAT_R32G32B32_SFLOAT, offsetof(gpu::Vertex, pos)},
        {1, 0, VK_FORMAT_R32G32B32_SFLOAT, offsetof(gpu::Vertex, normal)},
        {2, 0, VK_FORMAT_R32G32_SFLOAT, offsetof(gpu::Vertex, uv)},
        {3, 0, VK_FORMAT_R8G8B8A8_UNORM, offsetof(gpu::Vertex, color)}};
    VkPipelineVertexInputStateCreateInfo vi{VK_STRUCTURE_TYPE_PIPELINE_VERTEX_INPUT_STATE_CREATE_INFO};
    if (mesh) {
      vi.vertexBindingDescriptionCount = 1;
      vi.pVertexBindingDescriptions = &binding;
      vi.vertexAttributeDescriptionCount = 4;
      vi.pVertexAttributeDescriptions = attrs;
    }
    VkPipelineInputAssemblyStateCreateInfo ia{VK_STRUCTURE_TYPE_PIPELINE_INPUT_ASSEMBLY_STATE_CREATE_INFO};
    ia.topology = VK_PRIMITIVE_TOPOLOGY_TRIANGLE_LIST;
    VkPipelineViewportStateCreateInfo vp{VK_STRUCTURE_TYPE_PIPELINE_VIEWPORT_STATE_CREATE_INFO};
    vp.viewportCount = 1;
    vp.scissorCount = 1;
    VkPipelineRasterizationStateCreateInfo rs{VK_STRUCTURE_TYPE_PIPELINE_RASTERIZATION_STATE_CREATE_INFO};
    rs.polygonMode = VK_POLYGON_MODE_FILL;
    rs.cullMode = VK_CULL_MODE_NONE;  // CAD winding is unreliable; silhouettes must be complete
    rs.frontFace = VK_FRONT_FACE_COUNTER_CLOCKWISE;
    rs.lineWidth = 1.0f;
    VkPipelineMultisampleStateCreateInfo ms{VK_STRUCTURE_TYPE_PIPELINE_MULTISAMPLE_STATE_CREATE_INFO};
    ms.rasterizationSamples = VK_SAMPLE_COUNT_1_BIT;
    VkPipelineDepthStencilStateCreateInfo ds{VK_STRUCTURE_TYPE_PIPELINE_DEPTH_STENCIL_STATE_CREATE_INFO};
    ds.depthTestEnable = mesh ? VK_TRUE : VK_FALSE;
    ds.depthWriteEnable = mesh ? VK_TRUE : VK_FALSE;
    ds.depthCompareOp = VK_COMPARE_OP_LESS;
    VkPipelineColorBlendAttachmentState cb[3]{};
    for (auto& c : cb) c.colorWriteMask = 0xf;
    // Background: depth and id keep their clear values (the shader writes the same zeros where the device
    // lacks independentBlend, which requires identical attachment states).
    if (!mesh && independent_blend) cb[1].colorWriteMask = cb[2].colorWriteMask = 0;
    if (blend) {
      cb[0].blendEnable = VK_TRUE;
      cb[0].srcColorBlendFactor = VK_BLEND_FACTOR_SRC_ALPHA;
      cb[0].dstColorBlendFactor = VK_BLEND_FACTOR_ONE_MINUS_SRC_ALPHA;
      cb[0].colorBlendOp = VK_BLEND_OP_ADD;
      cb[0].srcAlphaBlendFactor = VK_BLEND_FACTOR_ONE;
      cb[0].dstAlphaBlendFactor = VK_BLEND_FACTOR_ONE_MINUS_SRC_ALPHA;
      cb[0].alphaBlendOp = VK_BLEND_OP_ADD;
    }
    VkPipelineColorBlendStateCreateInfo cbs{VK_STRUCTURE_TYPE_PIPELINE_COLOR_BLEND_STATE_CREATE_INFO};
    cbs.attachmentCount = 3;
    cbs.pAttachments = cb;
    VkDynamicState dyn[2] = {VK_DYNAMIC_STATE_VIEWPORT, VK_DYNAMIC_STATE_SCISSOR};
    VkPipelineDynamicStateCreateInfo dy{VK_STRUCTURE_TYPE_PIPELINE_DYNAMIC_STATE_CREATE_INFO};
    dy.dynamicStateCount = 2;
    dy.pDynamicStates = dyn;
    VkGraphicsPipelineCreateInfo ci{VK_STRUCTURE_TYPE_GRAPHICS_PIPELINE_CREATE_INFO};
    ci.stageCount = gs ? 3 : 2;
    ci.pStages = stages;
    ci.pVertexInputState = &vi;
    ci.pInputAssemblyState = &ia;
    ci.pViewportState = &vp;
    ci.pRasterizationState = &rs;
    ci.pMultisampleState = &ms;
    ci.pDepthStencilState = &ds;
    ci.pColorBlendState = &cbs;
    ci.pDynamicState = &dy;
    ci.layout = pipeline_layout;
    ci.renderPass = render_pass;
    VkPipeline p;
    check(vkCreateGraphicsPipelines(device, VK_NULL_HANDLE, 1, &ci, nullptr, &p), "vkCreateGraphicsPipelines");
    VkDevice dev = device;
    deletion.push([dev, p]() { vkDestroyPipeline(dev, p, nullptr); });
    return p;
  }

  void createPipelines() {
    // Mesh shader modules stay alive: mesh pipelines are built per light count on first use.
    mesh_vs = shaderModule(spv_mesh_vert, sizeof(spv_mesh_vert), "mesh.vert", deletion);
    mesh_fs_fast = shaderModule(spv_mesh_frag_nogeom, sizeof(spv_mesh_frag_nogeom), "mesh.frag (no geometry stage)", deletion);
    if (geometry_stage) {
      mesh_gs = shaderModule(spv_mesh_geom, sizeof(spv_mesh_geom), "mesh.geom", deletion);
      mesh_fs = shaderModule(spv_mesh_frag, sizeof(spv_mesh_frag), "mesh.frag", deletion);
    }
    DeletionQueue modules;
    VkShaderModule bv = shaderModule(spv_background_vert, sizeof(spv_background_vert), "background.vert", modules);
    VkShaderModule bf = shaderModule(spv_background_frag, sizeof(spv_background_frag), "background.frag", modules);
    pipe_background = createPipeline(bv, VK_NULL_HANDLE, bf, /*mesh=*/false, /*blend=*/false);
    modules.flush();
    meshPipelines(1);  // the common case, so the first frame does not pay for it
  }

  const MeshPipelines& meshPipelines(int num_lights) {
    MeshPipelines& p = mesh_pipes[num_lights];
    if (!p.opaque) {
      p.opaque_fast = createPipeline(mesh_vs, VK_NULL_HANDLE, mesh_fs_fast, /*mesh=*/true, /*blend=*/false, num_lights);
      p.blend_fast = independent_blend ? createPipeline(mesh_vs, VK_NULL_HANDLE, mesh_fs_fast, true, true, num_lights) : p.opaque_fast;
      if (geometry_stage) {
        p.opaque = createPipeline(mesh_vs, mesh_gs, mesh_fs, /*mesh=*/true, /*blend=*/false, num_lights);
        p.blend = independent_blend ? createPipeline(mesh_vs, mesh_gs, mesh_fs, /*mesh=*/true, /*blend=*/true, num_lights) : p.opaque;
      } else {
        p.opaque = p.opaque_fast;
        p.blend = p.blend_fast;
      }
    }
    return p;
  }

  void createSlotResources() {
    VkDevice dev = device;
    VkDescriptorPoolSize sizes[2] = {{VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, static_cast<std::uint32_t>(frames_in_flight)},
                                     {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, static_cast<std::uint32_t>(frames_in_flight)}};
    VkDescriptorPoolCreateInfo pi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
    pi.maxSets = static_cast<std::uint32_t>(frames_in_flight);
    pi.poolSizeCount = 2;
    pi.pPoolSizes = sizes;
    check(vkCreateDescriptorPool(device, &pi, nullptr, &slot_pool), "vkCreateDescriptorPool");
    VkDescriptorPool sp = slot_pool;
    deletion.push([dev, sp]() { vkDestroyDescriptorPool(dev, sp, nullptr); });
    slots.resize(frames_in_flight);
    const VkDeviceSize ubo_size = (sizeof(gpu::FrameUniforms) + 255) / 256 * 256;
    for (Slot& s : slots) {
      s.uniforms = createBuffer(ubo_size + sizeof(gpu::DrawData) * max_draws,
                                VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT | VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true, deletion);
      VkDescriptorSetAllocateInfo ai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
      ai.descriptorPool = slot_pool;
      ai.descriptorSetCount = 1;
      ai.pSetLayouts = &set0_layout;
      check(vkAllocateDescriptorSets(device, &ai, &s.set0), "vkAllocateDescriptorSets");
      VkDescriptorBufferInfo ubo{s.uniforms.buffer, 0, sizeof(gpu::FrameUniforms)};
      VkDescriptorBufferInfo ssbo{s.uniforms.buffer, ubo_size, sizeof(gpu::DrawData) * max_draws};
      VkWriteDescriptorSet w[2]{};
      for (int i = 0; i < 2; ++i) {
        w[i].sType = VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET;
        w[i].dstSet = s.set0;
        w[i].dstBinding = static_cast<std::uint32_t>(i);
        w[i].descriptorCount = 1;
      }
      w[0].descriptorType = VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER;
      w[0].pBufferInfo = &ubo;
      w[1].descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
      w[1].pBufferInfo = &ssbo;
      vkUpdateDescriptorSets(device, 2, w, 0, nullptr);
    }
  }

  // --------------------------------------------------------------------------- 4. meshes and textures

  VkDescriptorSet allocateTextureSet() {
    if (texture_pool_free == 0) {
      constexpr std::uint32_t kSetsPerPool = 256;
      VkDescriptorPoolSize size{VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, kSetsPerPool};
      VkDescriptorPoolCreateInfo pi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
      pi.maxSets = kSetsPerPool;
      pi.poolSizeCount = 1;
      pi.pPoolSizes = &size;
      VkDescriptorPool p;
      check(vkCreateDescriptorPool(device, &pi, nullptr, &p), "vkCreateDescriptorPool (textures)");
      VkDevice dev = device;
      deletion.push([dev, p]() { vkDestroyDescriptorPool(dev, p, nullptr); });
      texture_pools.push_back(p);
      texture_pool_free = kSetsPerPool;
    }
    VkDescriptorSetAllocateInfo ai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
    ai.descriptorPool = texture_pools.back();
    ai.descriptorSetCount = 1;
    ai.pSetLayouts = &set1_layout;
    VkDescriptorSet set;
    check(vkAllocateDescriptorSets(device, &ai, &set), "vkAllocateDescriptorSets (texture)");
    --texture_pool_free;
    return set;
  }

  // Uploads an RGBA8 image with a full mip chain (levels made on the CPU with area averaging).
  std::uint32_t uploadTexture(int w, int h, const std::uint8_t* rgba, VkSampler sampler) {
    if (w <= 0 || h <= 0 || !rgba) throw VkFailure("texture has no pixels");
    if (static_cast<std::uint32_t>(std::max(w, h)) > info.max_image_size)
      throw VkFailure("texture " + std::to_string(w) + "x" + std::to_string(h) + " exceeds the device limit " +
                      std::to_string(info.max_image_size));
    const int levels = mipLevels(w, h);
    std::vector<cv::Mat> mips;
    mips.emplace_back(h, w, CV_8UC4, const_cast<std::uint8_t*>(rgba));
    for (int l = 1; l < levels; ++l) {
      cv::Mat next;
      cv::resize(mips.back(), next, cv::Size(std::max(1, mips.back().cols / 2), std::max(1, mips.back().rows / 2)), 0, 0, cv::INTER_AREA);
      mips.push_back(next);
    }
    VkDeviceSize total = 0;
    for (const auto& m : mips) total += m.total() * 4;
    DeletionQueue staging_dq;
    Buffer staging = createBuffer(total, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true, staging_dq);
    std::vector<VkBufferImageCopy> regions;
    VkDeviceSize off = 0;
    for (int l = 0; l < levels; ++l) {
      const cv::Mat& m = mips[l];
      for (int r = 0; r < m.rows; ++r)
        std::memcpy(static_cast<std::uint8_t*>(staging.mapped) + off + static_cast<VkDeviceSize>(r) * m.cols * 4, m.ptr(r), m.cols * 4);
      VkBufferImageCopy c{};
      c.bufferOffset = off;
      c.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, static_cast<std::uint32_t>(l), 0, 1};
      c.imageExtent = {static_cast<std::uint32_t>(m.cols), static_cast<std::uint32_t>(m.rows), 1};
      regions.push_back(c);
      off += m.total() * 4;
    }
    flushBuffer(staging);
    GpuTexture tex;
    tex.image = createImage(kTextureFormat, VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT,
                            {static_cast<std::uint32_t>(w), static_cast<std::uint32_t>(h)}, VK_IMAGE_ASPECT_COLOR_BIT,
                            static_cast<std::uint32_t>(levels), deletion);
    immediateSubmit([&](VkCommandBuffer c) {
      auto to_dst = vkinit::imageBarrier(tex.image.image, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 0,
                                         VK_ACCESS_TRANSFER_WRITE_BIT, 0, static_cast<std::uint32_t>(levels));
      vkCmdPipelineBarrier(c, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 0, nullptr, 0, nullptr, 1, &to_dst);
      vkCmdCopyBufferToImage(c, staging.buffer, tex.image.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                             static_cast<std::uint32_t>(regions.size()), regions.data());
      auto to_read = vkinit::imageBarrier(tex.image.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL,
                                          VK_ACCESS_TRANSFER_WRITE_BIT, VK_ACCESS_SHADER_READ_BIT, 0, static_cast<std::uint32_t>(levels));
      vkCmdPipelineBarrier(c, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_FRAGMENT_SHADER_BIT, 0, 0, nullptr, 0, nullptr, 1, &to_read);
    });
    staging_dq.flush();
    tex.set = allocateTextureSet();
    VkDescriptorImageInfo ii{sampler, tex.image.view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkWriteDescriptorSet wr{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
    wr.dstSet = tex.set;
    wr.dstBinding = 0;
    wr.descriptorCount = 1;
    wr.descriptorType = VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER;
    wr.pImageInfo = &ii;
    vkUpdateDescriptorSets(device, 1, &wr, 0, nullptr);
    textures.push_back(tex);
    return static_cast<std::uint32_t>(textures.size() - 1);
  }

  Buffer uploadBuffer(const void* data, VkDeviceSize size, VkBufferUsageFlags usage) {
    DeletionQueue staging_dq;
    Buffer staging = createBuffer(size, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true, staging_dq);
    std::memcpy(staging.mapped, data, size);
    flushBuffer(staging);
    Buffer dst = createBuffer(size, usage | VK_BUFFER_USAGE_TRANSFER_DST_BIT, false, deletion);
    immediateSubmit([&](VkCommandBuffer c) {
      VkBufferCopy region{0, 0, size};
      vkCmdCopyBuffer(c, staging.buffer, dst.buffer, 1, &region);
      VkBufferMemoryBarrier b{VK_STRUCTURE_TYPE_BUFFER_MEMORY_BARRIER};
      b.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
      b.dstAccessMask = VK_ACCESS_VERTEX_ATTRIBUTE_READ_BIT | VK_ACCESS_INDEX_READ_BIT;
      b.srcQueueFamilyIndex = b.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
      b.buffer = dst.buffer;
      b.size = VK_WHOLE_SIZE;
      vkCmdPipelineBarrier(c, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_VERTEX_INPUT_BIT, 0, 0, nullptr, 1, &b, 0, nullptr);
    });
    staging_dq.flush();
    return dst;
  }

  MeshHandle addMesh(const model::Mesh& mesh) {
    if (mesh.indices.empty() || mesh.positions.empty()) throw VkFailure("mesh has no triangles");
    const size_t n = mesh.positions.size();
    std::vector<gpu::Vertex> verts(n);
    for (size_t i = 0; i < n; ++i) {
      gpu::Vertex& v = verts[i];
      for (int k = 0; k < 3; ++k) {
        v.pos[k] = mesh.positions[i][k];
        v.normal[k] = i < mesh.normals.size() ? mesh.normals[i][k] : 0.0f;
      }
      v.uv[0] = i < mesh.uvs.size() ? mesh.uvs[i].x() : 0.0f;
      v.uv[1] = i < mesh.uvs.size() ? mesh.uvs[i].y() : 0.0f;
      for (int k = 0; k < 4; ++k) {
        const float c = i < mesh.colors.size() ? mesh.colors[i][k] : 1.0f;
        v.color[k] = static_cast<std::uint8_t>(std::lround(std::clamp(c, 0.0f, 1.0f) * 255.0f));
      }
    }
    for (auto idx : mesh.indices)
      if (idx >= n) throw VkFailure("mesh index out of range");
    GpuMesh gm;
    gm.vertices = uploadBuffer(verts.data(), verts.size() * sizeof(gpu::Vertex), VK_BUFFER_USAGE_VERTEX_BUFFER_BIT);
    gm.indices = uploadBuffer(mesh.indices.data(), mesh.indices.size() * sizeof(std::uint32_t), VK_BUFFER_USAGE_INDEX_BUFFER_BIT);
    std::vector<int> tex_map(mesh.textures.size(), -1);
    for (size_t t = 0; t < mesh.textures.size(); ++t) {
      const auto& tx = mesh.textures[t];
      if (tx.width > 0 && tx.height > 0 && tx.rgba.size() == static_cast<size_t>(tx.width) * tx.height * 4)
        tex_map[t] = static_cast<int>(uploadTexture(tx.width, tx.height, tx.rgba.data(), sampler_repeat));
    }
    std::vector<model::SubMesh> subs = mesh.submeshes;
    if (subs.empty()) subs.push_back({0, static_cast<std::uint32_t>(mesh.indices.size()), 0});
    for (const auto& sm : subs) {
      if (sm.first_index + sm.index_count > mesh.indices.size()) throw VkFailure("sub-mesh range out of bounds");
      GpuSubMesh g;
      g.first_index = sm.first_index;
      g.index_count = sm.index_count;
      const model::Material mat = sm.material >= 0 && sm.material < static_cast<int>(mesh.materials.size())
                                      ? mesh.materials[sm.material] : model::Material{};
      for (int k = 0; k < 3; ++k) {
        g.diffuse[k] = mat.diffuse[k];
        g.specular[k] = mat.specular[k];
      }
      g.diffuse[3] = mat.opacity;
      g.specular[3] = mat.shininess;
      g.texture = mat.texture >= 0 && mat.texture < static_cast<int>(tex_map.size()) ? tex_map[mat.texture] : -1;
      g.blended = mat.opacity < 0.999f;
      gm.submeshes.push_back(g);
    }
    meshes.push_back(std::move(gm));
    return static_cast<MeshHandle>(meshes.size() - 1);
  }

  // ------------------------------------------------------------------------------------ 5. targets

  void ensureTargets(VkExtent2D ext) {
    if (ext.width == extent.width && ext.height == extent.height) return;
    vkDeviceWaitIdle(device);
    targets_deletion.flush();
    extent = {0, 0};  // until every slot is rebuilt: a failure below must not leave stale handles in use
    const VkDeviceSize pixels = static_cast<VkDeviceSize>(ext.width) * ext.height;
    for (Slot& s : slots) {
      const VkImageUsageFlags att = VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT | VK_IMAGE_USAGE_TRANSFER_SRC_BIT;
      s.color = createImage(kColorFormat, att | VK_IMAGE_USAGE_TRANSFER_DST_BIT, ext, VK_IMAGE_ASPECT_COLOR_BIT, 1, targets_deletion);
      s.depth_metric = createImage(kDepthMetricFormat, att, ext, VK_IMAGE_ASPECT_COLOR_BIT, 1, targets_deletion);
      s.ids = createImage(kIdFormat, att, ext, VK_IMAGE_ASPECT_COLOR_BIT, 1, targets_deletion);
      s.zbuffer = createImage(kZBufferFormat, VK_IMAGE_USAGE_DEPTH_STENCIL_ATTACHMENT_BIT, ext, VK_IMAGE_ASPECT_DEPTH_BIT, 1, targets_deletion);
      VkImageView views[4] = {s.color.view, s.depth_metric.view, s.ids.view, s.zbuffer.view};
      VkFramebufferCreateInfo fi{VK_STRUCTURE_TYPE_FRAMEBUFFER_CREATE_INFO};
      fi.renderPass = render_pass;
      fi.attachmentCount = 4;
      fi.pAttachments = views;
      fi.width = ext.width;
      fi.height = ext.height;
      fi.layers = 1;
      check(vkCreateFramebuffer(device, &fi, nullptr, &s.framebuffer), "vkCreateFramebuffer");
      VkDevice dev = device;
      VkFramebuffer fb = s.framebuffer;
      targets_deletion.push([dev, fb]() { vkDestroyFramebuffer(dev, fb, nullptr); });
      s.readback = createBuffer(pixels * (4 + 4 + 2), VK_BUFFER_USAGE_TRANSFER_DST_BIT, true, targets_deletion);
      s.upload = createBuffer(pixels * 4, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true, targets_deletion);
    }
    extent = ext;
  }

  // ------------------------------------------------------------------------------------- 6. render

  void validateFrame(const Frame& f) const {
    const auto& cam = f.camera;
    if (cam.width <= 0 || cam.height <= 0)
      throw Failure("frame: image size " + std::to_string(cam.width) + "x" + std::to_string(cam.height) + " is empty");
    if (static_cast<std::uint32_t>(std::max(cam.width, cam.height)) > info.max_image_size)
      throw Failure("frame: image size " + std::to_string(cam.width) + "x" + std::to_string(cam.height) +
                    " exceeds the device limit " + std::to_string(info.max_image_size));
    if (!cam.valid()) throw Failure("frame: camera K is not a valid pinhole matrix (fx, fy > 0, finite)");
    if (!(f.near_m > 0 && f.far_m > f.near_m)) throw Failure("frame: need 0 < near < far");
    if (static_cast<int>(f.lights.size()) > kMaxLights) throw Failure("frame: more than " + std::to_string(kMaxLights) + " lights");
    if (f.background != kNoBackground && f.background >= backgrounds.size()) throw Failure("frame: unknown background handle");
    for (const auto& inst : f.instances) {
      if (inst.mesh >= meshes.size()) throw Failure("frame: unknown mesh handle " + std::to_string(inst.mesh));
      if (!inst.pose.finite() || !std::isfinite(inst.scale)) throw Failure("frame: instance pose is not finite");
    }
  }

  static void toFloat16(const Eigen::Matrix4d& m, float out[16]) {
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) out[c * 4 + r] = static_cast<float>(m(r, c));
  }

  // Fills the slot's uniforms and records its render pass + copies.
  void recordFrame(const Frame& f, Slot& s, std::vector<DrawItem>& opaque, std::vector<DrawItem>& blended) {
    auto* fu = static_cast<gpu::FrameUniforms*>(s.uniforms.mapped);
    const VkDeviceSize ubo_size = (sizeof(gpu::FrameUniforms) + 255) / 256 * 256;
    auto* draws = reinterpret_cast<gpu::DrawData*>(static_cast<std::uint8_t*>(s.uniforms.mapped) + ubo_size);
    toFloat16(projectionFromK(f.camera, f.near_m, f.far_m), fu->proj);
    for (int k = 0; k < 3; ++k) fu->ambient[k] = f.ambient[k];
    fu->ambient[3] = 0;
    fu->counts[0] = static_cast<std::int32_t>(f.lights.size());
    fu->counts[1] = f.camera.width;
    fu->counts[2] = f.camera.height;
    fu->counts[3] = 0;
    for (size_t i = 0; i < f.lights.size(); ++i) {
      const Light& l = f.lights[i];
      const bool point = l.type == Light::Type::Point;
      const Eigen::Vector3d p = point ? l.position_cam : l.direction_cam.normalized();
      for (int k = 0; k < 3; ++k) {
        fu->lights[i].position[k] = static_cast<float>(p[k]);
        fu->lights[i].color[k] = l.color[k] * l.intensity;
      }
      fu->lights[i].position[3] = point ? 1.0f : 0.0f;
      fu->lights[i].color[3] = 0;
    }
    opaque.clear();
    blended.clear();
    std::uint32_t n_draws = 0;
    for (const auto& inst : f.instances) {
      const GpuMesh& gm = meshes[inst.mesh];
      Eigen::Matrix4d mv = Eigen::Matrix4d::Identity();
      mv.topLeftCorner<3, 3>() = inst.pose.R_m2c * inst.scale;
      mv.topRightCorner<3, 1>() = inst.pose.t_m2c;
      const Eigen::Matrix3d nm = inst.pose.R_m2c;  // uniform scale: the rotation is the normal matrix
      for (std::uint32_t si = 0; si < gm.submeshes.size(); ++si) {
        if (n_draws >= static_cast<std::uint32_t>(max_draws))
          throw Failure("frame: more than " + std::to_string(max_draws) + " draws (instances x sub-meshes); raise maxDrawsPerFrame");
        const GpuSubMesh& sm = gm.submeshes[si];
        gpu::DrawData& d = draws[n_draws];
        toFloat16(mv, d.model_view);
        for (int r = 0; r < 3; ++r) {
          for (int c = 0; c < 3; ++c) d.normal_rows[r][c] = static_cast<float>(nm(r, c));
          d.normal_rows[r][3] = 0;
        }
        for (int k = 0; k < 3; ++k) {
          d.diffuse[k] = sm.diffuse[k] * inst.material.diffuse_gain[k];
          d.specular[k] = sm.specular[k] * inst.material.specular_gain;
        }
        d.diffuse[3] = sm.diffuse[3];
        d.specular[3] = sm.specular[3] * inst.material.shininess_gain;
        d.ids[0] = inst.id;
        d.ids[1] = sm.texture >= 0 ? 1u : 0u;
        d.ids[2] = d.ids[3] = 0;
        (sm.blended ? blended : opaque).push_back({inst.mesh, si, n_draws, inst.exact_depth});
        ++n_draws;
      }
    }
    flushBuffer(s.uniforms);

    VkClearValue clears[4]{};
    clears[0].color = {{f.clear_color[0], f.clear_color[1], f.clear_color[2], 1.0f}};
    clears[1].color = {{0.0f, 0.0f, 0.0f, 0.0f}};
    clears[2].color.uint32[0] = 0;
    clears[3].depthStencil = {1.0f, 0};
    const bool copy_background = f.background_pixels != nullptr;
    if (copy_background) {
      const VkDeviceSize bytes = static_cast<VkDeviceSize>(extent.width) * extent.height * 4;
      std::memcpy(s.upload.mapped, f.background_pixels, bytes);
      flushBuffer(s.upload);
      auto to_dst = vkinit::imageBarrier(s.color.image, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                                         VK_ACCESS_TRANSFER_READ_BIT, VK_ACCESS_TRANSFER_WRITE_BIT);
      vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 0, nullptr, 0, nullptr, 1, &to_dst);
      VkBufferImageCopy bc{};
      bc.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
      bc.imageExtent = {extent.width, extent.height, 1};
      vkCmdCopyBufferToImage(cmd, s.upload.buffer, s.color.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &bc);
    }
    VkRenderPassBeginInfo rb{VK_STRUCTURE_TYPE_RENDER_PASS_BEGIN_INFO};
    rb.renderPass = copy_background ? render_pass_load : render_pass;
    rb.framebuffer = s.framebuffer;
    rb.renderArea = {{0, 0}, extent};
    rb.clearValueCount = 4;
    rb.pClearValues = clears;
    vkCmdBeginRenderPass(cmd, &rb, VK_SUBPASS_CONTENTS_INLINE);
    VkViewport vp{0.0f, 0.0f, static_cast<float>(extent.width), static_cast<float>(extent.height), 0.0f, 1.0f};
    VkRect2D sc{{0, 0}, extent};
    vkCmdSetViewport(cmd, 0, 1, &vp);
    vkCmdSetScissor(cmd, 0, 1, &sc);
    gpu::PushConstants pc{};
    if (!copy_background && f.background != kNoBackground) {
      vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, pipe_background);
      VkDescriptorSet sets[2] = {s.set0, textures[backgrounds[f.background]].set};
      vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, pipeline_layout, 0, 2, sets, 0, nullptr);
      for (int k = 0; k < 4; ++k) pc.uv_rect[k] = f.background_uv[k];
      vkCmdPushConstants(cmd, pipeline_layout, VK_SHADER_STAGE_VERTEX_BIT | VK_SHADER_STAGE_FRAGMENT_BIT, 0, sizeof pc, &pc);
      vkCmdDraw(cmd, 3, 1, 0, 0);
    }
    const MeshPipelines& pipes = meshPipelines(static_cast<int>(f.lights.size()));
    for (int pass = 0; pass < 2; ++pass) {
      const auto& list = pass == 0 ? opaque : blended;
      if (list.empty()) continue;
      vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, pipeline_layout, 0, 1, &s.set0, 0, nullptr);
      std::uint32_t bound_mesh = UINT32_MAX;
      int bound_tex = -2;
      int bound_exact = -1;
      for (const DrawItem& di : list) {
        if (static_cast<int>(di.exact) != bound_exact) {  // same layout: bound sets and push constants stay valid
          const VkPipeline p = pass == 0 ? (di.exact ? pipes.opaque : pipes.opaque_fast) : (di.exact ? pipes.blend : pipes.blend_fast);
          vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, p);
          bound_exact = di.exact;
        }
        const GpuMesh& gm = meshes[di.mesh];
        const GpuSubMesh& sm = gm.submeshes[di.submesh];
        if (di.mesh != bound_mesh) {
          VkDeviceSize zero = 0;
          vkCmdBindVertexBuffers(cmd, 0, 1, &gm.vertices.buffer, &zero);
          vkCmdBindIndexBuffer(cmd, gm.indices.buffer, 0, VK_INDEX_TYPE_UINT32);
          bound_mesh = di.mesh;
        }
        const int tex = sm.texture >= 0 ? sm.texture : 0;
        if (tex != bound_tex) {
          vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, pipeline_layout, 1, 1, &textures[tex].set, 0, nullptr);
          bound_tex = tex;
        }
        pc.draw_index = di.draw_index;
        vkCmdPushConstants(cmd, pipeline_layout, VK_SHADER_STAGE_VERTEX_BIT | VK_SHADER_STAGE_FRAGMENT_BIT, 0, sizeof pc, &pc);
        vkCmdDrawIndexed(cmd, sm.index_count, 1, sm.first_index, 0, 0);
      }
    }
    vkCmdEndRenderPass(cmd);

    const VkDeviceSize pixels = static_cast<VkDeviceSize>(extent.width) * extent.height;
    VkBufferImageCopy region{};
    region.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
    region.imageExtent = {extent.width, extent.height, 1};
    region.bufferOffset = 0;
    if (f.read_color) vkCmdCopyImageToBuffer(cmd, s.color.image, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, s.readback.buffer, 1, &region);
    region.bufferOffset = pixels * 4;
    if (f.read_depth) vkCmdCopyImageToBuffer(cmd, s.depth_metric.image, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, s.readback.buffer, 1, &region);
    region.bufferOffset = pixels * 8;
    vkCmdCopyImageToBuffer(cmd, s.ids.image, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, s.readback.buffer, 1, &region);
  }

  void renderChunk(const Frame* frames, int count, FrameResult* out) {
    using Clock = std::chrono::steady_clock;
    const auto t0 = Clock::now();
    check(vkResetCommandBuffer(cmd, 0), "vkResetCommandBuffer");
    auto bi = vkinit::beginOneTime();
    check(vkBeginCommandBuffer(cmd, &bi), "vkBeginCommandBuffer");
    std::vector<DrawItem> opaque, blended;
    for (int i = 0; i < count; ++i) recordFrame(frames[i], slots[i], opaque, blended);
    VkMemoryBarrier host{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
    host.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
    host.dstAccessMask = VK_ACCESS_HOST_READ_BIT;
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_HOST_BIT, 0, 1, &host, 0, nullptr, 0, nullptr);
    check(vkEndCommandBuffer(cmd), "vkEndCommandBuffer");
    const auto t1 = Clock::now();
    VkSubmitInfo si{VK_STRUCTURE_TYPE_SUBMIT_INFO};
    si.commandBufferCount = 1;
    si.pCommandBuffers = &cmd;
    broken = true;  // until the fence says the submission finished
    check(vkQueueSubmit(queue, 1, &si, fence), "vkQueueSubmit");
    // Bounded wait: a lost device or a hung driver becomes an error instead of a hang.
    const VkResult wr = vkWaitForFences(device, 1, &fence, VK_TRUE, 120ull * 1000 * 1000 * 1000);
    if (wr == VK_TIMEOUT) throw VkFailure("Vulkan: rendering did not finish within 120 s");
    check(wr, "vkWaitForFences");
    broken = false;
    vkResetFences(device, 1, &fence);
    const auto t2 = Clock::now();
    const size_t pixels = static_cast<size_t>(extent.width) * extent.height;
    for (int i = 0; i < count; ++i) {
      Slot& s = slots[i];
      invalidateBuffer(s.readback);
      FrameResult& r = out[i];
      r.width = static_cast<int>(extent.width);
      r.height = static_cast<int>(extent.height);
      const auto* base = static_cast<const std::uint8_t*>(s.readback.mapped);
      r.rgba.resize(frames[i].read_color ? pixels * 4 : 0);
      r.depth.resize(frames[i].read_depth ? pixels : 0);
      r.ids.resize(pixels);
      if (frames[i].read_color) std::memcpy(r.rgba.data(), base, pixels * 4);
      if (frames[i].read_depth) std::memcpy(r.depth.data(), base + pixels * 4, pixels * 4);
      std::memcpy(r.ids.data(), base + pixels * 8, pixels * 2);
    }
    const auto t3 = Clock::now();
    auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
    timings.record_ms += ms(t0, t1);
    timings.gpu_ms += ms(t1, t2);
    timings.readback_ms += ms(t2, t3);
    timings.frames += count;
  }

  void render(const std::vector<Frame>& frames, std::vector<FrameResult>& out) {
    if (broken) throw VkFailure("Vulkan: renderer unusable after an earlier failed or timed-out submission");
    for (const Frame& f : frames) validateFrame(f);
    out.resize(frames.size());
    timings = RenderTimings{};
    size_t i = 0;
    while (i < frames.size()) {
      const VkExtent2D ext{static_cast<std::uint32_t>(frames[i].camera.width), static_cast<std::uint32_t>(frames[i].camera.height)};
      ensureTargets(ext);
      size_t n = 1;
      while (i + n < frames.size() && n < static_cast<size_t>(frames_in_flight) &&
             frames[i + n].camera.width == frames[i].camera.width && frames[i + n].camera.height == frames[i].camera.height)
        ++n;
      renderChunk(&frames[i], static_cast<int>(n), &out[i]);
      i += n;
    }
    if (timings.frames > 0) {
      timings.record_ms /= timings.frames;
      timings.gpu_ms /= timings.frames;
      timings.readback_ms /= timings.frames;
    }
  }
};

// -------------------------------------------------------------------------------------- public API

RendererBuilder& RendererBuilder::device(std::string preference) {
  device_ = std::move(preference);
  return *this;
}
RendererBuilder& RendererBuilder::validation(bool enable) {
  validation_ = enable ? 1 : 0;
  return *this;
}
RendererBuilder& RendererBuilder::maxFramesInFlight(int n) {
  frames_in_flight_ = n;
  return *this;
}
RendererBuilder& RendererBuilder::maxDrawsPerFrame(int n) {
  max_draws_ = n;
  return *this;
}

Result<Renderer> RendererBuilder::build() const {
  if (frames_in_flight_ < 1 || frames_in_flight_ > 64) return makeError("renderer", "maxFramesInFlight must be in 1..64");
  if (max_draws_ < 1) return makeError("renderer", "maxDrawsPerFrame must be positive");
  std::string pref = device_;
  if (pref.empty()) {
    const char* env = std::getenv("YK6D_VK_DEVICE");
    pref = env && *env ? env : "auto";
  }
  bool validation = validation_ == 1;
  if (validation_ < 0) {
    const char* env = std::getenv("YK6D_VK_VALIDATION");
    validation = env && std::string(env) == "1";
  }
  auto impl = std::make_unique<Renderer::Impl>();
  impl->frames_in_flight = frames_in_flight_;
  impl->max_draws = max_draws_;
  try {
    impl->createInstance(validation);
    impl->pickDevice(pref);
    impl->createDevice();
    impl->createLayouts();
    impl->createRenderPasses();
    impl->createPipelines();
    impl->createSlotResources();
    const std::uint8_t white[4] = {255, 255, 255, 255};
    impl->uploadTexture(1, 1, white, impl->sampler_repeat);  // textures[0]: bound for untextured draws
  } catch (const Failure& e) {
    return Error{e.what()};
  }
  return Renderer(std::move(impl));
}

Renderer::Renderer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Renderer::Renderer(Renderer&&) noexcept = default;
Renderer& Renderer::operator=(Renderer&&) noexcept = default;
Renderer::~Renderer() = default;

const DeviceInfo& Renderer::device() const { return impl_->info; }

Result<MeshHandle> Renderer::addMesh(const model::Mesh& mesh) {
  try {
    return impl_->addMesh(mesh);
  } catch (const Failure& e) {
    return makeError("renderer", e.what());
  }
}

Result<TextureHandle> Renderer::addBackground(int width, int height, const std::uint8_t* rgba) {
  try {
    const std::uint32_t t = impl_->uploadTexture(width, height, rgba, impl_->sampler_clamp);
    impl_->backgrounds.push_back(t);
    return static_cast<TextureHandle>(impl_->backgrounds.size() - 1);
  } catch (const Failure& e) {
    return makeError("renderer", e.what());
  }
}

Result<bool> Renderer::render(const std::vector<Frame>& frames, std::vector<FrameResult>& out) {
  try {
    impl_->render(frames, out);
    return true;
  } catch (const Failure& e) {
    return Error{e.what()};
  }
}

Result<std::vector<FrameResult>> Renderer::render(const std::vector<Frame>& frames) {
  std::vector<FrameResult> out;
  auto r = render(frames, out);
  if (!r) return Error{r.error()};
  return out;
}

const RenderTimings& Renderer::lastTimings() const { return impl_->timings; }

int Renderer::validationMessages() const { return g_validation_messages.load(); }

}  // namespace yk6d::renderer
