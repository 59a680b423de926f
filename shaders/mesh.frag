#version 450
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(set = 1, binding = 0) uniform sampler2D albedo_tex;
// Light count as a specialisation constant: a loop with a constant bound costs ~25% less on lavapipe than
// one bounded by a uniform. The renderer builds one pipeline per count on first use.
layout(constant_id = 0) const int NUM_LIGHTS = MAX_LIGHTS;

layout(location = 0) in vec3 v_pos_cam;
layout(location = 1) in vec3 v_normal_cam;
layout(location = 2) in vec2 v_uv;
layout(location = 3) in vec4 v_color;
#ifndef YK6D_NO_GEOMETRY_STAGE
layout(location = 4) in vec3 g_bary;
layout(location = 5) flat in vec3 g_corner_depth;
layout(location = 6) flat in vec4 g_corner_px01;
layout(location = 7) flat in vec2 g_corner_px2;

// Screen-space barycentrics of the point of triangle (a, b, c) nearest to p (Ericson 5.1.5, in 2D).
vec3 closestBarycentric(vec2 p, vec2 a, vec2 b, vec2 c) {
  vec2 ab = b - a, ac = c - a, ap = p - a;
  float d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0.0 && d2 <= 0.0) return vec3(1, 0, 0);
  vec2 bp = p - b;
  float d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0.0 && d4 <= d3) return vec3(0, 1, 0);
  float vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) { float v = d1 / (d1 - d3); return vec3(1.0 - v, v, 0); }
  vec2 cp = p - c;
  float d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0.0 && d5 <= d6) return vec3(0, 0, 1);
  float vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) { float w = d2 / (d2 - d6); return vec3(1.0 - w, 0, w); }
  float va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    float w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return vec3(0, 1.0 - w, w);
  }
  float denom = 1.0 / (va + vb + vc);
  return vec3(1.0 - (vb + vc) * denom, vb * denom, vc * denom);
}
#endif

layout(location = 0) out vec4 out_color;
layout(location = 1) out float out_depth;  // metres along the camera z axis (perspective-correct, exact)
layout(location = 2) out uint out_id;

void main() {
  DrawData d = draws[pc.draw_index];
  vec4 base = d.diffuse * v_color;
  if (d.ids.y != 0u) base *= texture(albedo_tex, v_uv);

  vec3 n = normalize(v_normal_cam);
  vec3 view = normalize(-v_pos_cam);
  if (dot(n, view) < 0.0) n = -n;  // two-sided: CAD meshes often have inconsistent winding

  vec3 diffuse = frame.ambient.rgb;
  vec3 spec = vec3(0.0);
  for (int i = 0; i < NUM_LIGHTS; ++i) {
    Light l = frame.lights[i];
    vec3 to_light = l.position.w > 0.5 ? normalize(l.position.xyz - v_pos_cam) : normalize(-l.position.xyz);
    float ndl = max(dot(n, to_light), 0.0);
    diffuse += l.color.rgb * ndl;
    if (ndl > 0.0) {
      vec3 h = normalize(to_light + view);
      spec += l.color.rgb * pow(max(dot(n, h), 0.0), max(d.specular.a, 1.0));
    }
  }
  out_color = vec4(clamp(base.rgb * diffuse + d.specular.rgb * spec, 0.0, 1.0), base.a);
#ifndef YK6D_NO_GEOMETRY_STAGE
  out_depth = v_pos_cam.z;  // exact wherever the pixel centre is inside the triangle
  if (min(min(g_bary.x, g_bary.y), g_bary.z) < 0.0 && g_corner_depth.x > 0.0) {
    // Covered only through vertex snapping (mesh.geom): depth of the nearest point of the triangle.
    // 1/z is linear in screen space, so screen barycentrics weight the corners' 1/z.
    vec3 l = closestBarycentric(gl_FragCoord.xy, g_corner_px01.xy, g_corner_px01.zw, g_corner_px2);
    out_depth = 1.0 / dot(l, 1.0 / g_corner_depth);
  }
#else
  out_depth = v_pos_cam.z;
#endif
  out_id = d.ids.x;
}
