// C++ mirrors of the structures in shaders/common.glsl. Every one is static_assert-ed against the std140 /
// std430 layout the shaders declare, so a change on one side cannot silently shift the other.
#pragma once

#include <cstddef>
#include <cstdint>

namespace yk6d::renderer::gpu {

inline constexpr int kMaxLights = 8;  // MAX_LIGHTS in common.glsl

struct alignas(16) Light {
  float position[4];  // xyz camera frame; w = 1 point, 0 directional
  float color[4];     // rgb * intensity
};
static_assert(sizeof(Light) == 32, "Light must match std140 layout");

struct alignas(16) FrameUniforms {
  float proj[16];     // column-major mat4
  float ambient[4];
  std::int32_t counts[4];
  Light lights[kMaxLights];
};
static_assert(offsetof(FrameUniforms, ambient) == 64, "FrameUniforms.ambient offset");
static_assert(offsetof(FrameUniforms, counts) == 80, "FrameUniforms.counts offset");
static_assert(offsetof(FrameUniforms, lights) == 96, "FrameUniforms.lights offset");
static_assert(sizeof(FrameUniforms) == 96 + 32 * kMaxLights, "FrameUniforms size");

struct alignas(16) DrawData {
  float model_view[16];     // column-major mat4
  float normal_rows[3][4];
  float diffuse[4];
  float specular[4];        // rgb, a = shininess
  std::uint32_t ids[4];     // x instance id, y textured
};
static_assert(offsetof(DrawData, normal_rows) == 64, "DrawData.normal_rows offset");
static_assert(offsetof(DrawData, diffuse) == 112, "DrawData.diffuse offset");
static_assert(offsetof(DrawData, specular) == 128, "DrawData.specular offset");
static_assert(offsetof(DrawData, ids) == 144, "DrawData.ids offset");
static_assert(sizeof(DrawData) == 160, "DrawData must match std430 array stride");

struct PushConstants {
  std::uint32_t draw_index;
  std::uint32_t pad[3];
  float uv_rect[4];
};
static_assert(offsetof(PushConstants, uv_rect) == 16, "PushConstants.uv_rect offset");
static_assert(sizeof(PushConstants) == 32, "PushConstants size");

// Vertex buffer layout (locations 0..3 in mesh.vert).
struct Vertex {
  float pos[3];     // metres, model frame
  float normal[3];
  float uv[2];
  std::uint8_t color[4];  // RGBA8 unorm
};
static_assert(sizeof(Vertex) == 36, "Vertex size");

}  // namespace yk6d::renderer::gpu
