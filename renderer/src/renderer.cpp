// Vulkan implementation of yk6d::renderer::Renderer: the glue that owns the Vulkan state and runs render().
// The parts, by role (as vkguide and vk-bootstrap lay theirs out):
//   device.cpp          instance, validation messenger, device choice (device_selector.cpp), logical device
//   resources.cpp       buffers, images, samplers, uploads, texture descriptor sets, mesh packing
//   pipeline.cpp        descriptor layouts, render passes, PipelineBuilder, the background and mesh pipelines
//   frame_recorder.cpp  frame slots and the commands of one frame (uniforms, draws, readback copies)
#include "yk6d/renderer/renderer.hpp"

#include <vulkan/vulkan.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>

#include "deletion_queue.hpp"
#include "device.hpp"
#include "frame_recorder.hpp"
#include "pipeline.hpp"
#include "resources.hpp"
#include "vk_common.hpp"

namespace yk6d::renderer {

struct Renderer::Impl {
  DeviceInfo info;
  RenderTimings timings;
  int frames_in_flight = 8;
  int max_draws = 4096;
  bool broken = false;  // a submission failed or timed out: the command buffer may still be pending
  // This renderer's validation messages: the debug messenger's pUserData. Impl lives on the heap and never
  // moves, so the address stays valid for the messenger's life.
  std::atomic<int> validation_messages{0};

  VulkanInstance instance;
  DeviceContext ctx;
  DescriptorLayouts layouts;
  VkRenderPass pass_clear = VK_NULL_HANDLE;  // clears every attachment
  VkRenderPass pass_keep = VK_NULL_HANDLE;   // keeps the colour target (background copied in first)
  VkPipeline pipe_background = VK_NULL_HANDLE;
  MeshPipelineCache mesh_pipelines;
  VkSampler sampler_repeat = VK_NULL_HANDLE;  // mesh textures
  VkSampler sampler_clamp = VK_NULL_HANDLE;   // backgrounds
  TextureSets texture_sets;
  FrameRecorder recorder;

  std::vector<GpuTexture> textures;        // mesh textures and backgrounds; [0] = 1x1 white
  std::vector<std::uint32_t> backgrounds;  // TextureHandle -> index into textures
  std::vector<GpuMesh> meshes;

  VkExtent2D extent{0, 0};  // of every slot's targets
  std::vector<Slot> slots;
  DeletionQueue targets_deletion;  // size-dependent, flushed on resize
  DeletionQueue deletion;          // everything else, flushed at destruction

  ~Impl() {
    if (broken) return;  // the device may never go idle: leak rather than hang
    if (ctx.device) vkDeviceWaitIdle(ctx.device);
    targets_deletion.flush();
    deletion.flush();
  }

  void build(bool validation, const std::string& device_preference) {
    instance = createInstance(validation, &validation_messages, deletion);
    const PhysicalDevice physical = pickPhysicalDevice(instance.instance, device_preference);
    info = physical.info;
    ctx = createDevice(physical, deletion);

    layouts = createDescriptorLayouts(ctx.device, deletion);
    sampler_repeat = createSampler(ctx, VK_SAMPLER_ADDRESS_MODE_REPEAT, deletion);
    sampler_clamp = createSampler(ctx, VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE, deletion);
    pass_clear = createRenderPass(ctx.device, ColorTarget::Clear, deletion);
    pass_keep = createRenderPass(ctx.device, ColorTarget::Keep, deletion);

    mesh_pipelines = MeshPipelineCache(ctx, layouts.pipeline, pass_clear, deletion);
    pipe_background = createBackgroundPipeline(ctx, layouts.pipeline, pass_clear, deletion);
    mesh_pipelines.get(1);  // the common case, so the first frame does not pay for it

    slots.resize(frames_in_flight);
    createSlotUniforms(ctx, layouts.frame, max_draws, slots, deletion);
    texture_sets = TextureSets(ctx.device, layouts.texture);
    FrameRecorderSetup setup;
    setup.pass_clear = pass_clear;
    setup.pass_keep = pass_keep;
    setup.layout = layouts.pipeline;
    setup.background = pipe_background;
    setup.meshes = &meshes;
    setup.textures = &textures;
    setup.backgrounds = &backgrounds;
    setup.max_draws = max_draws;
    recorder = FrameRecorder(ctx, setup);

    const std::uint8_t white[4] = {255, 255, 255, 255};
    addTexture(1, 1, white, sampler_repeat);  // textures[0]: bound for untextured draws
  }

  // ------------------------------------------------------------------------- meshes and textures

  std::uint32_t addTexture(int w, int h, const std::uint8_t* rgba, VkSampler sampler) {
    if (w <= 0 || h <= 0 || !rgba) throw VkFailure("texture has no pixels");
    if (static_cast<std::uint32_t>(std::max(w, h)) > info.max_image_size)
      throw VkFailure("texture " + std::to_string(w) + "x" + std::to_string(h) + " exceeds the device limit " +
                      std::to_string(info.max_image_size));
    GpuTexture tex;
    tex.image = uploadTextureImage(ctx, w, h, rgba, deletion);
    tex.set = texture_sets.allocate(tex.image.view, sampler, deletion);
    textures.push_back(tex);
    return static_cast<std::uint32_t>(textures.size() - 1);
  }

  MeshHandle addMesh(const model::Mesh& mesh) {
    const std::vector<gpu::Vertex> verts = packVertices(mesh);
    GpuMesh gm;
    gm.vertices = uploadBuffer(ctx, verts.data(), verts.size() * sizeof(gpu::Vertex), VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, deletion);
    gm.indices = uploadBuffer(ctx, mesh.indices.data(), mesh.indices.size() * sizeof(std::uint32_t), VK_BUFFER_USAGE_INDEX_BUFFER_BIT,
                              deletion);
    std::vector<int> texture_of(mesh.textures.size(), -1);  // mesh texture -> index into textures
    for (size_t t = 0; t < mesh.textures.size(); ++t) {
      const auto& tx = mesh.textures[t];
      if (tx.width > 0 && tx.height > 0 && tx.rgba.size() == static_cast<size_t>(tx.width) * tx.height * 4)
        texture_of[t] = static_cast<int>(addTexture(tx.width, tx.height, tx.rgba.data(), sampler_repeat));
    }
    gm.submeshes = packSubMeshes(mesh, texture_of);
    meshes.push_back(std::move(gm));
    return static_cast<MeshHandle>(meshes.size() - 1);
  }

  // ------------------------------------------------------------------------------------ render

  void ensureTargets(VkExtent2D ext) {
    if (ext.width == extent.width && ext.height == extent.height) return;
    vkDeviceWaitIdle(ctx.device);
    targets_deletion.flush();
    extent = {0, 0};  // until every slot is rebuilt: a failure below must not leave stale handles in use
    for (Slot& s : slots) createSlotTargets(ctx, pass_clear, ext, s, targets_deletion);
    extent = ext;
  }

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

  // Records `count` frames of the current extent (one slot each) into one command buffer, submits, waits and
  // reads back.
  void renderChunk(const Frame* frames, int count, FrameResult* out) {
    using Clock = std::chrono::steady_clock;
    const VkCommandBuffer cmd = ctx.cmd;
    const auto t_start = Clock::now();
    check(vkResetCommandBuffer(cmd, 0), "vkResetCommandBuffer");
    auto bi = vkinit::beginOneTime();
    check(vkBeginCommandBuffer(cmd, &bi), "vkBeginCommandBuffer");
    for (int i = 0; i < count; ++i)
      recorder.record(frames[i], slots[i], extent, mesh_pipelines.get(static_cast<int>(frames[i].lights.size())));
    VkMemoryBarrier host{VK_STRUCTURE_TYPE_MEMORY_BARRIER};  // readback copies finish before the CPU reads
    host.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
    host.dstAccessMask = VK_ACCESS_HOST_READ_BIT;
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_HOST_BIT, 0, 1, &host, 0, nullptr, 0, nullptr);
    check(vkEndCommandBuffer(cmd), "vkEndCommandBuffer");
    const auto t_recorded = Clock::now();
    VkSubmitInfo si{VK_STRUCTURE_TYPE_SUBMIT_INFO};
    si.commandBufferCount = 1;
    si.pCommandBuffers = &cmd;
    broken = true;  // until the fence says the submission finished
    check(vkQueueSubmit(ctx.queue, 1, &si, ctx.fence), "vkQueueSubmit");
    // Bounded wait: a lost device or a hung driver becomes an error instead of a hang. Waited in 1 s slices, of
    // which only those that took about 1 s count: a slice that took far longer means this process was stopped
    // (Ctrl-Z, SIGSTOP, a debugger, a suspended machine), and lavapipe's threads with it, which is no hang.
    constexpr double kBudgetS = 120, kSliceS = 1;
    double waited_s = 0;
    VkResult wr = VK_TIMEOUT;
    while (true) {
      const auto t_slice = Clock::now();
      wr = vkWaitForFences(ctx.device, 1, &ctx.fence, VK_TRUE, static_cast<std::uint64_t>(kSliceS * 1e9));
      if (wr != VK_TIMEOUT) break;
      const double took_s = std::chrono::duration<double>(Clock::now() - t_slice).count();
      if (took_s < 3 * kSliceS) waited_s += took_s;
      if (waited_s >= kBudgetS) throw VkFailure("Vulkan: rendering did not finish within 120 s");
    }
    check(wr, "vkWaitForFences");
    broken = false;
    vkResetFences(ctx.device, 1, &ctx.fence);
    const auto t_rendered = Clock::now();
    for (int i = 0; i < count; ++i) readBack(ctx, slots[i], frames[i], extent, out[i]);
    const auto t_read = Clock::now();
    auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
    timings.record_ms += ms(t_start, t_recorded);
    timings.gpu_ms += ms(t_recorded, t_rendered);
    timings.readback_ms += ms(t_rendered, t_read);
    timings.frames += count;
  }

  void render(const std::vector<Frame>& frames, std::vector<FrameResult>& out) {
    if (broken) throw VkFailure("Vulkan: renderer unusable after an earlier failed or timed-out submission");
    for (const Frame& f : frames) validateFrame(f);
    out.resize(frames.size());
    timings = RenderTimings{};
    size_t i = 0;
    while (i < frames.size()) {  // chunks of consecutive frames of one size, at most frames_in_flight long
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
    impl->build(validation, pref);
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
    const std::uint32_t t = impl_->addTexture(width, height, rgba, impl_->sampler_clamp);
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

int Renderer::validationMessages() const { return impl_->validation_messages.load(); }

}  // namespace yk6d::renderer
