// Model finalisation shared by every file format: unit scale, checks, re-centring, normals, diameter.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numeric>
#include <unordered_set>

#include "loaders.hpp"
#include "yk6d/geometry/metrics.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/model/assets.hpp"
#include "yk6d/model/model.hpp"

namespace yk6d::model {

namespace fs = std::filesystem;

std::optional<Unit> parseUnit(const std::string& s) {
  if (s == "mm") return Unit::Millimetre;
  if (s == "cm") return Unit::Centimetre;
  if (s == "m") return Unit::Metre;
  return std::nullopt;
}

const char* unitName(Unit u) {
  switch (u) {
    case Unit::Millimetre: return "mm";
    case Unit::Centimetre: return "cm";
    case Unit::Metre: return "m";
  }
  return "?";
}

double metresPerUnit(Unit u) {
  switch (u) {
    case Unit::Millimetre: return 1e-3;
    case Unit::Centimetre: return 1e-2;
    case Unit::Metre: return 1.0;
  }
  return 1.0;
}

std::vector<Eigen::Vector3d> Model::points() const {
  // Distinct positions: loaders split vertices at UV/normal seams, metrics want each surface point once.
  struct Hash {
    size_t operator()(const Eigen::Vector3f& p) const {
      size_t h = 0;
      for (int i = 0; i < 3; ++i) {
        std::uint32_t bits;
        std::memcpy(&bits, &p[i], 4);
        h = h * 1000003u ^ bits;
      }
      return h;
    }
  };
  struct Eq {
    bool operator()(const Eigen::Vector3f& a, const Eigen::Vector3f& b) const { return a == b; }
  };
  std::unordered_set<Eigen::Vector3f, Hash, Eq> seen;
  std::vector<Eigen::Vector3d> pts;
  // Only positions referenced by a triangle: unreferenced ones are not part of the surface.
  std::vector<char> used(mesh.positions.size(), 0);
  for (auto i : mesh.indices) used[i] = 1;
  for (size_t i = 0; i < mesh.positions.size(); ++i) {
    if (used[i] && seen.insert(mesh.positions[i]).second) pts.push_back(mesh.positions[i].cast<double>());
  }
  return pts;
}

double exactDiameter(const std::vector<Eigen::Vector3d>& pts) {
  if (pts.size() < 2) return 0.0;
  // Sort by distance r to a centre c: |p_i - p_j| <= r_i + r_j bounds every pair, so the scan in
  // decreasing r stops as soon as no remaining pair can beat the best found. Exact, and near-linear on
  // elongated objects.
  const geometry::Box3 box = geometry::Box3::fromPoints(pts);
  const Eigen::Vector3d c = box.centre();
  std::vector<std::pair<double, size_t>> order(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) order[i] = {(pts[i] - c).norm(), i};
  std::sort(order.begin(), order.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  double best2 = 0.0, best = 0.0;
  for (size_t a = 0; a < order.size(); ++a) {
    if (2.0 * order[a].first <= best) break;
    const Eigen::Vector3d& pa = pts[order[a].second];
    for (size_t b = a + 1; b < order.size(); ++b) {
      if (order[a].first + order[b].first <= best) break;
      const double d2 = (pa - pts[order[b].second]).squaredNorm();
      if (d2 > best2) {
        best2 = d2;
        best = std::sqrt(d2);
      }
    }
  }
  return best;
}

namespace {

// A declared symmetry should map the model onto itself: warn when one moves it by more than 2% of the diameter
// (the mean distance from each turned vertex to the nearest vertex, as ADD-S), naming the distance.
void warnInexactSymmetries(const Model& m) {
  if (m.symmetries.empty()) return;
  std::vector<Eigen::Vector3d> pts = m.points();
  if (pts.size() > 20000) {  // a spread subset: the check is a warning, not a score
    std::vector<Eigen::Vector3d> sub;
    const size_t step = pts.size() / 20000 + 1;
    for (size_t i = 0; i < pts.size(); i += step) sub.push_back(pts[i]);
    pts = std::move(sub);
  }
  const geometry::AddSScorer self(pts);
  std::vector<geometry::Pose> turns = m.symmetries.discrete;
  for (const auto& c : m.symmetries.continuous)
    for (int k = 1; k < 8; ++k) {  // eighth turns about the axis
      geometry::Pose p;
      p.R_m2c = geometry::rotationFromAxisAngle<double>(c.axis, 2.0 * M_PI * k / 8);
      p.t_m2c = c.offset - p.R_m2c * c.offset;
      turns.push_back(p);
    }
  double worst = 0;
  for (const auto& t : turns) worst = std::max(worst, self.error(t, geometry::Pose{}));
  if (worst > 0.02 * m.diameter)
    std::fprintf(stderr, "warning: %s: a declared symmetry moves the model by %.1f mm on average (%.1f%% of its %.0f mm diameter; over 2%%)\n",
                 m.path.c_str(), 1000 * worst, 100 * worst / m.diameter, 1000 * m.diameter);
}

}  // namespace

namespace detail {

void computeNormals(Mesh& mesh) {
  // Area-weighted face normals accumulated per vertex (the loaders already split vertices at hard edges).
  mesh.normals.assign(mesh.positions.size(), Eigen::Vector3f::Zero());
  for (size_t t = 0; t + 2 < mesh.indices.size(); t += 3) {
    const auto i0 = mesh.indices[t], i1 = mesh.indices[t + 1], i2 = mesh.indices[t + 2];
    const Eigen::Vector3f n =
        (mesh.positions[i1] - mesh.positions[i0]).cross(mesh.positions[i2] - mesh.positions[i0]);
    mesh.normals[i0] += n;
    mesh.normals[i1] += n;
    mesh.normals[i2] += n;
  }
  for (auto& n : mesh.normals) {
    const float len = n.norm();
    n = len > 0 ? Eigen::Vector3f(n / len) : Eigen::Vector3f(0, 0, 1);
  }
}

Result<Model> finalise(Model m, const LoadOptions& opts, const FileMetadata& meta) {
  Mesh& mesh = m.mesh;
  if (mesh.indices.empty()) return makeError(m.path, "mesh has no faces (no triangles after triangulation)");
  for (const auto& p : mesh.positions)
    if (!p.allFinite()) return makeError(m.path, "mesh has non-finite (NaN or Inf) vertex coordinates");
  for (auto i : mesh.indices)
    if (i >= mesh.positions.size()) return makeError(m.path, "face index out of range");
  if (mesh.normals.size() != mesh.positions.size()) computeNormals(mesh);
  for (auto& n : mesh.normals)
    if (!n.allFinite()) n = Eigen::Vector3f(0, 0, 1);
  if (mesh.uvs.size() != mesh.positions.size()) mesh.uvs.assign(mesh.positions.size(), Eigen::Vector2f::Zero());
  if (mesh.colors.size() != mesh.positions.size()) {
    mesh.colors.assign(mesh.positions.size(), Eigen::Vector4f::Ones());
  } else {
    m.vertex_colors = true;
  }
  if (mesh.materials.empty()) mesh.materials.push_back(Material{"default"});
  if (mesh.submeshes.empty())
    mesh.submeshes.push_back(SubMesh{0, static_cast<std::uint32_t>(mesh.indices.size()), 0});

  // Unit: explicit option > metadata beside the file > the format's own (glTF is metres) > guess.
  std::optional<Unit> unit = opts.unit ? opts.unit : meta.unit;
  if (!unit) {
    geometry::Box3 b;
    b.min = b.max = mesh.positions[0].cast<double>();
    for (const auto& p : mesh.positions) {
      b.min = b.min.cwiseMin(p.cast<double>());
      b.max = b.max.cwiseMax(p.cast<double>());
    }
    const double extent = b.size().maxCoeff();
    // Pose-estimation objects are ~1 cm .. 2 m: > 20 reads as mm, > 2 as cm, else m.
    unit = extent > 20.0 ? Unit::Millimetre : extent > 2.0 ? Unit::Centimetre : Unit::Metre;
    m.unit_guessed = true;
  }
  m.unit = *unit;
  const float s = static_cast<float>(metresPerUnit(m.unit));
  for (auto& p : mesh.positions) p *= s;

  std::vector<Eigen::Vector3d> pts = m.points();
  const geometry::Box3 box_file = geometry::Box3::fromPoints(pts);
  if (opts.recentre) {
    m.recentre_offset = box_file.centre();
    const Eigen::Vector3f off = m.recentre_offset.cast<float>();
    for (auto& p : mesh.positions) p -= off;
    for (auto& p : pts) p -= m.recentre_offset;
  }
  m.box = geometry::Box3::fromPoints(pts);
  m.unique_vertices = pts.size();
  m.diameter = exactDiameter(pts);
  if (!(m.diameter > 0.0)) return makeError(m.path, "mesh is degenerate (all vertices coincide)");
  m.textured = std::any_of(mesh.materials.begin(), mesh.materials.end(), [&](const Material& mat) {
    return mat.texture >= 0 && mat.texture < static_cast<int>(mesh.textures.size());
  });

  m.symmetries = meta.symmetries;
  m.symmetry_hint = meta.symmetry_hint;
  if (!meta.symmetries_in_box_frame) {
    // Declared in the file's frame and unit: scale, then move with the re-centring.
    for (auto& c : m.symmetries.continuous) c.offset = c.offset * metresPerUnit(m.unit) - m.recentre_offset;
    for (auto& d : m.symmetries.discrete) {
      d.t_m2c *= metresPerUnit(m.unit);
      d.t_m2c = d.t_m2c + d.R_m2c * m.recentre_offset - m.recentre_offset;  // S' = T(-o) S T(o)
    }
  }
  // A uniform scale about the box centre c (with recentre, the origin): A p = c + k (p - c). Box, diameter
  // and symmetries follow: a symmetry p -> R p + t becomes A S A^-1, t' = k t + (1 - k)(c - R c).
  if (opts.diameter > 0) {
    const double k = opts.diameter / m.diameter;
    const Eigen::Vector3d c = m.box.centre();
    for (auto& p : mesh.positions) p = ((p.cast<double>() - c) * k + c).cast<float>();
    m.box.min = c + (m.box.min - c) * k;
    m.box.max = c + (m.box.max - c) * k;
    m.diameter = opts.diameter;  // = k x the exact diameter above: no second all-pairs pass
    for (geometry::Symmetries* sym : {&m.symmetries, &m.symmetry_hint}) {
      for (auto& a : sym->continuous) a.offset = c + (a.offset - c) * k;
      for (auto& d : sym->discrete) d.t_m2c = d.t_m2c * k + (c - d.R_m2c * c) * (1 - k);
    }
  }
  if (!meta.name.empty()) m.name = meta.name;
  warnInexactSymmetries(m);
  return m;
}

}  // namespace detail

Result<Model> loadModel(const std::string& path, const LoadOptions& opts) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return makeError(path, "no such file");
  return detail::loadWith(path, opts, detail::metadataBeside(path));
}

namespace detail {

Result<Model> loadWith(const std::string& path, const LoadOptions& opts, FileMetadata meta) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return makeError(path, "no such file");
  if (fs::is_directory(path, ec)) return makeError(path, "is a directory, not a model file");
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char ch) { return std::tolower(ch); });
  Result<Model> loaded = (ext == ".gltf" || ext == ".glb") ? loadGltf(path, opts, meta) : loadAssimp(path, ext, opts);
  if (!loaded) return loaded;
  Model m = std::move(loaded).value();
  m.path = path;
  if (m.name.empty()) m.name = fs::path(path).stem().string();
  return finalise(std::move(m), opts, meta);
}

}  // namespace detail

}  // namespace yk6d::model
