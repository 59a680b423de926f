#include "frame_recorder.hpp"

#include <cstring>
#include <string>

#include "vk_common.hpp"
#include "yk6d/renderer/projection.hpp"

namespace yk6d::renderer {

static_assert(gpu::kMaxLights == kMaxLights, "frame.hpp and gpu_types.hpp disagree on the light count");

constexpr VkShaderStageFlags kPushStages = VK_SHADER_STAGE_VERTEX_BIT | VK_SHADER_STAGE_FRAGMENT_BIT;

void toFloatColumnMajor(const Eigen::Matrix4d& m, float out[16]) {
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r) out[c * 4 + r] = static_cast<float>(m(r, c));
}

// ------------------------------------------------------------------------------------------ slots

void createSlotUniforms(const DeviceContext& ctx, VkDescriptorSetLayout frame_layout, int max_draws, std::vector<Slot>& slots,
                        DeletionQueue& dq) {
  const VkDevice dev = ctx.device;
  const auto n_slots = static_cast<std::uint32_t>(slots.size());
  VkDescriptorPoolSize sizes[2] = {{VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, n_slots}, {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, n_slots}};
  VkDescriptorPoolCreateInfo pi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
  pi.maxSets = n_slots;
  pi.poolSizeCount = 2;
  pi.pPoolSizes = sizes;
  VkDescriptorPool pool;
  check(vkCreateDescriptorPool(dev, &pi, nullptr, &pool), "vkCreateDescriptorPool");
  dq.push([dev, pool]() { vkDestroyDescriptorPool(dev, pool, nullptr); });
  const VkDeviceSize draws_bytes = sizeof(gpu::DrawData) * static_cast<VkDeviceSize>(max_draws);
  for (Slot& s : slots) {
    s.uniforms = createBuffer(ctx, kDrawDataOffset + draws_bytes, VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT | VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                              Memory::HostMapped, dq);
    VkDescriptorSetAllocateInfo ai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
    ai.descriptorPool = pool;
    ai.descriptorSetCount = 1;
    ai.pSetLayouts = &frame_layout;
    check(vkAllocateDescriptorSets(dev, &ai, &s.set0), "vkAllocateDescriptorSets");
    VkDescriptorBufferInfo ubo{s.uniforms.buffer, 0, sizeof(gpu::FrameUniforms)};
    VkDescriptorBufferInfo ssbo{s.uniforms.buffer, kDrawDataOffset, draws_bytes};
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
    vkUpdateDescriptorSets(dev, 2, w, 0, nullptr);
  }
}

void createSlotTargets(const DeviceContext& ctx, VkRenderPass pass, VkExtent2D extent, Slot& s, DeletionQueue& dq) {
  const VkDeviceSize pixels = static_cast<VkDeviceSize>(extent.width) * extent.height;
  const VkImageUsageFlags att = VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT | VK_IMAGE_USAGE_TRANSFER_SRC_BIT;
  // The colour target is also a copy destination (Frame::background_pixels).
  s.color = createImage(ctx, kColorFormat, att | VK_IMAGE_USAGE_TRANSFER_DST_BIT, extent, VK_IMAGE_ASPECT_COLOR_BIT, 1, dq);
  s.depth_metric = createImage(ctx, kDepthMetricFormat, att, extent, VK_IMAGE_ASPECT_COLOR_BIT, 1, dq);
  s.ids = createImage(ctx, kIdFormat, att, extent, VK_IMAGE_ASPECT_COLOR_BIT, 1, dq);
  s.zbuffer = createImage(ctx, kZBufferFormat, VK_IMAGE_USAGE_DEPTH_STENCIL_ATTACHMENT_BIT, extent, VK_IMAGE_ASPECT_DEPTH_BIT, 1, dq);
  VkImageView views[4] = {s.color.view, s.depth_metric.view, s.ids.view, s.zbuffer.view};
  VkFramebufferCreateInfo fi{VK_STRUCTURE_TYPE_FRAMEBUFFER_CREATE_INFO};
  fi.renderPass = pass;
  fi.attachmentCount = 4;
  fi.pAttachments = views;
  fi.width = extent.width;
  fi.height = extent.height;
  fi.layers = 1;
  check(vkCreateFramebuffer(ctx.device, &fi, nullptr, &s.framebuffer), "vkCreateFramebuffer");
  const VkDevice dev = ctx.device;
  const VkFramebuffer fb = s.framebuffer;
  dq.push([dev, fb]() { vkDestroyFramebuffer(dev, fb, nullptr); });
  s.readback = createBuffer(ctx, pixels * (4 + 4 + 2), VK_BUFFER_USAGE_TRANSFER_DST_BIT, Memory::HostMapped, dq);
  s.upload = createBuffer(ctx, pixels * 4, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, Memory::HostMapped, dq);
}

// ------------------------------------------------------------------------------------ recording

void FrameRecorder::record(const Frame& f, Slot& s, VkExtent2D extent, const MeshPipelines& pipes) {
  auto* uniforms = static_cast<gpu::FrameUniforms*>(s.uniforms.mapped);
  auto* draws = reinterpret_cast<gpu::DrawData*>(static_cast<std::uint8_t*>(s.uniforms.mapped) + kDrawDataOffset);
  writeFrameUniforms(f, *uniforms);
  buildDrawLists(f, draws);
  flushBuffer(ctx_, s.uniforms);

  // A background image of the frame's size is copied in (cheaper than sampling it), so the pass keeps it.
  const bool copy_background = f.background_pixels != nullptr;
  if (copy_background) copyBackgroundPixels(f, s, extent);
  beginRenderPass(f, s, extent, copy_background ? ColorTarget::Keep : ColorTarget::Clear);
  if (!copy_background && f.background != kNoBackground) drawBackgroundTexture(f, s);
  drawMeshes(s, pipes);
  vkCmdEndRenderPass(ctx_.cmd);
  copyToReadback(f, s, extent);
}

void FrameRecorder::writeFrameUniforms(const Frame& f, gpu::FrameUniforms& out) const {
  toFloatColumnMajor(projectionFromK(f.camera, f.near_m, f.far_m), out.proj);
  for (int k = 0; k < 3; ++k) out.ambient[k] = f.ambient[k];
  out.ambient[3] = 0;
  out.counts[0] = static_cast<std::int32_t>(f.lights.size());
  out.counts[1] = f.camera.width;
  out.counts[2] = f.camera.height;
  out.counts[3] = 0;
  for (size_t i = 0; i < f.lights.size(); ++i) {
    const Light& l = f.lights[i];
    const bool point = l.type == Light::Type::Point;
    const Eigen::Vector3d p = point ? l.position_cam : l.direction_cam.normalized();
    for (int k = 0; k < 3; ++k) {
      out.lights[i].position[k] = static_cast<float>(p[k]);
      out.lights[i].color[k] = l.color[k] * l.intensity;
    }
    out.lights[i].position[3] = point ? 1.0f : 0.0f;
    out.lights[i].color[3] = 0;
  }
}

void FrameRecorder::buildDrawLists(const Frame& f, gpu::DrawData* draws) {
  opaque_.clear();
  blended_.clear();
  const auto max_draws = static_cast<std::uint32_t>(setup_.max_draws);
  std::uint32_t n_draws = 0;
  for (const auto& inst : f.instances) {
    const GpuMesh& gm = (*setup_.meshes)[inst.mesh];
    Eigen::Matrix4d model_view = Eigen::Matrix4d::Identity();
    model_view.topLeftCorner<3, 3>() = inst.pose.R_m2c * inst.scale;
    model_view.topRightCorner<3, 1>() = inst.pose.t_m2c;
    const Eigen::Matrix3d normal_matrix = inst.pose.R_m2c;  // uniform scale: the rotation is the normal matrix
    for (std::uint32_t si = 0; si < gm.submeshes.size(); ++si) {
      if (n_draws >= max_draws)
        throw Failure("frame: more than " + std::to_string(max_draws) + " draws (instances x sub-meshes); raise maxDrawsPerFrame");
      const GpuSubMesh& sm = gm.submeshes[si];
      gpu::DrawData& d = draws[n_draws];
      toFloatColumnMajor(model_view, d.model_view);
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) d.normal_rows[r][c] = static_cast<float>(normal_matrix(r, c));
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
      (sm.blended ? blended_ : opaque_).push_back({inst.mesh, si, n_draws, inst.exact_depth});
      ++n_draws;
    }
  }
}

void FrameRecorder::copyBackgroundPixels(const Frame& f, const Slot& s, VkExtent2D extent) const {
  const VkDeviceSize bytes = static_cast<VkDeviceSize>(extent.width) * extent.height * 4;
  std::memcpy(s.upload.mapped, f.background_pixels, bytes);
  flushBuffer(ctx_, s.upload);
  // After any earlier copy out of the colour target; its old contents are dropped (UNDEFINED).
  auto to_dst = vkinit::imageBarrier(s.color.image, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                                     VK_ACCESS_TRANSFER_READ_BIT, VK_ACCESS_TRANSFER_WRITE_BIT);
  vkCmdPipelineBarrier(ctx_.cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 0, nullptr, 0, nullptr, 1, &to_dst);
  VkBufferImageCopy bc{};
  bc.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
  bc.imageExtent = {extent.width, extent.height, 1};
  vkCmdCopyBufferToImage(ctx_.cmd, s.upload.buffer, s.color.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &bc);
}

void FrameRecorder::beginRenderPass(const Frame& f, const Slot& s, VkExtent2D extent, ColorTarget color) const {
  VkClearValue clears[4]{};
  clears[0].color = {{f.clear_color[0], f.clear_color[1], f.clear_color[2], 1.0f}};
  clears[1].color = {{0.0f, 0.0f, 0.0f, 0.0f}};  // metric depth: 0 = no surface
  clears[2].color.uint32[0] = 0;                  // id 0 = background
  clears[3].depthStencil = {1.0f, 0};
  VkRenderPassBeginInfo rb{VK_STRUCTURE_TYPE_RENDER_PASS_BEGIN_INFO};
  rb.renderPass = color == ColorTarget::Keep ? setup_.pass_keep : setup_.pass_clear;
  rb.framebuffer = s.framebuffer;
  rb.renderArea = {{0, 0}, extent};
  rb.clearValueCount = 4;
  rb.pClearValues = clears;
  vkCmdBeginRenderPass(ctx_.cmd, &rb, VK_SUBPASS_CONTENTS_INLINE);
  VkViewport vp{0.0f, 0.0f, static_cast<float>(extent.width), static_cast<float>(extent.height), 0.0f, 1.0f};
  VkRect2D sc{{0, 0}, extent};
  vkCmdSetViewport(ctx_.cmd, 0, 1, &vp);
  vkCmdSetScissor(ctx_.cmd, 0, 1, &sc);
}

void FrameRecorder::drawBackgroundTexture(const Frame& f, const Slot& s) const {
  const VkCommandBuffer cmd = ctx_.cmd;
  vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, setup_.background);
  VkDescriptorSet sets[2] = {s.set0, (*setup_.textures)[(*setup_.backgrounds)[f.background]].set};
  vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, setup_.layout, 0, 2, sets, 0, nullptr);
  gpu::PushConstants pc{};
  for (int k = 0; k < 4; ++k) pc.uv_rect[k] = f.background_uv[k];
  vkCmdPushConstants(cmd, setup_.layout, kPushStages, 0, sizeof pc, &pc);
  vkCmdDraw(cmd, 3, 1, 0, 0);  // one full-screen triangle
}

void FrameRecorder::drawMeshes(const Slot& s, const MeshPipelines& pipes) const {
  const VkCommandBuffer cmd = ctx_.cmd;
  const auto& meshes = *setup_.meshes;
  const auto& textures = *setup_.textures;
  for (const bool blended : {false, true}) {
    const std::vector<DrawItem>& list = blended ? blended_ : opaque_;
    if (list.empty()) continue;
    vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, setup_.layout, 0, 1, &s.set0, 0, nullptr);
    std::uint32_t bound_mesh = UINT32_MAX;
    int bound_texture = -2;
    int bound_exact = -1;
    gpu::PushConstants pc{};
    for (const DrawItem& di : list) {
      if (static_cast<int>(di.exact) != bound_exact) {  // same layout: bound sets and push constants stay valid
        vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, pipes.select(blended, di.exact));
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
      const int texture = sm.texture >= 0 ? sm.texture : 0;
      if (texture != bound_texture) {
        vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_GRAPHICS, setup_.layout, 1, 1, &textures[texture].set, 0, nullptr);
        bound_texture = texture;
      }
      pc.draw_index = di.draw_index;
      vkCmdPushConstants(cmd, setup_.layout, kPushStages, 0, sizeof pc, &pc);
      vkCmdDrawIndexed(cmd, sm.index_count, 1, sm.first_index, 0, 0);
    }
  }
}

void FrameRecorder::copyToReadback(const Frame& f, const Slot& s, VkExtent2D extent) const {
  // Readback layout: RGBA8 colour, then float depth, then uint16 ids, each extent.width x extent.height.
  const VkDeviceSize pixels = static_cast<VkDeviceSize>(extent.width) * extent.height;
  VkBufferImageCopy region{};
  region.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
  region.imageExtent = {extent.width, extent.height, 1};
  const VkImageLayout src = VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL;  // the render pass's final layout
  region.bufferOffset = 0;
  if (f.read_color) vkCmdCopyImageToBuffer(ctx_.cmd, s.color.image, src, s.readback.buffer, 1, &region);
  region.bufferOffset = pixels * 4;
  if (f.read_depth) vkCmdCopyImageToBuffer(ctx_.cmd, s.depth_metric.image, src, s.readback.buffer, 1, &region);
  region.bufferOffset = pixels * 8;
  vkCmdCopyImageToBuffer(ctx_.cmd, s.ids.image, src, s.readback.buffer, 1, &region);
}

void readBack(const DeviceContext& ctx, const Slot& s, const Frame& f, VkExtent2D extent, FrameResult& out) {
  const size_t pixels = static_cast<size_t>(extent.width) * extent.height;
  invalidateBuffer(ctx, s.readback);
  out.width = static_cast<int>(extent.width);
  out.height = static_cast<int>(extent.height);
  const auto* base = static_cast<const std::uint8_t*>(s.readback.mapped);
  out.rgba.resize(f.read_color ? pixels * 4 : 0);
  out.depth.resize(f.read_depth ? pixels : 0);
  out.ids.resize(pixels);
  if (f.read_color) std::memcpy(out.rgba.data(), base, pixels * 4);
  if (f.read_depth) std::memcpy(out.depth.data(), base + pixels * 4, pixels * 4);
  std::memcpy(out.ids.data(), base + pixels * 8, pixels * 2);
}

}  // namespace yk6d::renderer
