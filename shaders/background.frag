#version 450
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(set = 1, binding = 0) uniform sampler2D background_tex;
layout(location = 0) in vec2 v_ndc01;   // 0..1 across the image
layout(location = 0) out vec4 out_color;
layout(location = 1) out float out_depth;  // masked off where possible: the clear value (0 = none) stays
layout(location = 2) out uint out_id;

void main() {
  // Level 0 with bilinear filtering: mip selection per quad costs more than the whole mesh pass on lavapipe.
  out_color = vec4(textureLod(background_tex, pc.uv_rect.xy + v_ndc01 * pc.uv_rect.zw, 0.0).rgb, 1.0);
  out_depth = 0.0;
  out_id = 0u;
}
