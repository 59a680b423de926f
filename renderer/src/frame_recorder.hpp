// Frame slots and the commands that render one Frame into a slot: uniforms, draw lists, background copy,
// the render pass, and the copies to the slot's readback buffer.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <vector>

#include "deletion_queue.hpp"
#include "device.hpp"
#include "gpu_types.hpp"
#include "pipeline.hpp"
#include "resources.hpp"
#include "yk6d/renderer/frame.hpp"

namespace yk6d::renderer {

// The slot's uniform buffer: FrameUniforms at 0, DrawData[max_draws] from here. 256 bytes is the largest
// minStorageBufferOffsetAlignment Vulkan allows, so the offset suits every device without a query.
inline constexpr VkDeviceSize kDrawDataOffset = (sizeof(gpu::FrameUniforms) + 255) / 256 * 256;

// Images and buffers of one frame slot: a chunk of up to maxFramesInFlight frames uses one slot per frame.
struct Slot {
  Image color, depth_metric, ids, zbuffer;  // of the current target size
  VkFramebuffer framebuffer = VK_NULL_HANDLE;
  Buffer readback;  // colour | depth | ids, tightly packed
  Buffer upload;    // Frame::background_pixels staged for the copy into the colour target
  Buffer uniforms;  // see kDrawDataOffset; size-independent
  VkDescriptorSet set0 = VK_NULL_HANDLE;
};

// Per-slot uniform buffers and their set-0 descriptors; made once, whatever the image size.
void createSlotUniforms(const DeviceContext& ctx, VkDescriptorSetLayout frame_layout, int max_draws, std::vector<Slot>& slots,
                        DeletionQueue& dq);
// The slot's render targets, framebuffer, readback and upload buffers for images of `extent`.
void createSlotTargets(const DeviceContext& ctx, VkRenderPass pass, VkExtent2D extent, Slot& slot, DeletionQueue& dq);

// What frames are drawn with: fixed once the renderer is built. The vectors are the renderer's and may grow.
struct FrameRecorderSetup {
  VkRenderPass pass_clear = VK_NULL_HANDLE;  // ColorTarget::Clear
  VkRenderPass pass_keep = VK_NULL_HANDLE;   // ColorTarget::Keep, after a background copy
  VkPipelineLayout layout = VK_NULL_HANDLE;
  VkPipeline background = VK_NULL_HANDLE;
  const std::vector<GpuMesh>* meshes = nullptr;
  const std::vector<GpuTexture>* textures = nullptr;        // [0]: 1x1 white, bound for untextured draws
  const std::vector<std::uint32_t>* backgrounds = nullptr;  // TextureHandle -> index into textures
  int max_draws = 0;
};

class FrameRecorder {
 public:
  FrameRecorder() = default;
  FrameRecorder(const DeviceContext& ctx, const FrameRecorderSetup& setup) : ctx_(ctx), setup_(setup) {}

  // Fills the slot's uniforms and records the frame into ctx.cmd. The frame is already validated and the
  // slot's targets are of `extent`, the frame's image size.
  void record(const Frame& f, Slot& s, VkExtent2D extent, const MeshPipelines& pipes);

 private:
  struct DrawItem {
    std::uint32_t mesh, submesh, draw_index;
    bool exact;  // through the geometry stage (Instance::exact_depth)
  };

  void writeFrameUniforms(const Frame& f, gpu::FrameUniforms& out) const;
  // One DrawData per instance and sub-mesh, split into the opaque and the blended draw list.
  void buildDrawLists(const Frame& f, gpu::DrawData* draws);
  void copyBackgroundPixels(const Frame& f, const Slot& s, VkExtent2D extent) const;
  void beginRenderPass(const Frame& f, const Slot& s, VkExtent2D extent, ColorTarget color) const;
  void drawBackgroundTexture(const Frame& f, const Slot& s) const;
  // Opaque draws first, blended ones over them; binds only what changes between draws.
  void drawMeshes(const Slot& s, const MeshPipelines& pipes) const;
  void copyToReadback(const Frame& f, const Slot& s, VkExtent2D extent) const;

  DeviceContext ctx_;
  FrameRecorderSetup setup_;
  std::vector<DrawItem> opaque_, blended_;  // kept to reuse their memory
};

// Copies the slot's readback buffer into `out` once the submission has finished.
void readBack(const DeviceContext& ctx, const Slot& s, const Frame& f, VkExtent2D extent, FrameResult& out);

// Column-major float copy of a 4x4 matrix, as GLSL's mat4 expects.
void toFloatColumnMajor(const Eigen::Matrix4d& m, float out[16]);

}  // namespace yk6d::renderer
