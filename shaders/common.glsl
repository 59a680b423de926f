// Structures shared with renderer/src/gpu_types.hpp (static_asserts there keep the layouts in step).
#define MAX_LIGHTS 8

struct Light {
  vec4 position;   // xyz camera frame (metres); w = 1 point light, w = 0 directional (xyz = direction of travel)
  vec4 color;      // rgb colour * intensity; a unused
};

layout(std140, set = 0, binding = 0) uniform FrameUniforms {
  mat4 proj;               // camera frame -> clip, derived from K (renderer/src/projection.cpp)
  vec4 ambient;            // rgb ambient light
  ivec4 counts;            // x = number of lights, y = image width, z = image height (pixels)
  Light lights[MAX_LIGHTS];
} frame;

struct DrawData {
  mat4 model_view;         // model -> camera (R_m2c * scale, t_m2c)
  vec4 normal_rows[3];     // rows of the normal matrix (inverse-transpose of R * scale), xyz used
  vec4 diffuse;            // rgb base colour (material Kd * tweak), a opacity
  vec4 specular;           // rgb specular colour, a shininess
  uvec4 ids;               // x instance id written to the mask, y 1 = sample the texture
};

layout(std430, set = 0, binding = 1) readonly buffer Draws { DrawData draws[]; };

layout(push_constant) uniform Push {
  uint draw_index;         // mesh pass: index into draws[]
  uint pad0, pad1, pad2;
  vec4 uv_rect;            // background pass: xy offset, zw scale of the texture window
} pc;
