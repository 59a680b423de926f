#include "yk6d/model/assets.hpp"

#include "yk6d/geometry/so3.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <unistd.h>

#include "loaders.hpp"
#include "yk6d/core/json_file.hpp"

namespace yk6d::model {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {


std::string canonicalPath(const fs::path& p) {
  std::error_code ec;
  fs::path c = fs::weakly_canonical(p, ec);
  return ec ? p.lexically_normal().string() : c.string();
}

Result<std::vector<AssetEntry>> parseModelsJson(const fs::path& json_path) {
  auto j = readJsonFile(json_path);
  if (!j) return Error{j.error()};
  if (!j->is_array()) return makeError(json_path.string(), "expected a JSON list of model entries");
  const fs::path root = json_path.parent_path().parent_path();
  std::vector<AssetEntry> out;
  for (const auto& e : *j) {
    if (!e.is_object() || !e.contains("name") || !e.contains("path"))
      return makeError(json_path.string(), "entry without 'name' and 'path'");
    AssetEntry a;
    a.name = e["name"].get<std::string>();
    const std::string rel = e["path"].get<std::string>();
    fs::path p = root / rel;
    if (!fs::exists(p)) p = json_path.parent_path() / rel;
    a.path = canonicalPath(p);
    if (e.contains("native_unit") && e["native_unit"].is_string()) {
      a.unit = parseUnit(e["native_unit"].get<std::string>());
      if (!a.unit)
        return makeError(json_path.string(), "model '" + a.name + "' has unknown unit '" +
                                                 e["native_unit"].get<std::string>() + "' (use mm, cm or m)");
    }
    if (e.contains("textured") && e["textured"].is_boolean()) a.textured = e["textured"].get<bool>();
    if (e.contains("symmetry_type") && e["symmetry_type"].is_string()) a.symmetry_type = e["symmetry_type"];
    if (e.contains("symmetry_axis") && e["symmetry_axis"].is_string()) a.symmetry_axis = e["symmetry_axis"];
    if (a.symmetry_type == "discrete") {
      // An exact discrete symmetry: {"symmetry_type": "discrete", "symmetry_axis": "Z" (or "XYZ"), "symmetry_order": N},
      // or one order per axis: "symmetry_axis": "XZ", "symmetry_order": [2, 4] (a square prism about z).
      const auto bad = [&](const std::string& why) { return makeError(json_path.string(), "model '" + a.name + "': discrete symmetry " + why); };
      if (a.symmetry_axis.empty() || a.symmetry_axis.find_first_not_of("XYZ") != std::string::npos)
        return bad("needs symmetry_axis of X, Y and/or Z (\"Z\", \"XYZ\")");
      const auto order_ok = [](const json& o) { return o.is_number_integer() && o.get<int>() >= 2 && o.get<int>() <= 64; };
      const json* order = e.contains("symmetry_order") ? &e["symmetry_order"] : nullptr;
      if (order && order_ok(*order)) {
        a.symmetry_orders.assign(a.symmetry_axis.size(), order->get<int>());
      } else if (order && order->is_array() && order->size() == a.symmetry_axis.size() && std::all_of(order->begin(), order->end(), order_ok)) {
        for (const auto& o : *order) a.symmetry_orders.push_back(o.get<int>());
      } else {
        return bad("needs symmetry_order, an integer in 2..64 (4: turns of 90 degrees) or a list of them, one per axis of symmetry_axis");
      }
    }
    if (e.contains("symmetry_hint")) {
      const json& h = e["symmetry_hint"];
      const auto bad = [&](const std::string& why) { return makeError(json_path.string(), "model '" + a.name + "': symmetry_hint " + why); };
      if (!h.is_object() || !h.contains("type") || !h["type"].is_string() || !h.contains("axis") || !h["axis"].is_string())
        return bad("needs {\"type\": \"continuous\"|\"discrete\", \"axis\": \"X\"|\"Y\"|\"Z\", \"order\": N}");
      a.hint_type = h["type"].get<std::string>();
      a.hint_axis = h["axis"].get<std::string>();
      if (a.hint_type != "continuous" && a.hint_type != "discrete") return bad("type must be continuous or discrete");
      if (a.hint_axis != "X" && a.hint_axis != "Y" && a.hint_axis != "Z") return bad("axis must be X, Y or Z");
      if (a.hint_type == "discrete") {
        if (!h.contains("order") || !h["order"].is_number_integer() || h["order"].get<int>() < 2) return bad("order must be an integer >= 2");
        a.hint_order = h["order"].get<int>();
      }
    }
    out.push_back(std::move(a));
  }
  return out;
}

// BOP models_info.json entry -> symmetries in the file's frame (mm).
geometry::Symmetries bopSymmetries(const json& info) {
  geometry::Symmetries s;
  if (info.contains("symmetries_discrete")) {
    for (const auto& m : info["symmetries_discrete"]) {
      if (!m.is_array() || m.size() != 16) continue;
      geometry::Pose p;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) p.R_m2c(r, c) = m[r * 4 + c].get<double>();
      p.t_m2c = Eigen::Vector3d(m[3].get<double>(), m[7].get<double>(), m[11].get<double>());
      s.discrete.push_back(p);
    }
  }
  if (info.contains("symmetries_continuous")) {
    for (const auto& c : info["symmetries_continuous"]) {
      geometry::ContinuousSymmetry cs;
      if (c.contains("axis") && c["axis"].size() == 3)
        cs.axis = Eigen::Vector3d(c["axis"][0], c["axis"][1], c["axis"][2]).normalized();
      if (c.contains("offset") && c["offset"].size() == 3)
        cs.offset = Eigen::Vector3d(c["offset"][0], c["offset"][1], c["offset"][2]);
      s.continuous.push_back(cs);
    }
  }
  return s;
}

}  // namespace

geometry::Symmetries symmetriesOf(const AssetEntry& e) {
  geometry::Symmetries s;
  if (e.symmetry_type == "discrete" && e.symmetry_orders.size() == e.symmetry_axis.size() && !e.symmetry_orders.empty()) {
    // The group the turns generate (a box's "XYZ" order 2: the three half turns), identity left out.
    std::vector<Eigen::Matrix3d> group{Eigen::Matrix3d::Identity()}, gens;
    for (size_t k = 0; k < e.symmetry_axis.size(); ++k) {
      const char ax = e.symmetry_axis[k];
      const Eigen::Vector3d axis = ax == 'X' ? Eigen::Vector3d::UnitX() : ax == 'Y' ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitZ();
      gens.push_back(geometry::rotationFromAxisAngle<double>(axis, 2.0 * M_PI / e.symmetry_orders[k]));
    }
    auto known = [&](const Eigen::Matrix3d& R) {
      return std::any_of(group.begin(), group.end(), [&](const Eigen::Matrix3d& G) { return (G - R).norm() < 1e-9; });
    };
    for (size_t i = 0; i < group.size() && group.size() < 200; ++i)
      for (const auto& g : gens)
        if (const Eigen::Matrix3d R = g * group[i]; !known(R)) group.push_back(R);
    for (size_t i = 1; i < group.size(); ++i) s.discrete.push_back({group[i], Eigen::Vector3d::Zero()});  // about the box centre
    return s;
  }
  if (e.symmetry_type == "continuous" && !e.symmetry_axis.empty()) {
    geometry::ContinuousSymmetry c;
    const char ax = static_cast<char>(std::toupper(e.symmetry_axis[0]));
    c.axis = ax == 'X' ? Eigen::Vector3d::UnitX() : ax == 'Y' ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitZ();
    s.continuous.push_back(c);  // axis through the box centre (the re-centred origin)
  }
  return s;
}

geometry::Symmetries symmetryHintOf(const AssetEntry& e) {
  geometry::Symmetries s;
  if (e.hint_type.empty()) return s;
  const char ax = static_cast<char>(std::toupper(e.hint_axis[0]));
  const Eigen::Vector3d axis = ax == 'X' ? Eigen::Vector3d::UnitX() : ax == 'Y' ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitZ();
  if (e.hint_type == "continuous") {
    geometry::ContinuousSymmetry c;
    c.axis = axis;
    s.continuous.push_back(c);
    return s;
  }
  for (int k = 1; k < e.hint_order; ++k)
    s.discrete.push_back({geometry::rotationFromAxisAngle<double>(axis, 2.0 * M_PI * k / e.hint_order), Eigen::Vector3d::Zero()});
  return s;
}

namespace detail {

FileMetadata metadataOf(const AssetEntry& e) {
  FileMetadata meta;
  meta.name = e.name;
  meta.unit = e.unit;
  meta.symmetries = symmetriesOf(e);
  meta.symmetry_hint = symmetryHintOf(e);
  meta.symmetries_in_box_frame = true;
  return meta;
}

FileMetadata metadataBeside(const std::string& path) {
  FileMetadata meta;
  const fs::path file(path);
  const fs::path dir = file.parent_path().empty() ? fs::path(".") : file.parent_path();
  // BOP model folder: obj_000001.ply next to models_info.json (millimetres).
  static const std::regex bop_re("obj_0*([0-9]+)");
  std::smatch match;
  const std::string stem = file.stem().string();
  if (std::regex_match(stem, match, bop_re) && fs::exists(dir / "models_info.json")) {
    meta.unit = Unit::Millimetre;
    auto j = readJsonFile(dir / "models_info.json");
    const std::string key = match[1].str();
    if (j && j->is_object() && j->contains(key)) meta.symmetries = bopSymmetries((*j)[key]);
    else  // no silent fallback: the model loads, but without the symmetries its entry would give
      std::fprintf(stderr, "warning: %s; %s loads without symmetries\n",
                   (!j ? j.error() : (dir / "models_info.json").string() + ": no entry for object " + key).c_str(), path.c_str());
    return meta;
  }
  // Asset pack: a models.json listing this file.
  const std::string me = canonicalPath(file);
  for (const fs::path& cand : {dir / "models.json", dir.parent_path() / "models.json",
                               dir.parent_path().parent_path() / "models" / "models.json"}) {
    std::error_code ec;
    if (!fs::exists(cand, ec)) continue;
    auto entries = parseModelsJson(cand);
    if (!entries) {
      std::fprintf(stderr, "warning: %s (ignored for %s)\n", entries.error().c_str(), path.c_str());
      continue;
    }
    for (const auto& e : *entries)
      if (e.path == me) return metadataOf(e);
  }
  return meta;
}

}  // namespace detail

Result<AssetRegistry> AssetRegistry::open(const std::string& root) {
  const fs::path json_path = fs::path(root) / "models" / "models.json";
  std::error_code ec;
  if (!fs::exists(json_path, ec)) return makeError(root, "not an asset folder (no models/models.json)");
  auto entries = parseModelsJson(json_path);
  if (!entries) return Error{entries.error()};
  AssetRegistry reg;
  reg.root_ = root;
  reg.entries_ = std::move(entries).value();
  return reg;
}

std::string AssetRegistry::defaultRoot() {
  if (const char* env = std::getenv("YK6D_ASSETS"); env && *env) return env;
#ifdef YK6D_SOURCE_ASSETS_DIR
  if (fs::exists(fs::path(YK6D_SOURCE_ASSETS_DIR) / "models" / "models.json")) return YK6D_SOURCE_ASSETS_DIR;
#endif
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path share = exe.parent_path().parent_path() / "share" / "yk6d" / "assets";
    if (fs::exists(share / "models" / "models.json")) return share.string();
  }
  return "assets";
}

const AssetEntry* AssetRegistry::find(const std::string& name) const {
  for (const auto& e : entries_)
    if (e.name == name) return &e;
  return nullptr;
}

const AssetEntry* AssetRegistry::findByPath(const std::string& path) const {
  const std::string c = canonicalPath(path);
  for (const auto& e : entries_)
    if (e.path == c) return &e;
  return nullptr;
}

Result<Model> loadModelByNameOrPath(const std::string& name_or_path, const LoadOptions& opts) {
  std::error_code ec;
  if (fs::exists(name_or_path, ec)) return loadModel(name_or_path, opts);
  const bool looks_like_path = name_or_path.find('/') != std::string::npos || fs::path(name_or_path).has_extension();
  if (looks_like_path) return makeError(name_or_path, "no such file");
  auto reg = AssetRegistry::open(AssetRegistry::defaultRoot());
  if (!reg) return makeError(name_or_path, "not a file, and no asset registry to look it up in (" + reg.error() + ")");
  const AssetEntry* e = reg->find(name_or_path);
  if (!e) {
    std::string names;
    for (const auto& x : reg->entries()) names += (names.empty() ? "" : ", ") + x.name;
    return makeError(name_or_path, "unknown object (not a file; known names: " + names + ")");
  }
  return loadEntry(*e, opts);
}

Result<Model> loadEntry(const AssetEntry& entry, const LoadOptions& opts) {
  LoadOptions o = opts;
  if (!entry.textured) o.missing_textures_ok = true;  // the catalogue says they are not there
  return detail::loadWith(entry.path, o, detail::metadataOf(entry));
}

}  // namespace yk6d::model
