#version 450
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
// Pass-through geometry stage that gives each fragment its triangle's corners in pixels and their depths.
// Why: rasterisers snap vertices to a sub-pixel grid (8 bits on lavapipe), so a pixel centre just outside a
// triangle can be covered; plain interpolation then extrapolates beyond the edge, and on a triangle seen
// almost edge-on that moves the depth by millimetres. mesh.frag moves such a pixel centre to the nearest
// point of the triangle (a few 1/256 px away) and takes the depth there, so the point stays on the mesh.
layout(triangles) in;
layout(triangle_strip, max_vertices = 3) out;

layout(location = 0) in vec3 v_pos_cam[];
layout(location = 1) in vec3 v_normal_cam[];
layout(location = 2) in vec2 v_uv[];
layout(location = 3) in vec4 v_color[];

layout(location = 0) out vec3 g_pos_cam;
layout(location = 1) out vec3 g_normal_cam;
layout(location = 2) out vec2 g_uv;
layout(location = 3) out vec4 g_color;
layout(location = 4) out vec3 g_bary;               // perspective-correct = barycentrics on the 3D triangle
layout(location = 5) flat out vec3 g_corner_depth;  // camera z of the three corners, metres (0: unusable)
layout(location = 6) flat out vec4 g_corner_px01;   // corners 0 and 1, framebuffer pixels
layout(location = 7) flat out vec2 g_corner_px2;    // corner 2

void main() {
  vec3 corner_depth = vec3(v_pos_cam[0].z, v_pos_cam[1].z, v_pos_cam[2].z);
  vec2 px[3];
  const vec2 size = vec2(frame.counts.yz);
  for (int i = 0; i < 3; ++i) {
    const vec4 c = gl_in[i].gl_Position;
    px[i] = (c.xy / max(c.w, 1e-12) * 0.5 + 0.5) * size;
  }
  // Corners behind the camera have no pixel position (the triangle is clipped later): flag it.
  if (min(min(gl_in[0].gl_Position.w, gl_in[1].gl_Position.w), gl_in[2].gl_Position.w) <= 0.0) corner_depth = vec3(0.0);
  for (int i = 0; i < 3; ++i) {
    gl_Position = gl_in[i].gl_Position;
    g_pos_cam = v_pos_cam[i];
    g_normal_cam = v_normal_cam[i];
    g_uv = v_uv[i];
    g_color = v_color[i];
    g_bary = vec3(i == 0, i == 1, i == 2);
    g_corner_depth = corner_depth;
    g_corner_px01 = vec4(px[0], px[1]);
    g_corner_px2 = px[2];
    EmitVertex();
  }
  EndPrimitive();
}
