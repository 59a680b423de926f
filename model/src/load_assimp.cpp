// OBJ/MTL, PLY, STL, FBX, DAE, ... through assimp.
#include <assimp/Importer.hpp>
#include <assimp/material.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "loaders.hpp"

namespace yk6d::model::detail {

namespace fs = std::filesystem;

namespace {

Result<Texture> textureFromMat(cv::Mat img, const std::string& what) {
  if (img.empty()) return makeError(what, "texture image cannot be decoded");
  if (img.depth() != CV_8U) img.convertTo(img, CV_8U, img.depth() == CV_16U ? 1.0 / 257.0 : 255.0);
  cv::Mat rgba;
  switch (img.channels()) {
    case 1: cv::cvtColor(img, rgba, cv::COLOR_GRAY2RGBA); break;
    case 3: cv::cvtColor(img, rgba, cv::COLOR_BGR2RGBA); break;
    case 4: cv::cvtColor(img, rgba, cv::COLOR_BGRA2RGBA); break;
    default: return makeError(what, "texture has an unsupported channel count");
  }
  Texture t;
  t.width = rgba.cols;
  t.height = rgba.rows;
  t.rgba.assign(rgba.data, rgba.data + rgba.total() * 4);
  t.source = what;
  return t;
}

}  // namespace

Result<Texture> decodeTexture(const unsigned char* data, size_t size, const std::string& what) {
  const cv::Mat buf(1, static_cast<int>(size), CV_8U, const_cast<unsigned char*>(data));
  return textureFromMat(cv::imdecode(buf, cv::IMREAD_UNCHANGED), what);
}

Result<Texture> loadTextureFile(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return makeError(path, "texture file not found");
  return textureFromMat(cv::imread(path, cv::IMREAD_UNCHANGED), path);
}

namespace {

Eigen::Vector3f colorOr(const aiMaterial* mat, const char* key, unsigned type, unsigned idx, Eigen::Vector3f def) {
  aiColor3D c;
  if (mat->Get(key, type, idx, c) == AI_SUCCESS) return {c.r, c.g, c.b};
  return def;
}

// Splits text into lines as assimp's OBJ and MTL readers do: at '\n', '\r', '\f' and NUL.
std::vector<std::string> assimpLines(const std::string& text) {
  std::vector<std::string> lines(1);
  for (const char ch : text) {
    if (ch == '\n' || ch == '\r' || ch == '\f' || ch == '\0') lines.emplace_back();
    else lines.back().push_back(ch);
  }
  return lines;
}

std::string trimmed(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t\v");
  if (b == std::string::npos) return {};
  return s.substr(b, s.find_last_not_of(" \t\v") - b + 1);
}

bool readText(const fs::path& p, std::string& out) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return false;
  out.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return true;
}

// assimp 5.2 (Debian 12) dereferences a null material for any MTL statement before the first newmtl
// (oss-fuzz 24688, 52900; found here by fuzz_obj_model). Such a file is refused, naming its line, before assimp
// reads it. The MTLs checked are those assimp opens: each mtllib (relative to the OBJ), else NAME.mtl beside it.
Result<bool> checkMaterialLibraries(const fs::path& obj_path) {
  std::string obj;
  if (!readText(obj_path, obj)) return true;  // assimp reports it
  std::vector<fs::path> libs;
  for (const std::string& raw : assimpLines(obj)) {
    const std::string line = trimmed(raw);
    if (line.rfind("mtllib", 0) != 0 || line.size() < 7 || (line[6] != ' ' && line[6] != '\t')) continue;
    const std::string name = trimmed(line.substr(6));
    if (name.empty()) continue;
    std::error_code ec;
    fs::path lib = obj_path.parent_path() / name;
    if (!fs::is_regular_file(lib, ec)) lib = fs::path(obj_path).replace_extension(".mtl");
    if (fs::is_regular_file(lib, ec)) libs.push_back(lib);
  }
  for (const fs::path& lib : libs) {
    std::string mtl;
    if (!readText(lib, mtl)) continue;
    if (mtl.rfind("\xEF\xBB\xBF", 0) == 0) mtl.erase(0, 3);  // a UTF-8 byte-order mark
    const std::vector<std::string> lines = assimpLines(mtl);
    for (size_t i = 0; i < lines.size(); ++i) {
      const std::string line = trimmed(lines[i]);
      if (line.empty() || line[0] == '#') continue;
      if (line.rfind("newmtl", 0) == 0) break;
      // Error keeps the message on one line; clipped keeps a binary file's "word" short.
      const std::string word = clipped(line.substr(0, line.find_first_of(" \t")), /*max=*/35);
      return makeError(lib.string(), "line " + std::to_string(i + 1) + ": '" + word +
                                         "' comes before any 'newmtl' (a material statement needs a material)");
    }
  }
  return true;
}

}  // namespace

Result<Model> loadAssimp(const std::string& path, const std::string& ext, const LoadOptions& opts) {
  if (ext == ".obj") {
    auto mtl_ok = checkMaterialLibraries(path);
    if (!mtl_ok) return makeError(mtl_ok.error());
  }
  Assimp::Importer importer;
  importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_LINE | aiPrimitiveType_POINT);
  importer.SetPropertyFloat(AI_CONFIG_PP_GSN_MAX_SMOOTHING_ANGLE, 60.0f);  // keep hard edges hard
  const unsigned flags = aiProcess_Triangulate | aiProcess_SortByPType | aiProcess_JoinIdenticalVertices |
                         aiProcess_PreTransformVertices | aiProcess_GenSmoothNormals;
  const aiScene* scene = importer.ReadFile(path, flags);
  if (!scene || (scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE)) {
    std::string why = importer.GetErrorString();
    if (why.empty()) why = "unsupported or corrupt model file";
    return makeError(path, "cannot read model: " + why);
  }
  Model m;
  Mesh& mesh = m.mesh;
  const fs::path dir = fs::path(path).parent_path();
  std::map<std::string, int> texture_index;

  for (unsigned mi = 0; mi < scene->mNumMaterials; ++mi) {
    const aiMaterial* am = scene->mMaterials[mi];
    Material mat;
    aiString name;
    if (am->Get(AI_MATKEY_NAME, name) == AI_SUCCESS) mat.name = name.C_Str();
    mat.diffuse = colorOr(am, AI_MATKEY_COLOR_DIFFUSE, mat.diffuse);
    mat.specular = colorOr(am, AI_MATKEY_COLOR_SPECULAR, mat.specular);
    float v = 0;
    if (am->Get(AI_MATKEY_SHININESS, v) == AI_SUCCESS && v > 0) mat.shininess = v;
    if (am->Get(AI_MATKEY_OPACITY, v) == AI_SUCCESS) mat.opacity = std::clamp(v, 0.0f, 1.0f);
    aiString tex_path;
    const bool has_tex = am->GetTexture(aiTextureType_DIFFUSE, 0, &tex_path) == AI_SUCCESS ||
                         am->GetTexture(aiTextureType_BASE_COLOR, 0, &tex_path) == AI_SUCCESS;
    if (has_tex && opts.load_textures) {
      const std::string key = tex_path.C_Str();
      auto it = texture_index.find(key);
      if (it != texture_index.end()) {
        mat.texture = it->second;
      } else {
        Result<Texture> tex = Texture{};
        if (const aiTexture* emb = scene->GetEmbeddedTexture(key.c_str())) {
          if (emb->mHeight == 0) {  // compressed (PNG/JPEG) bytes
            tex = decodeTexture(reinterpret_cast<const unsigned char*>(emb->pcData), emb->mWidth,
                                path + " <embedded " + key + ">");
          } else {  // raw BGRA8 texels
            Texture t;
            t.width = static_cast<int>(emb->mWidth);
            t.height = static_cast<int>(emb->mHeight);
            t.source = path + " <embedded " + key + ">";
            for (unsigned i = 0; i < emb->mWidth * emb->mHeight; ++i) {
              const aiTexel& x = emb->pcData[i];
              t.rgba.insert(t.rgba.end(), {x.r, x.g, x.b, x.a});
            }
            tex = t;
          }
        } else {
          std::string rel = key;
          std::replace(rel.begin(), rel.end(), '\\', '/');
          // Exporters leave trailing blanks after map_Kd's file name ("Plain001.jpg  "), which assimp keeps.
          std::error_code ec;
          if (!fs::exists(dir / rel, ec)) {
            const auto last = rel.find_last_not_of(" \t\r");
            if (last != std::string::npos) rel.erase(last + 1);
          }
          const fs::path file = dir / rel;
          if (opts.missing_textures_ok && !fs::exists(file, ec)) {
            // Packages ship MTLs naming textures they lack; a distractor only needs some plausible look.
            m.warnings.push_back(path + ": texture file not found, material '" + mat.name + "' drawn in its diffuse colour: " +
                                 file.string());
            mesh.materials.push_back(mat);
            continue;
          }
          tex = loadTextureFile(file.string());
        }
        if (!tex) return makeError(path, tex.error());
        mat.texture = static_cast<int>(mesh.textures.size());
        texture_index[key] = mat.texture;
        mesh.textures.push_back(std::move(tex).value());
      }
    }
    mesh.materials.push_back(mat);
  }

  for (unsigned i = 0; i < scene->mNumMeshes; ++i) {
    const aiMesh* am = scene->mMeshes[i];
    if (!(am->mPrimitiveTypes & aiPrimitiveType_TRIANGLE) || am->mNumFaces == 0) continue;
    const auto base = static_cast<std::uint32_t>(mesh.positions.size());
    const bool has_uv = am->HasTextureCoords(0);
    const bool has_color = am->HasVertexColors(0);
    if (has_color) m.vertex_colors = true;
    for (unsigned v = 0; v < am->mNumVertices; ++v) {
      const aiVector3D& p = am->mVertices[v];
      mesh.positions.emplace_back(p.x, p.y, p.z);
      mesh.normals.push_back(am->HasNormals()
                                 ? Eigen::Vector3f(am->mNormals[v].x, am->mNormals[v].y, am->mNormals[v].z)
                                 : Eigen::Vector3f(0, 0, 1));
      // Files put uv (0, 0) at the image's bottom-left; we keep images top row first.
      mesh.uvs.push_back(has_uv ? Eigen::Vector2f(am->mTextureCoords[0][v].x, 1.0f - am->mTextureCoords[0][v].y)
                                : Eigen::Vector2f::Zero());
      const aiColor4D c = has_color ? am->mColors[0][v] : aiColor4D(1, 1, 1, 1);
      mesh.colors.emplace_back(c.r, c.g, c.b, c.a);
    }
    SubMesh sm;
    sm.first_index = static_cast<std::uint32_t>(mesh.indices.size());
    sm.material = static_cast<int>(am->mMaterialIndex);
    for (unsigned f = 0; f < am->mNumFaces; ++f) {
      const aiFace& face = am->mFaces[f];
      if (face.mNumIndices != 3) continue;
      for (int k = 0; k < 3; ++k) mesh.indices.push_back(base + face.mIndices[k]);
    }
    sm.index_count = static_cast<std::uint32_t>(mesh.indices.size()) - sm.first_index;
    if (sm.index_count) mesh.submeshes.push_back(sm);
  }
  if (!m.vertex_colors) mesh.colors.clear();  // finalise() fills white and leaves vertex_colors false
  return m;
}

}  // namespace yk6d::model::detail
