// GPU memory: buffers, images, samplers, uploads, and the mesh and texture records the renderer keeps.
// Every create function registers the destroy call with the DeletionQueue it is given.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <functional>
#include <vector>

#include "deletion_queue.hpp"
#include "device.hpp"
#include "gpu_types.hpp"
#include "yk6d/model/mesh.hpp"

namespace yk6d::renderer {

struct Buffer {
  VkBuffer buffer = VK_NULL_HANDLE;
  VkDeviceMemory memory = VK_NULL_HANDLE;
  void* mapped = nullptr;  // Memory::HostMapped only
  VkDeviceSize size = 0;
  bool coherent = true;    // false: flushBuffer / invalidateBuffer around CPU access
};

struct Image {
  VkImage image = VK_NULL_HANDLE;
  VkDeviceMemory memory = VK_NULL_HANDLE;
  VkImageView view = VK_NULL_HANDLE;
};

enum class Memory {
  DeviceLocal,  // filled by copies on the device
  HostMapped,   // mapped for the buffer's life; cached where offered (reading uncached memory on a discrete GPU is very slow)
};

Buffer createBuffer(const DeviceContext& ctx, VkDeviceSize size, VkBufferUsageFlags usage, Memory memory, DeletionQueue& dq);
// A device-local 2D image with a view over all `mips` levels.
Image createImage(const DeviceContext& ctx, VkFormat format, VkImageUsageFlags usage, VkExtent2D extent, VkImageAspectFlags aspect,
                  std::uint32_t mips, DeletionQueue& dq);
VkSampler createSampler(const DeviceContext& ctx, VkSamplerAddressMode address, DeletionQueue& dq);

// No-ops on coherent memory: make CPU writes visible to the device, device writes visible to the CPU.
void flushBuffer(const DeviceContext& ctx, const Buffer& b);
void invalidateBuffer(const DeviceContext& ctx, const Buffer& b);

// Records into a one-off command buffer, submits and waits (uploads only; not on the frame path).
void immediateSubmit(const DeviceContext& ctx, const std::function<void(VkCommandBuffer)>& record);
// A device-local buffer holding `bytes` of `data`, ready for vertex / index reads.
Buffer uploadBuffer(const DeviceContext& ctx, const void* data, VkDeviceSize bytes, VkBufferUsageFlags usage, DeletionQueue& dq);
// An RGBA8 image (row-major, top row first) with a full mip chain made on the CPU by area averaging, left in
// SHADER_READ_ONLY_OPTIMAL.
Image uploadTextureImage(const DeviceContext& ctx, int width, int height, const std::uint8_t* rgba, DeletionQueue& dq);

// Descriptor sets for set 1 (one combined image sampler), from pools added as they fill up.
class TextureSets {
 public:
  TextureSets() = default;
  TextureSets(VkDevice device, VkDescriptorSetLayout layout) : device_(device), layout_(layout) {}
  // A set that samples `view` with `sampler`.
  VkDescriptorSet allocate(VkImageView view, VkSampler sampler, DeletionQueue& dq);

 private:
  static constexpr std::uint32_t kSetsPerPool = 256;
  VkDevice device_ = VK_NULL_HANDLE;
  VkDescriptorSetLayout layout_ = VK_NULL_HANDLE;
  VkDescriptorPool pool_ = VK_NULL_HANDLE;
  std::uint32_t pool_free_ = 0;
};

struct GpuTexture {
  Image image;
  VkDescriptorSet set = VK_NULL_HANDLE;
};

struct GpuSubMesh {
  std::uint32_t first_index = 0, index_count = 0;
  float diffuse[4];   // rgb, a = opacity
  float specular[4];  // rgb, a = shininess
  int texture = -1;   // index into the renderer's textures; -1: untextured
  bool blended = false;
};

struct GpuMesh {
  Buffer vertices, indices;
  std::vector<GpuSubMesh> submeshes;
};

// The mesh's vertices in the shader's layout; missing normals and uvs become 0, missing colours opaque white.
// Throws on a mesh without triangles or with an index out of range.
std::vector<gpu::Vertex> packVertices(const model::Mesh& mesh);
// The sub-meshes (one covering all indices if the mesh lists none) with their materials;
// texture_of[t] is the renderer's texture index for mesh texture t (-1: not uploaded).
std::vector<GpuSubMesh> packSubMeshes(const model::Mesh& mesh, const std::vector<int>& texture_of);

}  // namespace yk6d::renderer
