// Internal: per-format loaders fill a Model's mesh in the file's own units and frame; model.cpp finalises.
#pragma once

#include <optional>
#include <string>

#include "yk6d/core/result.hpp"
#include "yk6d/model/model.hpp"

namespace yk6d::model::detail {

// What we know about a file from metadata stored beside it (models.json of an asset pack, or a BOP
// models_info.json) or from its format.
struct FileMetadata {
  std::string name;
  std::optional<Unit> unit;
  geometry::Symmetries symmetries;  // in the file's frame and unit, unless symmetries_in_box_frame
  bool symmetries_in_box_frame = false;  // already about the re-centred origin, in metres
  geometry::Symmetries symmetry_hint;    // asset packs only: always in the re-centred frame
};

FileMetadata metadataBeside(const std::string& path);
// Loads PATH with META as its metadata (loadModel passes metadataBeside(PATH); a registry, its own entry's).
Result<Model> loadWith(const std::string& path, const LoadOptions& opts, FileMetadata meta);

// `ext`: the file's extension, lower-cased, with its dot (".obj").
Result<Model> loadAssimp(const std::string& path, const std::string& ext, const LoadOptions& opts);
Result<Model> loadGltf(const std::string& path, const LoadOptions& opts, FileMetadata& meta);

// Decodes an image file (or memory) into RGBA8 with OpenCV.
Result<Texture> loadTextureFile(const std::string& path);
Result<Texture> decodeTexture(const unsigned char* data, size_t size, const std::string& what);

void computeNormals(Mesh& mesh);
Result<Model> finalise(Model m, const LoadOptions& opts, const FileMetadata& meta);

}  // namespace yk6d::model::detail
