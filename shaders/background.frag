#version 450
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(set = 1, binding = 0) uniform sampler2D background_tex;
layout(location = 0) in vec2 v_ndc01;   // 0..1 across the image
layout(location = 0) out vec4 out_color;  // depth and id attachments keep their clear values (0 = none)

void main() {
  // Level 0 with bilinear filtering: mip selection per quad costs more than the whole mesh pass on lavapipe.
  out_color = vec4(textureLod(background_tex, pc.uv_rect.xy + v_ndc01 * pc.uv_rect.zw, 0.0).rgb, 1.0);
}
