#include "resources.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <opencv2/imgproc.hpp>

#include "vk_common.hpp"

namespace yk6d::renderer {

namespace {

std::uint32_t memoryType(const DeviceContext& ctx, std::uint32_t bits, VkMemoryPropertyFlags want, VkMemoryPropertyFlags* got = nullptr) {
  const VkPhysicalDeviceMemoryProperties& mp = ctx.mem_props;
  for (std::uint32_t i = 0; i < mp.memoryTypeCount; ++i) {
    if ((bits & (1u << i)) && (mp.memoryTypes[i].propertyFlags & want) == want) {
      if (got) *got = mp.memoryTypes[i].propertyFlags;
      return i;
    }
  }
  throw VkFailure("Vulkan: no memory type with the needed properties");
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

}  // namespace

Buffer createBuffer(const DeviceContext& ctx, VkDeviceSize size, VkBufferUsageFlags usage, Memory memory, DeletionQueue& dq) {
  const bool host_mapped = memory == Memory::HostMapped;
  Buffer b;
  b.size = size;
  auto ci = vkinit::buffer(size, usage);
  check(vkCreateBuffer(ctx.device, &ci, nullptr, &b.buffer), "vkCreateBuffer");
  VkMemoryRequirements req;
  vkGetBufferMemoryRequirements(ctx.device, b.buffer, &req);
  VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
  ai.allocationSize = req.size;
  VkMemoryPropertyFlags got = 0;
  if (host_mapped) {
    try {
      ai.memoryTypeIndex = memoryType(ctx, req.memoryTypeBits, VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_CACHED_BIT, &got);
    } catch (const VkFailure&) {
      ai.memoryTypeIndex = memoryType(ctx, req.memoryTypeBits, VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT, &got);
    }
  } else {
    ai.memoryTypeIndex = memoryType(ctx, req.memoryTypeBits, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT, &got);
  }
  check(vkAllocateMemory(ctx.device, &ai, nullptr, &b.memory), "vkAllocateMemory (buffer)");
  check(vkBindBufferMemory(ctx.device, b.buffer, b.memory, 0), "vkBindBufferMemory");
  if (host_mapped) {
    check(vkMapMemory(ctx.device, b.memory, 0, VK_WHOLE_SIZE, 0, &b.mapped), "vkMapMemory");
    b.coherent = (got & VK_MEMORY_PROPERTY_HOST_COHERENT_BIT) != 0;
  }
  const VkDevice dev = ctx.device;
  dq.push([dev, b]() {
    vkDestroyBuffer(dev, b.buffer, nullptr);
    vkFreeMemory(dev, b.memory, nullptr);  // unmaps implicitly
  });
  return b;
}

Image createImage(const DeviceContext& ctx, VkFormat format, VkImageUsageFlags usage, VkExtent2D extent, VkImageAspectFlags aspect,
                  std::uint32_t mips, DeletionQueue& dq) {
  Image img;
  auto ci = vkinit::image2d(format, usage, extent, mips);
  check(vkCreateImage(ctx.device, &ci, nullptr, &img.image), "vkCreateImage");
  VkMemoryRequirements req;
  vkGetImageMemoryRequirements(ctx.device, img.image, &req);
  VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
  ai.allocationSize = req.size;
  ai.memoryTypeIndex = memoryType(ctx, req.memoryTypeBits, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT);
  check(vkAllocateMemory(ctx.device, &ai, nullptr, &img.memory), "vkAllocateMemory (image)");
  check(vkBindImageMemory(ctx.device, img.image, img.memory, 0), "vkBindImageMemory");
  auto vi = vkinit::imageView2d(img.image, format, aspect, mips);
  check(vkCreateImageView(ctx.device, &vi, nullptr, &img.view), "vkCreateImageView");
  const VkDevice dev = ctx.device;
  dq.push([dev, img]() {
    vkDestroyImageView(dev, img.view, nullptr);
    vkDestroyImage(dev, img.image, nullptr);
    vkFreeMemory(dev, img.memory, nullptr);
  });
  return img;
}

VkSampler createSampler(const DeviceContext& ctx, VkSamplerAddressMode address, DeletionQueue& dq) {
  auto si = vkinit::sampler(address, /*max_lod=*/16.0f);
  VkSampler s;
  check(vkCreateSampler(ctx.device, &si, nullptr, &s), "vkCreateSampler");
  const VkDevice dev = ctx.device;
  dq.push([dev, s]() { vkDestroySampler(dev, s, nullptr); });
  return s;
}

namespace {
VkMappedMemoryRange wholeBuffer(const Buffer& b) {
  VkMappedMemoryRange r{VK_STRUCTURE_TYPE_MAPPED_MEMORY_RANGE};
  r.memory = b.memory;
  r.size = VK_WHOLE_SIZE;
  return r;
}
}  // namespace

void flushBuffer(const DeviceContext& ctx, const Buffer& b) {
  if (b.coherent) return;
  const VkMappedMemoryRange r = wholeBuffer(b);
  vkFlushMappedMemoryRanges(ctx.device, 1, &r);
}

void invalidateBuffer(const DeviceContext& ctx, const Buffer& b) {
  if (b.coherent) return;
  const VkMappedMemoryRange r = wholeBuffer(b);
  vkInvalidateMappedMemoryRanges(ctx.device, 1, &r);
}

void immediateSubmit(const DeviceContext& ctx, const std::function<void(VkCommandBuffer)>& record) {
  VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
  ai.commandPool = ctx.pool;
  ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  ai.commandBufferCount = 1;
  VkCommandBuffer c;
  check(vkAllocateCommandBuffers(ctx.device, &ai, &c), "vkAllocateCommandBuffers");
  auto bi = vkinit::beginOneTime();
  vkBeginCommandBuffer(c, &bi);
  record(c);
  vkEndCommandBuffer(c);
  VkSubmitInfo si{VK_STRUCTURE_TYPE_SUBMIT_INFO};
  si.commandBufferCount = 1;
  si.pCommandBuffers = &c;
  check(vkQueueSubmit(ctx.queue, 1, &si, ctx.fence), "vkQueueSubmit (upload)");
  check(vkWaitForFences(ctx.device, 1, &ctx.fence, VK_TRUE, UINT64_MAX), "vkWaitForFences (upload)");
  vkResetFences(ctx.device, 1, &ctx.fence);
  vkFreeCommandBuffers(ctx.device, ctx.pool, 1, &c);
}

Buffer uploadBuffer(const DeviceContext& ctx, const void* data, VkDeviceSize bytes, VkBufferUsageFlags usage, DeletionQueue& dq) {
  DeletionQueue staging_dq;
  Buffer staging = createBuffer(ctx, bytes, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, Memory::HostMapped, staging_dq);
  std::memcpy(staging.mapped, data, bytes);
  flushBuffer(ctx, staging);
  Buffer dst = createBuffer(ctx, bytes, usage | VK_BUFFER_USAGE_TRANSFER_DST_BIT, Memory::DeviceLocal, dq);
  immediateSubmit(ctx, [&](VkCommandBuffer c) {
    VkBufferCopy region{0, 0, bytes};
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

Image uploadTextureImage(const DeviceContext& ctx, int width, int height, const std::uint8_t* rgba, DeletionQueue& dq) {
  const int levels = mipLevels(width, height);
  const auto mips = static_cast<std::uint32_t>(levels);
  std::vector<cv::Mat> chain;
  chain.emplace_back(height, width, CV_8UC4, const_cast<std::uint8_t*>(rgba));
  for (int l = 1; l < levels; ++l) {
    cv::Mat next;
    cv::resize(chain.back(), next, cv::Size(std::max(1, chain.back().cols / 2), std::max(1, chain.back().rows / 2)), 0, 0, cv::INTER_AREA);
    chain.push_back(next);
  }
  VkDeviceSize total_bytes = 0;
  for (const auto& m : chain) total_bytes += m.total() * 4;
  DeletionQueue staging_dq;
  Buffer staging = createBuffer(ctx, total_bytes, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, Memory::HostMapped, staging_dq);
  std::vector<VkBufferImageCopy> regions;
  VkDeviceSize offset_bytes = 0;
  for (int l = 0; l < levels; ++l) {
    const cv::Mat& m = chain[l];
    for (int r = 0; r < m.rows; ++r)
      std::memcpy(static_cast<std::uint8_t*>(staging.mapped) + offset_bytes + static_cast<VkDeviceSize>(r) * m.cols * 4, m.ptr(r), m.cols * 4);
    VkBufferImageCopy c{};
    c.bufferOffset = offset_bytes;
    c.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, static_cast<std::uint32_t>(l), 0, 1};
    c.imageExtent = {static_cast<std::uint32_t>(m.cols), static_cast<std::uint32_t>(m.rows), 1};
    regions.push_back(c);
    offset_bytes += m.total() * 4;
  }
  flushBuffer(ctx, staging);
  const Image img = createImage(ctx, kTextureFormat, VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT,
                                {static_cast<std::uint32_t>(width), static_cast<std::uint32_t>(height)}, VK_IMAGE_ASPECT_COLOR_BIT, mips, dq);
  immediateSubmit(ctx, [&](VkCommandBuffer c) {
    auto to_dst = vkinit::imageBarrier(img.image, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 0,
                                       VK_ACCESS_TRANSFER_WRITE_BIT, 0, mips);
    vkCmdPipelineBarrier(c, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 0, nullptr, 0, nullptr, 1, &to_dst);
    vkCmdCopyBufferToImage(c, staging.buffer, img.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, static_cast<std::uint32_t>(regions.size()),
                           regions.data());
    auto to_read = vkinit::imageBarrier(img.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL,
                                        VK_ACCESS_TRANSFER_WRITE_BIT, VK_ACCESS_SHADER_READ_BIT, 0, mips);
    vkCmdPipelineBarrier(c, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_FRAGMENT_SHADER_BIT, 0, 0, nullptr, 0, nullptr, 1, &to_read);
  });
  staging_dq.flush();
  return img;
}

VkDescriptorSet TextureSets::allocate(VkImageView view, VkSampler sampler, DeletionQueue& dq) {
  if (pool_free_ == 0) {
    VkDescriptorPoolSize size{VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, kSetsPerPool};
    VkDescriptorPoolCreateInfo pi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
    pi.maxSets = kSetsPerPool;
    pi.poolSizeCount = 1;
    pi.pPoolSizes = &size;
    VkDescriptorPool p;
    check(vkCreateDescriptorPool(device_, &pi, nullptr, &p), "vkCreateDescriptorPool (textures)");
    const VkDevice dev = device_;
    dq.push([dev, p]() { vkDestroyDescriptorPool(dev, p, nullptr); });
    pool_ = p;
    pool_free_ = kSetsPerPool;
  }
  VkDescriptorSetAllocateInfo ai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
  ai.descriptorPool = pool_;
  ai.descriptorSetCount = 1;
  ai.pSetLayouts = &layout_;
  VkDescriptorSet set;
  check(vkAllocateDescriptorSets(device_, &ai, &set), "vkAllocateDescriptorSets (texture)");
  --pool_free_;
  VkDescriptorImageInfo ii{sampler, view, VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
  VkWriteDescriptorSet wr{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
  wr.dstSet = set;
  wr.dstBinding = 0;
  wr.descriptorCount = 1;
  wr.descriptorType = VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER;
  wr.pImageInfo = &ii;
  vkUpdateDescriptorSets(device_, 1, &wr, 0, nullptr);
  return set;
}

std::vector<gpu::Vertex> packVertices(const model::Mesh& mesh) {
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
  return verts;
}

std::vector<GpuSubMesh> packSubMeshes(const model::Mesh& mesh, const std::vector<int>& texture_of) {
  std::vector<model::SubMesh> subs = mesh.submeshes;
  if (subs.empty()) subs.push_back({0, static_cast<std::uint32_t>(mesh.indices.size()), 0});
  std::vector<GpuSubMesh> out;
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
    g.texture = mat.texture >= 0 && mat.texture < static_cast<int>(texture_of.size()) ? texture_of[mat.texture] : -1;
    g.blended = mat.opacity < 0.999f;
    out.push_back(g);
  }
  return out;
}

}  // namespace yk6d::renderer
