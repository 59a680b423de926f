// In-memory triangle mesh of a CAD model, ready for rendering: metres, model frame, re-centred on its 3D box.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <string>
#include <vector>

namespace yk6d::model {

struct Texture {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgba;  // row-major, top row first, 4 bytes per pixel
  std::string source;              // file path or "<embedded N>"
};

struct Material {
  std::string name;
  Eigen::Vector3f diffuse{0.8f, 0.8f, 0.8f};   // Kd, linear 0..1
  Eigen::Vector3f specular{0.1f, 0.1f, 0.1f};  // Ks
  float shininess = 16.0f;                      // Phong exponent (Ns)
  float opacity = 1.0f;                         // d; < 1 is drawn blended
  int texture = -1;                             // index into Mesh::textures, -1 = none
};

// A run of triangles sharing one material.
struct SubMesh {
  std::uint32_t first_index = 0;  // into Mesh::indices
  std::uint32_t index_count = 0;
  int material = 0;
};

struct Mesh {
  std::vector<Eigen::Vector3f> positions;  // metres, model frame
  std::vector<Eigen::Vector3f> normals;    // unit, one per position
  std::vector<Eigen::Vector2f> uvs;        // texture coords, (0, 0) = top-left of the image; one per position
  std::vector<Eigen::Vector4f> colors;     // vertex RGBA 0..1, one per position (white when the file has none)
  std::vector<std::uint32_t> indices;      // 3 per triangle
  std::vector<SubMesh> submeshes;
  std::vector<Material> materials;
  std::vector<Texture> textures;

  std::size_t triangleCount() const { return indices.size() / 3; }
};

}  // namespace yk6d::model
