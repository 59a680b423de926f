// What one rendered frame is made of, and what comes back. Plain data; no Vulkan types here.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/pose.hpp"

namespace yk6d::renderer {

using MeshHandle = std::uint32_t;     // from Renderer::addMesh
using TextureHandle = std::uint32_t;  // from Renderer::addBackground
inline constexpr TextureHandle kNoBackground = 0xffffffffu;
inline constexpr int kMaxLights = 8;

struct Light {
  enum class Type { Point, Directional };
  Type type = Type::Point;
  Eigen::Vector3d position_cam = Eigen::Vector3d::Zero();         // point light, camera frame, metres
  Eigen::Vector3d direction_cam = Eigen::Vector3d(0, 0, 1);       // directional: direction the light travels
  Eigen::Vector3f color = Eigen::Vector3f::Ones();                // rgb 0..1
  float intensity = 1.0f;
};

// Per-instance changes to the mesh's materials (domain randomisation).
struct MaterialTweak {
  Eigen::Vector3f diffuse_gain = Eigen::Vector3f::Ones();  // multiplies Kd (and texture)
  float specular_gain = 1.0f;                               // multiplies Ks
  float shininess_gain = 1.0f;                              // multiplies Ns
};

struct Instance {
  MeshHandle mesh = 0;
  geometry::Pose pose;            // model -> camera (metres)
  double scale = 1.0;             // uniform scale of the model before the pose (distractors, markers)
  std::uint16_t id = 1;           // written to the instance mask; 0 is reserved for background
  MaterialTweak material;
  // Keep silhouette-edge depth on the mesh (shaders/mesh.geom). Costs a geometry stage per triangle, which on
  // lavapipe runs serially: worth it for labelled objects, not for large distractor meshes.
  bool exact_depth = true;
};

struct Frame {
  geometry::PinholeCamera camera;  // OpenCV K and image size
  double near_m = 0.01;            // clip planes, metres
  double far_m = 100.0;
  TextureHandle background = kNoBackground;
  // Window of the background texture stretched over the image, in texture uv (0..1): x0, y0, width, height.
  Eigen::Vector4f background_uv = Eigen::Vector4f(0, 0, 1, 1);
  // Alternative to a texture: an image of exactly the frame's size (RGBA8, row-major, top row first), copied
  // into the colour target instead of drawn; several times cheaper on lavapipe than sampling a texture. Must
  // stay valid during render(). Takes precedence over `background`.
  const std::uint8_t* background_pixels = nullptr;
  Eigen::Vector3f clear_color = Eigen::Vector3f::Zero();  // used without a background
  Eigen::Vector3f ambient = Eigen::Vector3f::Constant(0.25f);
  std::vector<Light> lights;       // at most kMaxLights
  std::vector<Instance> instances;
  // What to copy back (instance ids always). Skipping colour and depth saves ~2/3 of the readback for
  // mask-only frames such as amodal masks; the skipped FrameResult buffers are left empty.
  bool read_color = true;
  bool read_depth = true;
};

struct FrameResult {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgba;     // row-major, 4 bytes per pixel
  std::vector<float> depth;           // metres along the camera z axis; 0 where no surface
  std::vector<std::uint16_t> ids;     // instance id per pixel; 0 = background

  std::uint16_t idAt(int u, int v) const { return ids[static_cast<size_t>(v) * width + u]; }
  float depthAt(int u, int v) const { return depth[static_cast<size_t>(v) * width + u]; }
};

// Wall-clock split of the last render call, milliseconds per frame.
struct RenderTimings {
  double record_ms = 0;    // CPU: filling uniforms and recording commands
  double gpu_ms = 0;       // submit to fence (the rasterisation itself on lavapipe)
  double readback_ms = 0;  // copying the three images into FrameResults
  int frames = 0;
};

}  // namespace yk6d::renderer
