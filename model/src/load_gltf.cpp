// glTF 2.0 (.gltf/.glb) through tinygltf. glTF is metres and y-up by specification; nodes are flattened.
#include <tiny_gltf.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <functional>
#include <optional>
#include <type_traits>
#include <vector>

#include "loaders.hpp"

namespace yk6d::model::detail {

namespace {

// One element component of type `type` at p, as float (normalised integers mapped as the spec says).
float decodeComponent(const unsigned char* p, int type, bool normalized) {
  switch (type) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT: { float v; std::memcpy(&v, p, 4); return v; }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return normalized ? *p / 255.0f : *p;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      std::uint16_t v; std::memcpy(&v, p, 2); return normalized ? v / 65535.0f : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: { std::uint32_t v; std::memcpy(&v, p, 4); return static_cast<float>(v); }
    case TINYGLTF_COMPONENT_TYPE_BYTE: { std::int8_t v; std::memcpy(&v, p, 1); return normalized ? std::max(v / 127.0f, -1.0f) : v; }
    case TINYGLTF_COMPONENT_TYPE_SHORT: { std::int16_t v; std::memcpy(&v, p, 2); return normalized ? std::max(v / 32767.0f, -1.0f) : v; }
    default: return 0.0f;
  }
}

// Index-typed value at p (a float would lose indices above 2^24).
std::uint32_t decodeIndex(const unsigned char* p, int type) {
  switch (type) {
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return *p;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: { std::uint16_t v; std::memcpy(&v, p, 2); return v; }
    default: { std::uint32_t v; std::memcpy(&v, p, 4); return v; }
  }
}

// Start of `count` elements of `elem` bytes with stride `stride` at (view, offset), or nullptr if they do not fit
// in the view and its buffer. Overflow-safe: counts and offsets come from the file.
const unsigned char* viewSpan(const tinygltf::Model& g, int view_idx, long long offset, size_t count, size_t elem, size_t stride) {
  if (view_idx < 0 || view_idx >= static_cast<int>(g.bufferViews.size()) || offset < 0 || elem == 0 || stride < elem) return nullptr;
  const auto& view = g.bufferViews[view_idx];
  if (view.buffer < 0 || view.buffer >= static_cast<int>(g.buffers.size())) return nullptr;
  const size_t buf_size = g.buffers[view.buffer].data.size();
  if (view.byteOffset > buf_size) return nullptr;
  const size_t avail = std::min(view.byteLength ? view.byteLength : buf_size - view.byteOffset, buf_size - view.byteOffset);
  const auto off = static_cast<size_t>(offset);
  if (count && (off > avail || elem > avail - off || count - 1 > (avail - off - elem) / stride)) return nullptr;
  return g.buffers[view.buffer].data.data() + view.byteOffset + off;
}

bool isIndexType(int type) {
  return type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE || type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT ||
         type == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
}

// Elements of an accessor without a buffer view (zeros, then sparse values) at most: 2^26 (768 MB of VEC3 floats).
constexpr size_t kMaxViewlessCount = size_t{1} << 26;

// Accessor `idx` as count x components floats, or as count indices: its buffer view (zeros when it has none, as
// the spec says) with its sparse substitutions applied (morph-target and CAD exporters write those). nullopt
// when it is missing or reaches past its buffer.
template <typename T>
std::optional<std::vector<T>> readAccessor(const tinygltf::Model& g, int idx) {
  if (idx < 0 || idx >= static_cast<int>(g.accessors.size())) return std::nullopt;
  const auto& acc = g.accessors[idx];
  const int comp_size = tinygltf::GetComponentSizeInBytes(acc.componentType);
  const int n_comp = tinygltf::GetNumComponentsInType(acc.type);
  if (comp_size <= 0 || n_comp <= 0) return std::nullopt;
  if constexpr (!std::is_same_v<T, float>)
    if (!isIndexType(acc.componentType)) return std::nullopt;  // indices are unsigned (glTF 2.0, 3.7.2.1)
  const size_t elem = static_cast<size_t>(comp_size) * n_comp;
  auto decode = [&](const unsigned char* p, T* out) {
    for (int c = 0; c < n_comp; ++c) {
      if constexpr (std::is_same_v<T, float>)
        out[c] = decodeComponent(p + c * comp_size, acc.componentType, acc.normalized);
      else
        out[c] = decodeIndex(p + c * comp_size, acc.componentType);
    }
  };
  // Checked before anything is allocated: the count is the file's word.
  const unsigned char* base = nullptr;
  size_t stride = elem;
  if (acc.bufferView >= 0) {
    if (acc.bufferView >= static_cast<int>(g.bufferViews.size())) return std::nullopt;
    if (g.bufferViews[acc.bufferView].byteStride) stride = g.bufferViews[acc.bufferView].byteStride;
    base = viewSpan(g, acc.bufferView, static_cast<long long>(acc.byteOffset), acc.count, elem, stride);
    if (!base) return std::nullopt;
  } else if (acc.count > kMaxViewlessCount) {
    return std::nullopt;
  }
  std::vector<T> out(acc.count * n_comp, T(0));
  if (base)
    for (size_t i = 0; i < acc.count; ++i) decode(base + i * stride, &out[i * n_comp]);
  if (acc.sparse.isSparse && acc.sparse.count > 0) {
    const auto n = static_cast<size_t>(acc.sparse.count);
    if (!isIndexType(acc.sparse.indices.componentType) || n > acc.count) return std::nullopt;
    const int isize = tinygltf::GetComponentSizeInBytes(acc.sparse.indices.componentType);
    const unsigned char* ip = viewSpan(g, acc.sparse.indices.bufferView, acc.sparse.indices.byteOffset, n, isize, isize);
    const unsigned char* vp = viewSpan(g, acc.sparse.values.bufferView, acc.sparse.values.byteOffset, n, elem, elem);
    if (!ip || !vp) return std::nullopt;
    for (size_t k = 0; k < n; ++k) {
      const std::uint32_t at = decodeIndex(ip + k * isize, acc.sparse.indices.componentType);
      if (at >= acc.count) return std::nullopt;
      decode(vp + k * elem, &out[at * n_comp]);
    }
  }
  return out;
}

// tinygltf's image callback: decodes with OpenCV, as every other texture (8 or 16 bits, grey, RGB(A); RGBA8 out).
// An image that does not decode is left empty rather than failing the load, so that loadGltf can say which
// extension or texture it is.
bool decodeImage(tinygltf::Image* image, const int /*image_idx*/, std::string* /*err*/, std::string* /*warn*/, int /*req_width*/,
                 int /*req_height*/, const unsigned char* bytes, int size, void* /*user*/) {
  auto t = decodeTexture(bytes, static_cast<size_t>(std::max(size, 0)), "glTF image");
  if (!t) return true;
  image->width = t->width;
  image->height = t->height;
  image->component = 4;
  image->bits = 8;
  image->pixel_type = TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
  image->image = std::move(t->rgba);
  return true;
}

// Extensions without which a file's geometry or textures cannot be read; tinygltf (and we) decode none of them.
const char* const kUndecodedExtensions[] = {"KHR_draco_mesh_compression", "EXT_meshopt_compression",
                                            "KHR_texture_basisu", "EXT_texture_webp"};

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

// The textures, decoded (or left empty without opts.load_textures), in glTF's order.
Result<bool> readTextures(const tinygltf::Model& g, const std::string& path, const LoadOptions& opts, Mesh& mesh) {
  for (size_t ti = 0; ti < g.textures.size(); ++ti) {
    Texture t;
    const int src = g.textures[ti].source;
    if (opts.load_textures && src >= 0 && src < static_cast<int>(g.images.size())) {
      const tinygltf::Image& img = g.images[src];
      const size_t px = img.width > 0 && img.height > 0 ? static_cast<size_t>(img.width) * img.height : 0;
      if (!px || img.component != 4 || img.bits != 8 || img.image.size() != px * 4)  // decodeImage's RGBA8, or empty
        return makeError(path, "texture image " + std::to_string(src) + " cannot be decoded" +
                                   (img.mimeType.empty() ? std::string() : " (" + img.mimeType + ")"));
      t.width = img.width;
      t.height = img.height;
      t.source = img.uri.empty() || img.uri.rfind("data:", 0) == 0 ? path + " <embedded " + std::to_string(src) + ">" : img.uri;
      t.rgba = img.image;
    }
    mesh.textures.push_back(std::move(t));
  }
  return true;
}

// The materials as Phong ones; per material, the TEXCOORD_n its colour texture reads (uv_sets) and the
// KHR_texture_transform applied to it (uv_maps, identity without one).
void readMaterials(const tinygltf::Model& g, Mesh& mesh, std::vector<int>& uv_sets, std::vector<Eigen::Matrix3f>& uv_maps) {
  for (const auto& gm : g.materials) {
    Material mat;
    mat.name = gm.name;
    const auto& pbr = gm.pbrMetallicRoughness;
    std::vector<double> colour = pbr.baseColorFactor;
    int ti = pbr.baseColorTexture.index, uv_set = pbr.baseColorTexture.texCoord;
    double rough = pbr.roughnessFactor;
    // The colour texture's KHR_texture_transform, if any (tinygltf keeps textureInfo extensions as JSON values).
    auto tt = pbr.baseColorTexture.extensions.find("KHR_texture_transform");
    const tinygltf::Value* transform = tt != pbr.baseColorTexture.extensions.end() ? &tt->second : nullptr;
    // Older exporters (Sketchfab, Blender < 2.8 add-ons) write the specular-glossiness model instead.
    auto sg = gm.extensions.find("KHR_materials_pbrSpecularGlossiness");
    if (sg != gm.extensions.end() && sg->second.IsObject()) {
      const tinygltf::Value& v = sg->second;
      if (v.Has("diffuseFactor") && v.Get("diffuseFactor").IsArray() && v.Get("diffuseFactor").ArrayLen() == 4) {
        colour.assign(4, 1.0);
        for (int c = 0; c < 4; ++c) colour[c] = v.Get("diffuseFactor").Get(c).GetNumberAsDouble();
      }
      if (v.Has("diffuseTexture") && v.Get("diffuseTexture").Has("index")) {
        ti = v.Get("diffuseTexture").Get("index").GetNumberAsInt();
        uv_set = v.Get("diffuseTexture").Has("texCoord") ? v.Get("diffuseTexture").Get("texCoord").GetNumberAsInt() : 0;
        const tinygltf::Value& info = v.Get("diffuseTexture");
        transform = info.Has("extensions") && info.Get("extensions").Has("KHR_texture_transform")
                        ? &info.Get("extensions").Get("KHR_texture_transform") : nullptr;
      }
      // The extension's defaults: glossiness 1, i.e. roughness 0.
      rough = 1.0 - (v.Has("glossinessFactor") ? v.Get("glossinessFactor").GetNumberAsDouble() : 1.0);
    }
    if (colour.size() == 4) {
      mat.diffuse = Eigen::Vector3f(colour[0], colour[1], colour[2]);
      mat.opacity = static_cast<float>(colour[3]);
    }
    if (gm.alphaMode == "OPAQUE") mat.opacity = 1.0f;
    // Rough PBR -> Phong: shinier and more specular as roughness falls.
    const float r = static_cast<float>(std::clamp(rough, 0.0, 1.0));
    mat.shininess = 2.0f + 126.0f * (1.0f - r) * (1.0f - r);
    mat.specular = Eigen::Vector3f::Constant(0.04f + 0.5f * (1.0f - r));
    if (ti >= 0 && ti < static_cast<int>(mesh.textures.size()) && !mesh.textures[ti].rgba.empty()) mat.texture = ti;
    // KHR_texture_transform on the colour texture: uv' = T(offset) R(rotation) S(scale) uv. R = [[c, s], [-s, c]]:
    // counter-clockwise in glTF's v-down UV space, as the sample model and the viewers have it (the spec's GLSL
    // listing has the transpose, KhronosGroup/glTF#1563).
    Eigen::Matrix3f uv_map = Eigen::Matrix3f::Identity();
    if (transform && transform->IsObject()) {
      const tinygltf::Value& v = *transform;
      auto vec2 = [&](const char* key, float dflt) {
        Eigen::Vector2f out(dflt, dflt);
        if (v.Has(key) && v.Get(key).IsArray() && v.Get(key).ArrayLen() == 2)
          out = Eigen::Vector2f(v.Get(key).Get(0).GetNumberAsDouble(), v.Get(key).Get(1).GetNumberAsDouble());
        return out;
      };
      const Eigen::Vector2f offset = vec2("offset", 0.0f), scale = vec2("scale", 1.0f);
      const float rot = v.Has("rotation") ? static_cast<float>(v.Get("rotation").GetNumberAsDouble()) : 0.0f;
      Eigen::Matrix3f T = Eigen::Matrix3f::Identity(), R = T, S = T;
      T.block<2, 1>(0, 2) = offset;
      R.topLeftCorner<2, 2>() << std::cos(rot), std::sin(rot), -std::sin(rot), std::cos(rot);
      S.diagonal().head<2>() = scale;
      uv_map = T * R * S;
      if (v.Has("texCoord")) uv_set = v.Get("texCoord").GetNumberAsInt();
    }
    mesh.materials.push_back(mat);
    uv_sets.push_back(std::max(uv_set, 0));
    uv_maps.push_back(uv_map);
  }
}

// One primitive of a node whose world matrix is M (normals by N), appended to m's mesh; points and lines are
// skipped. need_default is set when it has no material of its own.
Result<bool> appendPrimitive(const tinygltf::Model& g, const tinygltf::Primitive& prim, const Eigen::Matrix4d& M, const Eigen::Matrix3d& N,
                             const std::vector<int>& uv_sets, const std::vector<Eigen::Matrix3f>& uv_maps, int default_material,
                             const std::string& path, Model& m, bool& need_default) {
  Mesh& mesh = m.mesh;
  const int mode = prim.mode == -1 ? TINYGLTF_MODE_TRIANGLES : prim.mode;
  if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP && mode != TINYGLTF_MODE_TRIANGLE_FAN)
    return true;  // points and lines have no surface
  auto pos_it = prim.attributes.find("POSITION");
  if (pos_it == prim.attributes.end()) return makeError(path, "primitive without POSITION data");
  const size_t pos_count = pos_it->second >= 0 && pos_it->second < static_cast<int>(g.accessors.size())
                               ? g.accessors[pos_it->second].count : 0;
  // Attributes with as many elements as POSITION, each as floats; UVs from the set the material names.
  auto attr = [&](const std::string& name, int min_comp, int max_comp) -> std::optional<std::vector<float>> {
    auto it = prim.attributes.find(name);
    if (it == prim.attributes.end()) return std::nullopt;
    auto v = readAccessor<float>(g, it->second);
    if (!v) return std::nullopt;
    const int nc = tinygltf::GetNumComponentsInType(g.accessors[it->second].type);
    if (nc < min_comp || nc > max_comp || v->size() != pos_count * static_cast<size_t>(nc)) return std::nullopt;
    return v;
  };
  const auto pos = attr("POSITION", 3, 3);
  if (!pos)
    return makeError(path, "primitive without valid POSITION data (an accessor missing or past its buffer's end)");
  const auto nrm = attr("NORMAL", 3, 3);
  const bool has_material = prim.material >= 0 && prim.material < default_material;
  const int uv_set = has_material ? uv_sets[prim.material] : 0;
  const auto uv = attr("TEXCOORD_" + std::to_string(uv_set), 2, 2);
  const Eigen::Matrix3f uv_map = has_material ? uv_maps[prim.material] : Eigen::Matrix3f::Identity();
  const auto col = attr("COLOR_0", 3, 4);
  const int col_nc = col ? static_cast<int>(col->size() / std::max<size_t>(pos_count, 1)) : 0;
  const auto base = static_cast<std::uint32_t>(mesh.positions.size());
  for (size_t v = 0; v < pos_count; ++v) {
    const float* p = &(*pos)[v * 3];
    mesh.positions.push_back((M * Eigen::Vector4d(p[0], p[1], p[2], 1.0)).head<3>().cast<float>());
    if (nrm) {
      const float* n = &(*nrm)[v * 3];
      mesh.normals.push_back((N * Eigen::Vector3d(n[0], n[1], n[2])).normalized().cast<float>());
    }
    mesh.uvs.push_back(uv ? (uv_map * Eigen::Vector3f((*uv)[v * 2], (*uv)[v * 2 + 1], 1.0f)).head<2>().eval()
                          : Eigen::Vector2f::Zero());
    if (col) {
      const float* c = &(*col)[v * col_nc];
      mesh.colors.emplace_back(c[0], c[1], c[2], col_nc == 4 ? c[3] : 1.0f);
      m.vertex_colors = true;
    } else {
      mesh.colors.emplace_back(1, 1, 1, 1);
    }
  }
  if (!nrm) mesh.normals.resize(mesh.positions.size(), Eigen::Vector3f::Zero());
  SubMesh sm;
  sm.first_index = static_cast<std::uint32_t>(mesh.indices.size());
  if (has_material) {
    sm.material = prim.material;
  } else {
    sm.material = default_material;
    need_default = true;
  }
  std::vector<std::uint32_t> order;  // the vertices in drawing order
  if (prim.indices >= 0) {
    auto idx = readAccessor<std::uint32_t>(g, prim.indices);
    if (!idx) return makeError(path, "invalid index accessor");
    for (const std::uint32_t i : *idx)
      // Checked here, before normals are computed from them (ASan found the read past the vertices).
      if (i >= pos_count)
        return makeError(path, "index " + std::to_string(i) + " beyond its primitive's " + std::to_string(pos_count) +
                                   " vertices");
    order = std::move(*idx);
  } else {
    order.resize(pos_count);
    for (size_t k = 0; k < pos_count; ++k) order[k] = static_cast<std::uint32_t>(k);
  }
  if (mode == TINYGLTF_MODE_TRIANGLES) {
    for (const std::uint32_t i : order) mesh.indices.push_back(base + i);
  } else {
    // glTF 2.0, 3.7.2.1: strip triangle i is (v_i, v_i+(1+i%2), v_i+(2-i%2)); fan triangle i is (v_0, v_i+1, v_i+2).
    for (size_t i = 0; i + 2 < order.size(); ++i) {
      const bool fan = mode == TINYGLTF_MODE_TRIANGLE_FAN;
      const std::uint32_t tri[3] = {fan ? order[0] : order[i], order[fan ? i + 1 : i + 1 + i % 2],
                                    order[fan ? i + 2 : i + 2 - i % 2]};
      for (const std::uint32_t v : tri) mesh.indices.push_back(base + v);
    }
  }
  mesh.indices.resize(sm.first_index + (mesh.indices.size() - sm.first_index) / 3 * 3);
  sm.index_count = static_cast<std::uint32_t>(mesh.indices.size()) - sm.first_index;
  if (sm.index_count) mesh.submeshes.push_back(sm);
  return true;
}

// The nodes to start from: the default scene's, or without scenes every node that is no other node's child.
Result<std::vector<int>> sceneRoots(const tinygltf::Model& g, const std::string& path) {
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
  return roots;
}

}  // namespace

Result<Model> loadGltf(const std::string& path, const LoadOptions& opts, FileMetadata& meta) {
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(&decodeImage, nullptr);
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

  for (const auto& e : g.extensionsRequired)
    for (const char* undecoded : kUndecodedExtensions)
      if (e == undecoded)
        return makeError(path, "needs glTF extension " + e + ", which yk6d cannot decode (re-export it without compression, "
                               "with PNG or JPEG textures)");

  Model m;
  Mesh& mesh = m.mesh;
  if (auto r = readTextures(g, path, opts, mesh); !r) return Error{r.error()};
  std::vector<int> uv_sets;              // per material: the TEXCOORD_n its colour texture reads
  std::vector<Eigen::Matrix3f> uv_maps;  // and the KHR_texture_transform applied to it
  readMaterials(g, mesh, uv_sets, uv_maps);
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
        if (auto r = appendPrimitive(g, prim, M, N, uv_sets, uv_maps, default_material, path, m, need_default); !r) return r;
      }
    }
    for (int child : node.children) {
      auto r = visit(child, M, depth + 1);
      if (!r) return r;
    }
    return true;
  };
  auto roots = sceneRoots(g, path);
  if (!roots) return Error{roots.error()};
  for (int r : roots.value()) {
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
