// Off-screen Vulkan renderer: textured meshes with OpenCV intrinsics -> colour, metric depth, instance ids.
// No window, no surface. Prefers a GPU, falls back to Mesa's lavapipe (CPU).
//
//   auto r = RendererBuilder().maxFramesInFlight(8).build();      // Result<Renderer>
//   MeshHandle m = r->addMesh(model.mesh).take();
//   std::vector<FrameResult> out = r->render({frame}).take();
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"
#include "yk6d/model/mesh.hpp"
#include "yk6d/renderer/frame.hpp"

namespace yk6d::renderer {

struct DeviceInfo {
  std::string name;         // e.g. "llvmpipe (LLVM 15.0.6, 256 bits)"
  std::string type;         // "cpu", "discrete-gpu", "integrated-gpu", "virtual-gpu", "other"
  std::string driver;
  std::uint32_t api_version = 0;
  std::uint32_t max_image_size = 0;  // largest width/height a frame may have
};

class Renderer;

class RendererBuilder {
 public:
  // Device choice: "auto" (default: a GPU if present, else the CPU driver), "cpu", "gpu", or a substring of
  // the device name. $YK6D_VK_DEVICE overrides the default when this is not called.
  RendererBuilder& device(std::string preference);
  // Khronos validation layer with a message counter (default: off; $YK6D_VK_VALIDATION=1 turns it on).
  RendererBuilder& validation(bool enable);
  // Frames recorded into one command buffer and submitted together (default 8).
  RendererBuilder& maxFramesInFlight(int n);
  // Most mesh draws (instances x sub-meshes) in one frame (default 4096).
  RendererBuilder& maxDrawsPerFrame(int n);
  Result<Renderer> build() const;

 private:
  std::string device_;
  int validation_ = -1;  // -1: from the environment
  int frames_in_flight_ = 8;
  int max_draws_ = 4096;
};

class Renderer {
 public:
  Renderer(Renderer&&) noexcept;
  Renderer& operator=(Renderer&&) noexcept;
  ~Renderer();

  const DeviceInfo& device() const;

  // Uploads a mesh with its materials and mip-mapped textures; the handle stays valid for the renderer's life.
  Result<MeshHandle> addMesh(const model::Mesh& mesh);
  // Uploads an RGBA8 image (row-major, top row first) usable as a frame background.
  Result<TextureHandle> addBackground(int width, int height, const std::uint8_t* rgba);

  // Renders the frames (batched maxFramesInFlight per submission) and reads colour, depth and ids back.
  Result<std::vector<FrameResult>> render(const std::vector<Frame>& frames);
  // Same, writing into `out` (resized as needed) so steady-state rendering does not allocate.
  Result<bool> render(const std::vector<Frame>& frames, std::vector<FrameResult>& out);

  const RenderTimings& lastTimings() const;
  // Messages the validation layer reported so far (warnings and errors); 0 when validation is off.
  int validationMessages() const;

 private:
  friend class RendererBuilder;
  struct Impl;
  explicit Renderer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace yk6d::renderer
