// Descriptor and pipeline layouts, render passes, and the graphics pipelines (PipelineBuilder, as in vkguide).
#pragma once

#include <vulkan/vulkan.h>

#include <cstddef>
#include <cstdint>

#include "deletion_queue.hpp"
#include "device.hpp"
#include "gpu_types.hpp"

namespace yk6d::renderer {

VkShaderModule shaderModule(VkDevice device, const std::uint32_t* code, std::size_t bytes, const char* name, DeletionQueue& dq);

// Set 0: FrameUniforms (uniform buffer) and DrawData[] (storage buffer), one per frame slot.
// Set 1: one texture (combined image sampler). Push constants: gpu::PushConstants.
struct DescriptorLayouts {
  VkDescriptorSetLayout frame = VK_NULL_HANDLE;    // set 0
  VkDescriptorSetLayout texture = VK_NULL_HANDLE;  // set 1
  VkPipelineLayout pipeline = VK_NULL_HANDLE;
};
DescriptorLayouts createDescriptorLayouts(VkDevice device, DeletionQueue& dq);

enum class ColorTarget {
  Clear,  // cleared to Frame::clear_color
  Keep,   // loaded: the background was copied in first (TRANSFER_DST_OPTIMAL on entry)
};
// Colour, metric depth and id end in TRANSFER_SRC_OPTIMAL for the readback; the z-buffer is not stored.
VkRenderPass createRenderPass(VkDevice device, ColorTarget color, DeletionQueue& dq);

enum class VertexInput {
  None,  // the vertex shader makes its own vertices (background.vert: one full-screen triangle)
  Mesh,  // gpu::Vertex at binding 0, locations 0..3 as in mesh.vert
};

enum class Blend {
  None,   // overwrite
  Alpha,  // colour = src.a src + (1 - src.a) dst; alpha = src.a + (1 - src.a) dst.a
};

// Fixed for every pipeline here: triangle lists, filled, no culling (CAD winding is unreliable and
// silhouettes must be complete), one sample, dynamic viewport and scissor, three colour attachments.
class PipelineBuilder {
 public:
  // Vertex and fragment shader, and the geometry shader unless VK_NULL_HANDLE. Required.
  PipelineBuilder& shaders(VkShaderModule vs, VkShaderModule gs, VkShaderModule fs);
  // Where vertices come from. Default: VertexInput::None.
  PipelineBuilder& vertexInput(VertexInput input);
  // Fragment specialisation constant 0 (NUM_LIGHTS in mesh.frag). Default: not set (the shader's MAX_LIGHTS).
  PipelineBuilder& lightCount(int n);
  // Depth test LESS with depth writes. Default: off (no test, z-buffer left alone).
  PipelineBuilder& depthTest(bool enable);
  // How colour attachment 0 combines with the target; depth and id never blend. Default: Blend::None.
  // Anything but None needs the independentBlend feature.
  PipelineBuilder& blending(Blend blend);
  // Write colour attachment 0 only, so depth and id keep their clear values. Default: off (all three written).
  // Needs the independentBlend feature.
  PipelineBuilder& colorOnly(bool enable);

  // `pass` only fixes the attachment formats: the pipeline works with any compatible render pass.
  VkPipeline build(VkDevice device, VkPipelineLayout layout, VkRenderPass pass, DeletionQueue& dq) const;

 private:
  VkShaderModule vs_ = VK_NULL_HANDLE, gs_ = VK_NULL_HANDLE, fs_ = VK_NULL_HANDLE;
  VertexInput vertex_input_ = VertexInput::None;
  bool has_light_count_ = false;
  std::int32_t light_count_ = 0;
  bool depth_test_ = false;
  Blend blend_ = Blend::None;
  bool color_only_ = false;
};

// Full-screen background texture: colour only where the device allows it (otherwise background.frag writes
// the clear values of depth and id itself).
VkPipeline createBackgroundPipeline(const DeviceContext& ctx, VkPipelineLayout layout, VkRenderPass pass, DeletionQueue& dq);

// The four mesh pipelines for one light count. Where the device lacks independentBlend, the blended ones are
// the opaque ones (blending attachment 0 alone needs it); without a geometry stage the exact ones are the fast ones.
struct MeshPipelines {
  VkPipeline opaque = VK_NULL_HANDLE, blend = VK_NULL_HANDLE;            // exact depth (geometry stage)
  VkPipeline opaque_fast = VK_NULL_HANDLE, blend_fast = VK_NULL_HANDLE;  // without it
  VkPipeline select(bool blended, bool exact_depth) const {
    return blended ? (exact_depth ? blend : blend_fast) : (exact_depth ? opaque : opaque_fast);
  }
};

// Mesh pipelines by light count, built on first use; the shader modules live as long as the cache's queue.
class MeshPipelineCache {
 public:
  MeshPipelineCache() = default;
  MeshPipelineCache(const DeviceContext& ctx, VkPipelineLayout layout, VkRenderPass pass, DeletionQueue& dq);
  const MeshPipelines& get(int num_lights);

 private:
  VkDevice device_ = VK_NULL_HANDLE;
  bool independent_blend_ = false, geometry_stage_ = false;
  VkPipelineLayout layout_ = VK_NULL_HANDLE;
  VkRenderPass pass_ = VK_NULL_HANDLE;
  DeletionQueue* dq_ = nullptr;  // the renderer's; pipelines built later are destroyed with it
  VkShaderModule vs_ = VK_NULL_HANDLE, gs_ = VK_NULL_HANDLE, fs_ = VK_NULL_HANDLE, fs_fast_ = VK_NULL_HANDLE;
  MeshPipelines by_lights_[gpu::kMaxLights + 1];
};

}  // namespace yk6d::renderer
