#include "yk6d/model/primitives.hpp"

#include <cmath>
#include <algorithm>
#include <functional>

namespace yk6d::model {

namespace {

constexpr float kPi = 3.14159265358979323846f;

// Appends a (nu + 1) x (nv + 1) vertex grid over the unit square: at (s, t), surface point `pos` and outward
// normal `normal`; uv = (s, t). Two triangles per cell.
void addGrid(Mesh& m, int nu, int nv, const std::function<Eigen::Vector3f(float, float)>& pos,
             const std::function<Eigen::Vector3f(float, float)>& normal) {
  const auto base = static_cast<std::uint32_t>(m.positions.size());
  for (int j = 0; j <= nv; ++j) {
    for (int i = 0; i <= nu; ++i) {
      const float s = static_cast<float>(i) / static_cast<float>(nu), t = static_cast<float>(j) / static_cast<float>(nv);
      m.positions.push_back(pos(s, t));
      Eigen::Vector3f n = normal(s, t);
      const float len = n.norm();
      m.normals.push_back(len > 0 ? Eigen::Vector3f(n / len) : Eigen::Vector3f(0, 1, 0));
      m.uvs.emplace_back(s, t);
      m.colors.emplace_back(1, 1, 1, 1);
    }
  }
  const auto row = static_cast<std::uint32_t>(nu + 1);
  for (int j = 0; j < nv; ++j) {
    for (int i = 0; i < nu; ++i) {
      const std::uint32_t a = base + static_cast<std::uint32_t>(j) * row + static_cast<std::uint32_t>(i), b = a + 1, c = a + row, d = c + 1;
      m.indices.insert(m.indices.end(), {a, b, d, a, d, c});
    }
  }
}

// A flat disc at height y (radii rx, rz), normal +-y.
void addDisc(Mesh& m, int segments, float rx, float rz, float y, float normal_y) {
  addGrid(
      m, segments, 1,
      [=](float s, float t) {
        const float phi = 2 * kPi * s;
        return Eigen::Vector3f(t * rx * std::cos(phi), y, t * rz * std::sin(phi));
      },
      [=](float, float) { return Eigen::Vector3f(0, normal_y, 0); });
}

}  // namespace

const char* primitiveName(Primitive p) {
  switch (p) {
    case Primitive::Box: return "box";
    case Primitive::Cylinder: return "cylinder";
    case Primitive::Cone: return "cone";
    case Primitive::Ellipsoid: return "ellipsoid";
  }
  return "?";
}

Model makePrimitive(Primitive shape, const Eigen::Vector3d& size, Texture texture, int segments) {
  segments = std::max(segments, 3);
  const Eigen::Vector3f h = (size / 2).cast<float>();  // half extents
  Mesh m;
  switch (shape) {
    case Primitive::Box:
      // Six faces, each its own grid (hard edges: normals are not shared across faces).
      for (int axis = 0; axis < 3; ++axis) {
        for (float sign : {-1.0f, 1.0f}) {
          const int a = (axis + 1) % 3, b = (axis + 2) % 3;
          addGrid(
              m, 1, 1,
              [=](float s, float t) {
                Eigen::Vector3f p;
                p[axis] = sign * h[axis];
                p[a] = (2 * s - 1) * h[a];
                p[b] = (2 * t - 1) * h[b];
                return p;
              },
              [=](float, float) { Eigen::Vector3f n = Eigen::Vector3f::Zero(); n[axis] = sign; return n; });
        }
      }
      break;
    case Primitive::Cylinder:
      addGrid(
          m, segments, 1,
          [=](float s, float t) {
            const float phi = 2 * kPi * s;
            return Eigen::Vector3f(h.x() * std::cos(phi), (2 * t - 1) * h.y(), h.z() * std::sin(phi));
          },
          [=](float s, float) {  // gradient of (x/hx)^2 + (z/hz)^2
            const float phi = 2 * kPi * s;
            return Eigen::Vector3f(std::cos(phi) / h.x(), 0, std::sin(phi) / h.z());
          });
      addDisc(m, segments, h.x(), h.z(), -h.y(), -1);
      addDisc(m, segments, h.x(), h.z(), h.y(), 1);
      break;
    case Primitive::Cone:
      // Apex at +y, base at -y. Normal of the side: gradient of (x/hx)^2 + (z/hz)^2 - ((hy - y) / 2hy)^2.
      addGrid(
          m, segments, segments / 2,
          [=](float s, float t) {
            const float phi = 2 * kPi * s, r = 1 - t;
            return Eigen::Vector3f(r * h.x() * std::cos(phi), (2 * t - 1) * h.y(), r * h.z() * std::sin(phi));
          },
          [=](float s, float) {
            const float phi = 2 * kPi * s;
            return Eigen::Vector3f(std::cos(phi) / h.x(), 1 / (2 * h.y()), std::sin(phi) / h.z());
          });
      addDisc(m, segments, h.x(), h.z(), -h.y(), -1);
      break;
    case Primitive::Ellipsoid:
      addGrid(
          m, segments, segments / 2,
          [=](float s, float t) {
            const float phi = 2 * kPi * s, theta = kPi * t;  // theta from +y down to -y
            return Eigen::Vector3f(h.x() * std::sin(theta) * std::cos(phi), h.y() * std::cos(theta), h.z() * std::sin(theta) * std::sin(phi));
          },
          [=](float s, float t) {
            const float phi = 2 * kPi * s, theta = kPi * t;
            return Eigen::Vector3f(std::sin(theta) * std::cos(phi) / h.x(), std::cos(theta) / h.y(), std::sin(theta) * std::sin(phi) / h.z());
          });
      break;
  }
  Material mat;
  mat.name = primitiveName(shape);
  mat.specular = {0.2f, 0.2f, 0.2f};
  if (!texture.rgba.empty()) {
    mat.diffuse = {1, 1, 1};  // the texture's colours as they are
    mat.texture = 0;
    m.textures.push_back(std::move(texture));
  }
  m.materials.push_back(mat);
  m.submeshes.push_back({0, static_cast<std::uint32_t>(m.indices.size()), 0});

  Model model;
  model.name = std::string("primitive_") + primitiveName(shape);
  model.path = "<" + model.name + ">";
  model.mesh = std::move(m);
  model.box.min = -size / 2;
  model.box.max = size / 2;
  model.textured = model.mesh.materials[0].texture >= 0;
  const auto pts = model.points();
  model.unique_vertices = pts.size();
  model.diameter = exactDiameter(pts);
  return model;
}

}  // namespace yk6d::model
