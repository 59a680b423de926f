// Asset registry: a folder with models/models.json (the bundled pack in assets/, or one made by
// scripts/fetch-assets). Lets configs and the CLI name objects by name and carries their unit and symmetry.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "yk6d/core/result.hpp"
#include "yk6d/geometry/symmetry.hpp"
#include "yk6d/model/model.hpp"

namespace yk6d::model {

struct AssetEntry {
  std::string name;
  std::string path;  // absolute path of the mesh
  std::optional<Unit> unit;
  // models.json "textured": false says the package lacks the texture files its MTL names (docs/assets.md): the
  // mesh loads in its materials' colours, as a target too, not with a "texture file not found" error.
  bool textured = true;
  std::string symmetry_type;  // "none" | "continuous" | "discrete"
  std::string symmetry_axis;  // "X" | "Y" | "Z" (model frame) when continuous; discrete: one or more of them ("Z", "XYZ")
  std::vector<int> symmetry_orders;  // discrete, one per letter of symmetry_axis: turns of 360 / order degrees about
                                     // it; the group they generate (models.json: one integer for all, or a list)
  // Near-symmetry (models.json "symmetry_hint": {"type": "continuous"|"discrete", "axis": "X|Y|Z", "order": N}):
  // the object almost looks the same under these turns. Training may use it (sym_hints); scoring never does.
  std::string hint_type, hint_axis;
  int hint_order = 0;
};

class AssetRegistry {
 public:
  // Reads ROOT/models/models.json. Paths in it are relative to ROOT (or to the json's folder).
  static Result<AssetRegistry> open(const std::string& root);
  // Default root: $YK6D_ASSETS, else the source tree's assets/ (compiled in), else <exe>/../share/yk6d/assets.
  static std::string defaultRoot();

  const std::vector<AssetEntry>& entries() const { return entries_; }
  const AssetEntry* find(const std::string& name) const;
  // Entry whose mesh is this file (canonical path match), if any.
  const AssetEntry* findByPath(const std::string& path) const;
  const std::string& root() const { return root_; }

 private:
  std::string root_;
  std::vector<AssetEntry> entries_;
};

// Symmetries declared by an asset entry, in the re-centred model frame.
geometry::Symmetries symmetriesOf(const AssetEntry& e);
// Its near-symmetries (symmetry_hint), same frame: turns by 360/order degrees about the axis, or continuous.
geometry::Symmetries symmetryHintOf(const AssetEntry& e);

// Loads an entry's mesh with the entry's own name, unit, symmetries and hint, whatever models.json lies beside
// the mesh: a registry that points at meshes elsewhere declares them itself.
Result<Model> loadEntry(const AssetEntry& entry, const LoadOptions& opts = {});

// Resolves NAME_OR_PATH: an existing file is loaded directly (metadata looked up beside it); otherwise a
// name in the default registry.
Result<Model> loadModelByNameOrPath(const std::string& name_or_path, const LoadOptions& opts = {});

}  // namespace yk6d::model
