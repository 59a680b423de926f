#version 450
// Full-screen triangle; no vertex buffer.
layout(location = 0) out vec2 v_ndc01;
void main() {
  vec2 p = vec2(float((gl_VertexIndex << 1) & 2), float(gl_VertexIndex & 2));  // (0,0) (2,0) (0,2)
  v_ndc01 = p;
  gl_Position = vec4(p * 2.0 - 1.0, 1.0, 1.0);
}
