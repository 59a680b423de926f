#include "pipeline.hpp"

#include <string>

#include "vk_common.hpp"
#include "yk6d/shaders/background_frag.h"
#include "yk6d/shaders/background_vert.h"
#include "yk6d/shaders/mesh_frag.h"
#include "yk6d/shaders/mesh_frag_nogeom.h"
#include "yk6d/shaders/mesh_geom.h"
#include "yk6d/shaders/mesh_vert.h"

namespace yk6d::renderer {

VkShaderModule shaderModule(VkDevice device, const std::uint32_t* code, std::size_t bytes, const char* name, DeletionQueue& dq) {
  VkShaderModuleCreateInfo ci{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
  ci.codeSize = bytes;
  ci.pCode = code;
  VkShaderModule m;
  const VkResult r = vkCreateShaderModule(device, &ci, nullptr, &m);
  if (r != VK_SUCCESS) throw VkFailure(std::string("Vulkan: shader ") + name + " failed to load (" + vkinit::resultName(r) + ")");
  dq.push([device, m]() { vkDestroyShaderModule(device, m, nullptr); });
  return m;
}

DescriptorLayouts createDescriptorLayouts(VkDevice device, DeletionQueue& dq) {
  DescriptorLayouts out;
  VkDescriptorSetLayoutBinding frame_bindings[2]{};
  frame_bindings[0].binding = 0;
  frame_bindings[0].descriptorType = VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER;
  frame_bindings[0].descriptorCount = 1;
  frame_bindings[0].stageFlags = VK_SHADER_STAGE_VERTEX_BIT | VK_SHADER_STAGE_GEOMETRY_BIT | VK_SHADER_STAGE_FRAGMENT_BIT;
  frame_bindings[1] = frame_bindings[0];
  frame_bindings[1].binding = 1;
  frame_bindings[1].descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
  VkDescriptorSetLayoutCreateInfo li{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
  li.bindingCount = 2;
  li.pBindings = frame_bindings;
  check(vkCreateDescriptorSetLayout(device, &li, nullptr, &out.frame), "vkCreateDescriptorSetLayout");
  const VkDescriptorSetLayout frame = out.frame;
  dq.push([device, frame]() { vkDestroyDescriptorSetLayout(device, frame, nullptr); });

  VkDescriptorSetLayoutBinding texture_binding{};
  texture_binding.binding = 0;
  texture_binding.descriptorType = VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER;
  texture_binding.descriptorCount = 1;
  texture_binding.stageFlags = VK_SHADER_STAGE_FRAGMENT_BIT;
  li.bindingCount = 1;
  li.pBindings = &texture_binding;
  check(vkCreateDescriptorSetLayout(device, &li, nullptr, &out.texture), "vkCreateDescriptorSetLayout");
  const VkDescriptorSetLayout texture = out.texture;
  dq.push([device, texture]() { vkDestroyDescriptorSetLayout(device, texture, nullptr); });

  VkPushConstantRange pc{VK_SHADER_STAGE_VERTEX_BIT | VK_SHADER_STAGE_FRAGMENT_BIT, 0, sizeof(gpu::PushConstants)};
  VkDescriptorSetLayout sets[2] = {out.frame, out.texture};
  VkPipelineLayoutCreateInfo pi{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
  pi.setLayoutCount = 2;
  pi.pSetLayouts = sets;
  pi.pushConstantRangeCount = 1;
  pi.pPushConstantRanges = &pc;
  check(vkCreatePipelineLayout(device, &pi, nullptr, &out.pipeline), "vkCreatePipelineLayout");
  const VkPipelineLayout pl = out.pipeline;
  dq.push([device, pl]() { vkDestroyPipelineLayout(device, pl, nullptr); });
  return out;
}

VkRenderPass createRenderPass(VkDevice device, ColorTarget color, DeletionQueue& dq) {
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
  if (color == ColorTarget::Keep) {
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
  dq.push([device, rp]() { vkDestroyRenderPass(device, rp, nullptr); });
  return rp;
}

// ------------------------------------------------------------------------------------- PipelineBuilder

PipelineBuilder& PipelineBuilder::shaders(VkShaderModule vs, VkShaderModule gs, VkShaderModule fs) {
  vs_ = vs;
  gs_ = gs;
  fs_ = fs;
  return *this;
}
PipelineBuilder& PipelineBuilder::vertexInput(VertexInput input) {
  vertex_input_ = input;
  return *this;
}
PipelineBuilder& PipelineBuilder::lightCount(int n) {
  has_light_count_ = true;
  light_count_ = n;
  return *this;
}
PipelineBuilder& PipelineBuilder::depthTest(bool enable) {
  depth_test_ = enable;
  return *this;
}
PipelineBuilder& PipelineBuilder::blending(Blend blend) {
  blend_ = blend;
  return *this;
}
PipelineBuilder& PipelineBuilder::colorOnly(bool enable) {
  color_only_ = enable;
  return *this;
}

VkPipeline PipelineBuilder::build(VkDevice device, VkPipelineLayout layout, VkRenderPass pass, DeletionQueue& dq) const {
  VkPipelineShaderStageCreateInfo stages[3] = {vkinit::shaderStage(VK_SHADER_STAGE_VERTEX_BIT, vs_),
                                               vkinit::shaderStage(VK_SHADER_STAGE_FRAGMENT_BIT, fs_),
                                               vkinit::shaderStage(VK_SHADER_STAGE_GEOMETRY_BIT, gs_)};
  VkSpecializationMapEntry spec_entry{0, 0, sizeof(std::int32_t)};
  VkSpecializationInfo spec{1, &spec_entry, sizeof(std::int32_t), &light_count_};
  if (has_light_count_) stages[1].pSpecializationInfo = &spec;

  VkVertexInputBindingDescription binding{0, sizeof(gpu::Vertex), VK_VERTEX_INPUT_RATE_VERTEX};
  VkVertexInputAttributeDescription attrs[4] = {
      {0, 0, VK_FORMAT_R32G32B32_SFLOAT, offsetof(gpu::Vertex, pos)},
      {1, 0, VK_FORMAT_R32G32B32_SFLOAT, offsetof(gpu::Vertex, normal)},
      {2, 0, VK_FORMAT_R32G32_SFLOAT, offsetof(gpu::Vertex, uv)},
      {3, 0, VK_FORMAT_R8G8B8A8_UNORM, offsetof(gpu::Vertex, color)}};
  VkPipelineVertexInputStateCreateInfo vi{VK_STRUCTURE_TYPE_PIPELINE_VERTEX_INPUT_STATE_CREATE_INFO};
  if (vertex_input_ == VertexInput::Mesh) {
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
  rs.cullMode = VK_CULL_MODE_NONE;
  rs.frontFace = VK_FRONT_FACE_COUNTER_CLOCKWISE;
  rs.lineWidth = 1.0f;
  VkPipelineMultisampleStateCreateInfo ms{VK_STRUCTURE_TYPE_PIPELINE_MULTISAMPLE_STATE_CREATE_INFO};
  ms.rasterizationSamples = VK_SAMPLE_COUNT_1_BIT;
  VkPipelineDepthStencilStateCreateInfo ds{VK_STRUCTURE_TYPE_PIPELINE_DEPTH_STENCIL_STATE_CREATE_INFO};
  ds.depthTestEnable = depth_test_ ? VK_TRUE : VK_FALSE;
  ds.depthWriteEnable = depth_test_ ? VK_TRUE : VK_FALSE;
  ds.depthCompareOp = VK_COMPARE_OP_LESS;

  VkPipelineColorBlendAttachmentState cb[3]{};  // colour, metric depth, id
  for (auto& c : cb) c.colorWriteMask = 0xf;
  if (color_only_) cb[1].colorWriteMask = cb[2].colorWriteMask = 0;
  if (blend_ == Blend::Alpha) {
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
  ci.stageCount = gs_ ? 3 : 2;  // the geometry stage is last in `stages`
  ci.pStages = stages;
  ci.pVertexInputState = &vi;
  ci.pInputAssemblyState = &ia;
  ci.pViewportState = &vp;
  ci.pRasterizationState = &rs;
  ci.pMultisampleState = &ms;
  ci.pDepthStencilState = &ds;
  ci.pColorBlendState = &cbs;
  ci.pDynamicState = &dy;
  ci.layout = layout;
  ci.renderPass = pass;
  VkPipeline p;
  check(vkCreateGraphicsPipelines(device, VK_NULL_HANDLE, 1, &ci, nullptr, &p), "vkCreateGraphicsPipelines");
  dq.push([device, p]() { vkDestroyPipeline(device, p, nullptr); });
  return p;
}

// ------------------------------------------------------------------------------------ the pipelines

VkPipeline createBackgroundPipeline(const DeviceContext& ctx, VkPipelineLayout layout, VkRenderPass pass, DeletionQueue& dq) {
  DeletionQueue modules;  // not needed once the pipeline exists
  const VkShaderModule vs = shaderModule(ctx.device, spv_background_vert, sizeof(spv_background_vert), "background.vert", modules);
  const VkShaderModule fs = shaderModule(ctx.device, spv_background_frag, sizeof(spv_background_frag), "background.frag", modules);
  const VkPipeline p = PipelineBuilder()
                           .shaders(vs, VK_NULL_HANDLE, fs)
                           .vertexInput(VertexInput::None)
                           .depthTest(false)
                           .colorOnly(ctx.independent_blend)
                           .build(ctx.device, layout, pass, dq);
  modules.flush();
  return p;
}

MeshPipelineCache::MeshPipelineCache(const DeviceContext& ctx, VkPipelineLayout layout, VkRenderPass pass, DeletionQueue& dq)
    : device_(ctx.device), independent_blend_(ctx.independent_blend), geometry_stage_(ctx.geometry_stage), layout_(layout),
      pass_(pass), dq_(&dq) {
  vs_ = shaderModule(device_, spv_mesh_vert, sizeof(spv_mesh_vert), "mesh.vert", dq);
  fs_fast_ = shaderModule(device_, spv_mesh_frag_nogeom, sizeof(spv_mesh_frag_nogeom), "mesh.frag (no geometry stage)", dq);
  if (geometry_stage_) {
    gs_ = shaderModule(device_, spv_mesh_geom, sizeof(spv_mesh_geom), "mesh.geom", dq);
    fs_ = shaderModule(device_, spv_mesh_frag, sizeof(spv_mesh_frag), "mesh.frag", dq);
  }
}

const MeshPipelines& MeshPipelineCache::get(int num_lights) {
  MeshPipelines& p = by_lights_[num_lights];
  if (p.opaque) return p;
  const PipelineBuilder mesh = PipelineBuilder().vertexInput(VertexInput::Mesh).depthTest(true).lightCount(num_lights);
  auto build = [&](VkShaderModule gs, VkShaderModule fs, Blend blend) {
    return PipelineBuilder(mesh).shaders(vs_, gs, fs).blending(blend).build(device_, layout_, pass_, *dq_);
  };
  p.opaque_fast = build(VK_NULL_HANDLE, fs_fast_, Blend::None);
  p.blend_fast = independent_blend_ ? build(VK_NULL_HANDLE, fs_fast_, Blend::Alpha) : p.opaque_fast;
  if (geometry_stage_) {
    p.opaque = build(gs_, fs_, Blend::None);
    p.blend = independent_blend_ ? build(gs_, fs_, Blend::Alpha) : p.opaque;
  } else {
    p.opaque = p.opaque_fast;
    p.blend = p.blend_fast;
  }
  return p;
}

}  // namespace yk6d::renderer
