// glTF 2.0 (.gltf/.glb) through tinygltf. glTF is metres and y-up by specification; nodes are flattened.
#include <tiny_gltf.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <functional>

#include "loaders.hpp"

namespace yk6d::model::detail {

namespace {

// Index i of an index accessor, read as an integer (a float would lose indices above 2^24).
std::uint32_t readIndex(const tinygltf::Model& g, const tinygltf::Accessor& acc, size_t i) {
  const tinygltf::BufferView& view = g.bufferViews[acc.bufferView];
  const int size = tinygltf::GetComponentSizeInBytes(acc.componentType);
  const size_t stride = view.byteStride ? view.byteStride : static_cast<size_t>(size);
  const unsigned char* p = g.buffers[view.buffer].data.data() + view.byteOffset + acc.byteOffset + i * stride;
  switch (acc.componentType) {
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return *p;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: { std::uint16_t v; std::memcpy(&v, p, 2); return v; }
    default: { std::uint32_t v; std::memcpy(&v, p, 4); return v; }
  }
}

// Reads accessor element i, component c as float (handles strides, normalised integers).
float readComponent(const tinygltf::Model& g, const tinygltf::Accessor& acc, size_t i, int c) {
  const tinygltf::BufferView& view = g.bufferViews[acc.bufferView];
  const tinygltf::Buffer& buf = g.buffers[view.buffer];
  const int comp_size = tinygltf::GetComponentSizeInBytes(acc.componentType);
  const int n_comp = tinygltf::GetNumComponentsInType(acc.type);
  const size_t stride = view.byteStride ? view.byteStride : static_cast<size_t>(comp_size * n_comp);
  const unsigned char* p = buf.data.data() + view.byteOffset + acc.byteOffset + i * stride + c * comp_size;
  switch (acc.componentType) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT: { float v; std::memcpy(&v, p, 4); return v; }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return acc.normalized ? *p / 255.0f : *p;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      std::uint16_t v; std::memcpy(&v, p, 2); return acc.normalized ? v / 65535.0f : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: { std::uint32_t v; std::memcpy(&v, p, 4); return static_cast<float>(v); }
    case TINYGLTF_COMPONENT_TYPE_BYTE: { std::int8_t v; std::memcpy(&v, p, 1); return acc.normalized ? std::max(v / 127.0f, -1.0f) : v; }
    case TINYGLTF_COMPONENT_TYPE_SHORT: { std::int16_t v; std::memcpy(&v, p, 2); return acc.normalized ? std::max(v / 32767.0f, -1.0f) : v; }
    default: return 0.0f;
  }
}

bool accessorValid(const tinygltf::Model& g, int idx) {
  if (idx < 0 || idx >= static_cast<int>(g.accessors.size())) return false;
  const auto& acc = g.accessors[idx];
  if (acc.bufferView < 0 || acc.bufferView >= static_cast<int>(g.bufferViews.size())) return false;
  const auto& view = g.bufferViews[acc.bufferView];
  if (view.buffer < 0 || view.buffer >= static_cast<int>(g.buffers.size())) return false;
  const size_t comp = tinygltf::GetComponentSizeInBytes(acc.componentType) *
                      static_cast<size_t>(tinygltf::GetNumComponentsInType(acc.type));
  const size_t stride = view.byteStride ? view.byteStride : comp;
  const size_t end = view.byteOffset + acc.byteOffset + (acc.count ? (acc.count - 1) * stride + comp : 0);
  return end <= g.buffers[view.buffer].data.size();
}

Eigen::Matrix4d nodeMatrix(const tinygltf::Node& n) {
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  if (n.matrix.size() == 16) {
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) M(r, c) = n.matrix[c * 4 + r];  // column-major
    return M;
  }
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity(), R = T, S = T;
  if (n.translation.size() == 3) T.block<3, 1>(0, 3) = Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]);
  if (n.rotation.size() == 4)
    R.topLeftCorner<3, 3>() = Eigen::Quaterniond(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]).toRotationMatrix();
  if (n.scale.size() == 3) S.diagonal().head<3>() = Eigen::Vector3d(n.scale[0], n.scale[1], n.scale[2]);
  return T * R * S;
}

}  // namespace

Result<Model> loadGltf(const std::string& path, const LoadOptions& opts, FileMetadata& meta) {
  tinygltf::TinyGLTF loader;
  tinygltf::Model g;
  std::string err, warn;
  std::string ext = path.size() >= 4 ? path.substr(path.size() - 4) : std::string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char ch) { return std::tolower(ch); });
  const bool binary = ext == ".glb";  // loadModel() dispatches here on the extension in any case
  const bool ok = binary ? loader.LoadBinaryFromFile(&g, &err, &warn, path) : loader.LoadASCIIFromFile(&g, &err, &warn, path);
  if (!ok) {
    std::string why = err.empty() ? "corrupt glTF" : err;
    why.erase(std::remove(why.begin(), why.end(), '\n'), why.end());
    return makeError(path, "cannot read glTF: " + why);
  }
  if (!meta.unit) meta.unit = Unit::Metre;  // glTF 2.0 specifies metres

  Model m;
  Mesh& mesh = m.mesh;
  for (size_t ti = 0; ti < g.textures.size(); ++ti) {
    Texture t;
    const int src = g.textures[ti].source;
    if (opts.load_textures && src >= 0 && src < static_cast<int>(g.images.size())) {
      const tinygltf::Image& img = g.images[src];
      if (img.image.empty() || img.width <= 0 || img.component < 3)
        return makeError(path, "texture image " + std::to_string(src) + " cannot be decoded");
      t.width = img.width;
      t.height = img.height;
      t.source = img.uri.empty() ? path + " <embedded " + std::to_string(src) + ">" : img.uri;
      t.rgba.resize(static_cast<size_t>(img.width) * img.height * 4);
      for (size_t p = 0; p < static_cast<size_t>(img.width) * img.height; ++p)
        for (int c = 0; c < 4; ++c)
          t.rgba[p * 4 + c] = c < img.component ? img.image[p * img.component + c] : 255;
    }
    mesh.textures.push_back(std::move(t));
  }
  for (const auto& gm : g.materials) {
    Material mat;
    mat.name = gm.name;
    const auto& pbr = gm.pbrMetallicRoughness;
    if (pbr.baseColorFactor.size() == 4) {
      mat.diffuse = Eigen::Vector3f(pbr.baseColorFactor[0], pbr.baseColorFactor[1], pbr.baseColorFactor[2]);
      mat.opacity = static_cast<float>(pbr.baseColorFactor[3]);
    }
    if (gm.alphaMode == "OPAQUE") mat.opacity = 1.0f;
    // Rough PBR -> Phong: shinier and more specular as roughness falls.
    const float rough = static_cast<float>(pbr.roughnessFactor);
    mat.shininess = 2.0f + 126.0f * (1.0f - rough) * (1.0f - rough);
    mat.specular = Eigen::Vector3f::Constant(0.04f + 0.5f * (1.0f - rough));
    const int ti = pbr.baseColorTexture.index;
    if (ti >= 0 && ti < static_cast<int>(mesh.textures.size()) && !mesh.textures[ti].rgba.empty()) mat.texture = ti;
    mesh.materials.push_back(mat);
  }
  const int default_material = static_cast<int>(mesh.materials.size());
  bool need_default = false;

  std::function<Result<bool>(int, const Eigen::Matrix4d&, int)> visit;
  visit = [&](int node_idx, const Eigen::Matrix4d& parent, int depth) -> Result<bool> {
    if (node_idx < 0 || node_idx >= static_cast<int>(g.nodes.size()) || depth > 64)
      return makeError(path, "invalid node hierarchy");
    const tinygltf::Node& node = g.nodes[node_idx];
    const Eigen::Matrix4d M = parent * nodeMatrix(node);
    const Eigen::Matrix3d N = M.topLeftCorner<3, 3>().inverse().transpose();
    if (node.mesh >= 0 && node.mesh < static_cast<int>(g.meshes.size())) {
      for (const auto& prim : g.meshes[node.mesh].primitives) {
        if (prim.mode != TINYGLTF_MODE_TRIANGLES && prim.mode != -1) continue;  // lines, points, strips skipped
        auto pos_it = prim.attributes.find("POSITION");
        if (pos_it == prim.attributes.end() || !accessorValid(g, pos_it->second))
          return makeError(path, "primitive without valid POSITION data");
        const auto& pos = g.accessors[pos_it->second];
        auto attr = [&](const char* name) -> const tinygltf::Accessor* {
          auto it = prim.attributes.find(name);
          if (it == prim.attributes.end() || !accessorValid(g, it->second)) return nullptr;
          const auto* a = &g.accessors[it->second];
          return a->count == pos.count ? a : nullptr;
        };
        const auto* nrm = attr("NORMAL");
        const auto* uv = attr("TEXCOORD_0");
        const auto* col = attr("COLOR_0");
        const auto base = static_cast<std::uint32_t>(mesh.positions.size());
        for (size_t v = 0; v < pos.count; ++v) {
          const Eigen::Vector4d p(readComponent(g, pos, v, 0), readComponent(g, pos, v, 1), readComponent(g, pos, v, 2), 1.0);
          mesh.positions.push_back((M * p).head<3>().cast<float>());
          if (nrm) {
            Eigen::Vector3d n(readComponent(g, *nrm, v, 0), readComponent(g, *nrm, v, 1), readComponent(g, *nrm, v, 2));
            mesh.normals.push_back((N * n).normalized().cast<float>());
          }
          mesh.uvs.push_back(uv ? Eigen::Vector2f(readComponent(g, *uv, v, 0), readComponent(g, *uv, v, 1)) : Eigen::Vector2f::Zero());
          if (col) {
            const int nc = tinygltf::GetNumComponentsInType(col->type);
            mesh.colors.emplace_back(readComponent(g, *col, v, 0), readComponent(g, *col, v, 1), readComponent(g, *col, v, 2),
                                     nc == 4 ? readComponent(g, *col, v, 3) : 1.0f);
            m.vertex_colors = true;
          } else {
            mesh.colors.emplace_back(1, 1, 1, 1);
          }
        }
        if (!nrm) mesh.normals.resize(mesh.positions.size(), Eigen::Vector3f::Zero());
        SubMesh sm;
        sm.first_index = static_cast<std::uint32_t>(mesh.indices.size());
        if (prim.material >= 0 && prim.material < default_material) {
          sm.material = prim.material;
        } else {
          sm.material = default_material;
          need_default = true;
        }
        if (prim.indices >= 0) {
          if (!accessorValid(g, prim.indices)) return makeError(path, "invalid index accessor");
          const auto& ia = g.accessors[prim.indices];
          for (size_t k = 0; k < ia.count; ++k) {
            const std::uint32_t idx = readIndex(g, ia, k);
            // Checked here, before normals are computed from them (ASan found the read past the vertices).
            if (idx >= pos.count)
              return makeError(path, "index " + std::to_string(idx) + " beyond its primitive's " + std::to_string(pos.count) +
                                         " vertices");
            mesh.indices.push_back(base + idx);
          }
        } else {
          for (size_t k = 0; k < pos.count; ++k) mesh.indices.push_back(base + static_cast<std::uint32_t>(k));
        }
        mesh.indices.resize(sm.first_index + (mesh.indices.size() - sm.first_index) / 3 * 3);
        sm.index_count = static_cast<std::uint32_t>(mesh.indices.size()) - sm.first_index;
        if (sm.index_count) mesh.submeshes.push_back(sm);
      }
    }
    for (int child : node.children) {
      auto r = visit(child, M, depth + 1);
      if (!r) return r;
    }
    return true;
  };
  std::vector<int> roots;
  if (!g.scenes.empty()) {
    const int scene = g.defaultScene >= 0 ? g.defaultScene : 0;
    if (scene >= static_cast<int>(g.scenes.size()))
      return makeError(path, "default scene " + std::to_string(scene) + " does not exist");
    roots = g.scenes[scene].nodes;
  } else {
    // No scene: every node that is no other node's child is a root (children are reached through it).
    std::vector<char> is_child(g.nodes.size(), 0);
    for (const auto& n : g.nodes)
      for (int c : n.children)
        if (c >= 0 && c < static_cast<int>(g.nodes.size())) is_child[c] = 1;
    for (int i = 0; i < static_cast<int>(g.nodes.size()); ++i)
      if (!is_child[i]) roots.push_back(i);
  }
  for (int r : roots) {
    auto res = visit(r, Eigen::Matrix4d::Identity(), 0);
    if (!res) return Error{res.error()};
  }
  if (need_default) mesh.materials.push_back(Material{"default"});
  // Normals missing on some primitives: recompute all (cheap, consistent).
  bool any_zero = false;
  for (const auto& n : mesh.normals) any_zero |= n.isZero();
  if (any_zero) computeNormals(mesh);
  if (!m.vertex_colors) mesh.colors.clear();
  return m;
}

}  // namespace yk6d::model::detail
