// A loaded CAD model: mesh plus what pose work needs from it (unit, 3D box, diameter, symmetries).
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"
#include "yk6d/geometry/box.hpp"
#include "yk6d/geometry/symmetry.hpp"
#include "yk6d/model/mesh.hpp"

namespace yk6d::model {

enum class Unit { Millimetre, Centimetre, Metre };

std::optional<Unit> parseUnit(const std::string& s);  // "mm" | "cm" | "m"
const char* unitName(Unit u);
double metresPerUnit(Unit u);

struct Model {
  std::string name;     // asset name or file stem
  std::string path;     // source file
  Unit unit = Unit::Metre;
  bool unit_guessed = false;  // no declaration found; guessed from the extent
  Mesh mesh;            // metres, re-centred so the box centre is the origin
  Eigen::Vector3d recentre_offset = Eigen::Vector3d::Zero();  // box centre in the file's frame, metres (subtracted)
  geometry::Box3 box;   // model frame, metres
  double diameter = 0;  // max distance between two vertices, metres
  geometry::Symmetries symmetries;
  geometry::Symmetries symmetry_hint;   // near-symmetries from an asset pack (training only; never scored)
  std::size_t unique_vertices = 0;  // distinct positions
  bool textured = false;
  bool vertex_colors = false;
  std::vector<std::string> warnings;  // what loaded with a fallback (LoadOptions::missing_textures_ok), one line each

  // Distinct vertex positions in metres (model frame), for metrics and diameters.
  std::vector<Eigen::Vector3d> points() const;
};

struct LoadOptions {
  std::optional<Unit> unit;  // overrides any declaration; default: asset metadata, then the format's own
  bool recentre = true;      // move the origin to the 3D box centre (as BOP models are)
  bool load_textures = true;
  bool missing_textures_ok = false;  // OBJ/MTL and other assimp formats: true, a texture file that is not there
                                     // leaves its material untextured (its diffuse colour) with a warning; false,
                                     // an error (a target must look right). glTF images are always required.
  double diameter = 0;       // > 0: scaled uniformly (about the box centre) to this diameter, metres; 0 keeps the real size
};

// Loads OBJ/MTL, PLY, STL, FBX, ... (assimp) and glTF/GLB (tinygltf). Errors name the file and the problem.
Result<Model> loadModel(const std::string& path, const LoadOptions& opts = {});

// Exact diameter: max distance over all pairs of points (pruned, exact).
double exactDiameter(const std::vector<Eigen::Vector3d>& pts);

}  // namespace yk6d::model
