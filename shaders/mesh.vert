#version 450
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(location = 0) in vec3 in_pos;     // model frame, metres
layout(location = 1) in vec3 in_normal;
layout(location = 2) in vec2 in_uv;
layout(location = 3) in vec4 in_color;

layout(location = 0) out vec3 v_pos_cam;
layout(location = 1) out vec3 v_normal_cam;
layout(location = 2) out vec2 v_uv;
layout(location = 3) out vec4 v_color;

void main() {
  DrawData d = draws[pc.draw_index];
  vec4 pos_cam = d.model_view * vec4(in_pos, 1.0);
  v_pos_cam = pos_cam.xyz;
  v_normal_cam = vec3(dot(d.normal_rows[0].xyz, in_normal), dot(d.normal_rows[1].xyz, in_normal),
                      dot(d.normal_rows[2].xyz, in_normal));
  v_uv = in_uv;
  v_color = in_color;
  gl_Position = frame.proj * pos_cam;
}
