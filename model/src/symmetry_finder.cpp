// Symmetries measured on the model: two independent area-weighted samplings A and B of the surface, each sample
// with its colour; a turn S scores the share of S a (a in A) whose nearest b in B is too far or of another
// colour, less the same with no turn (the sampling's own noise).
#include "yk6d/model/symmetry_finder.hpp"

#include <nanoflann.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <random>

#include "yk6d/geometry/so3.hpp"

namespace yk6d::model {

const char* symmetryVerdictName(SymmetryVerdict v) {
  switch (v) {
    case SymmetryVerdict::Exact: return "exact";
    case SymmetryVerdict::Near: return "near";
    case SymmetryVerdict::None: break;
  }
  return "-";
}

namespace {

struct Samples {
  std::vector<Eigen::Vector3f> pts;  // model frame, metres
  std::vector<Eigen::Vector3f> rgb;  // 0..1
  // nanoflann's dataset interface
  size_t kdtree_get_point_count() const { return pts.size(); }
  float kdtree_get_pt(size_t i, size_t d) const { return pts[i][static_cast<int>(d)]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};
using KdTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Samples>, Samples, 3>;

Eigen::Vector3f texel(const Texture& t, Eigen::Vector2f uv) {
  // Bilinear, repeating; uv (0, 0) is the image's top-left corner and pixel centres sit at half-texels.
  const float x = (uv.x() - std::floor(uv.x())) * t.width - 0.5f, y = (uv.y() - std::floor(uv.y())) * t.height - 0.5f;
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const float fx = x - x0, fy = y - y0;
  const auto at = [&](int xi, int yi) -> Eigen::Vector3f {  // a value, not an expression over a temporary
    xi = ((xi % t.width) + t.width) % t.width;
    yi = ((yi % t.height) + t.height) % t.height;
    const std::uint8_t* p = &t.rgba[4 * (static_cast<size_t>(yi) * t.width + xi)];
    return Eigen::Vector3f(p[0], p[1], p[2]) / 255.0f;
  };
  return (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)) + fy * ((1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1));
}

// Area-weighted samples of the surface, coloured as the renderer's albedo: the texture (else the material's
// diffuse colour) times the vertex colour.
Samples sampleSurface(const Mesh& mesh, int count, std::mt19937& rng) {
  struct Tri {
    std::uint32_t i0, i1, i2;
    int material;
  };
  std::vector<Tri> tris;
  std::vector<double> cum;
  double area = 0;
  for (const SubMesh& sm : mesh.submeshes)
    for (std::uint32_t k = sm.first_index; k + 3 <= sm.first_index + sm.index_count && k + 2 < mesh.indices.size(); k += 3) {
      const Tri t{mesh.indices[k], mesh.indices[k + 1], mesh.indices[k + 2], sm.material};
      area += 0.5 * (mesh.positions[t.i1] - mesh.positions[t.i0]).cross(mesh.positions[t.i2] - mesh.positions[t.i0]).norm();
      tris.push_back(t);
      cum.push_back(area);
    }
  Samples s;
  if (tris.empty() || area <= 0) return s;
  std::uniform_real_distribution<double> U(0.0, 1.0);
  for (int n = 0; n < count; ++n) {
    const size_t ti = std::min<size_t>(std::lower_bound(cum.begin(), cum.end(), U(rng) * area) - cum.begin(), tris.size() - 1);
    const Tri& t = tris[ti];
    const float r1 = static_cast<float>(std::sqrt(U(rng))), r2 = static_cast<float>(U(rng));
    const float w0 = 1 - r1, w1 = r1 * (1 - r2), w2 = r1 * r2;  // uniform over the triangle
    s.pts.push_back(w0 * mesh.positions[t.i0] + w1 * mesh.positions[t.i1] + w2 * mesh.positions[t.i2]);
    Eigen::Vector3f c(0.8f, 0.8f, 0.8f);
    if (t.material >= 0 && t.material < static_cast<int>(mesh.materials.size())) {
      const Material& m = mesh.materials[t.material];
      c = m.diffuse;
      if (m.texture >= 0 && m.texture < static_cast<int>(mesh.textures.size()) && mesh.uvs.size() == mesh.positions.size()) {
        const Texture& tex = mesh.textures[m.texture];
        if (tex.width > 0 && tex.height > 0) c = texel(tex, w0 * mesh.uvs[t.i0] + w1 * mesh.uvs[t.i1] + w2 * mesh.uvs[t.i2]);
      }
    }
    if (mesh.colors.size() == mesh.positions.size())
      c = c.cwiseProduct((w0 * mesh.colors[t.i0] + w1 * mesh.colors[t.i1] + w2 * mesh.colors[t.i2]).head<3>());
    s.rgb.push_back(c);
  }
  return s;
}

Eigen::Vector3d unitAxis(char a) { return a == 'X' ? Eigen::Vector3d::UnitX() : a == 'Y' ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitZ(); }

// From the turned set A to B: the share of samples that find no match (the nearest sample further than
// `tol_m`, or of another colour by more than `tol_rgb` mean |RGB|), and the mean nearest distance (metres). A
// share, not a mean, so that a small feature that moves (a nose, a logo) counts by its area, undiluted.
struct Mismatch {
  double share = 0, mean_dist = 0;
};
Mismatch turnedMismatch(const Samples& a, const Samples& b, const KdTree& tree_b, const Eigen::Matrix3f& R, double tol_m, double tol_rgb) {
  Mismatch m;
  size_t bad = 0;
  for (size_t i = 0; i < a.pts.size(); ++i) {
    const Eigen::Vector3f q = R * a.pts[i];
    size_t idx = 0;
    float d2 = 0;
    nanoflann::KNNResultSet<float> res(1);
    res.init(&idx, &d2);
    tree_b.findNeighbors(res, q.data(), nanoflann::SearchParams());
    m.mean_dist += std::sqrt(d2);
    if (std::sqrt(d2) > tol_m || (a.rgb[i] - b.rgb[idx]).cwiseAbs().mean() > tol_rgb) ++bad;
  }
  const double n = static_cast<double>(std::max<size_t>(a.pts.size(), 1));
  m.share = bad / n;
  m.mean_dist /= n;
  return m;
}

std::string hintJson(const AxisSymmetry& s) {
  char buf[96];
  if (s.continuous) std::snprintf(buf, sizeof buf, "{\"type\": \"continuous\", \"axis\": \"%c\"}", s.axis);
  else std::snprintf(buf, sizeof buf, "{\"type\": \"discrete\", \"axis\": \"%c\", \"order\": %d}", s.axis, s.order);
  return buf;
}

}  // namespace

SymmetryReport findSymmetries(const Model& m, const SymmetryFinderOptions& opts) {
  SymmetryReport rep;
  std::mt19937 rng(opts.seed);
  const Samples a = sampleSurface(m.mesh, opts.samples, rng), b = sampleSurface(m.mesh, opts.samples, rng);
  if (a.pts.empty() || m.diameter <= 0) {
    rep.models_json = "\"symmetry_type\": \"none\"";
    return rep;
  }
  KdTree tree_b(3, b, nanoflann::KDTreeSingleIndexAdaptorParams(/*leaf_max_size=*/16));
  tree_b.buildIndex();
  const double tol_m = opts.match_distance * m.diameter;
  const Mismatch base = turnedMismatch(a, b, tree_b, Eigen::Matrix3f::Identity(), tol_m, opts.match_colour);
  rep.baseline_mismatch = base.share;
  rep.baseline_geometry = base.mean_dist / m.diameter;

  // Turns of 360 / n for the orders an object commonly has, and two angles no small order has (a continuous
  // axis passes every turn).
  const std::vector<double> order_angles = {180, 120, 90, 72, 60, 45};
  const std::vector<double> odd_angles = {37, 101};
  for (char axis : {'X', 'Y', 'Z'}) {
    std::vector<SymmetryTurn> turns;
    for (const auto* list : {&order_angles, &odd_angles})
      for (double deg : *list) {
        const Eigen::Matrix3f R = geometry::rotationFromAxisAngle<double>(unitAxis(axis), deg * M_PI / 180).cast<float>();
        const Mismatch mm = turnedMismatch(a, b, tree_b, R, tol_m, opts.match_colour);
        SymmetryTurn t{axis, deg, std::max(0.0, mm.share - base.share), std::max(0.0, mm.mean_dist - base.mean_dist) / m.diameter,
                       SymmetryVerdict::None};
        if (t.mismatch <= opts.exact_mismatch) t.verdict = SymmetryVerdict::Exact;
        else if (t.mismatch <= opts.near_mismatch) t.verdict = SymmetryVerdict::Near;
        turns.push_back(t);
      }
    // Per level: continuous when every turn passes; else the largest order whose turn and its divisors' pass.
    const auto level = [&](SymmetryVerdict at_least) {
      const auto passes = [&](double deg) {
        for (const auto& t : turns)
          if (std::abs(t.angle_deg - deg) < 1e-6) return t.verdict >= at_least;
        return false;
      };
      AxisSymmetry s{axis, false, 1};
      if (std::all_of(turns.begin(), turns.end(), [&](const SymmetryTurn& t) { return t.verdict >= at_least; })) {
        s.continuous = true;
        return s;
      }
      for (int n : {8, 6, 5, 4, 3, 2}) {
        bool all = true;
        for (int k = 2; k <= n; ++k)
          if (n % k == 0 && std::find(order_angles.begin(), order_angles.end(), 360.0 / k) != order_angles.end() && !passes(360.0 / k)) all = false;
        if (all && passes(360.0 / n)) {
          s.order = n;
          break;
        }
      }
      return s;
    };
    const AxisSymmetry exact = level(SymmetryVerdict::Exact), near = level(SymmetryVerdict::Near);
    if (exact.continuous || exact.order > 1) rep.exact.push_back(exact);
    if ((near.continuous && !exact.continuous) || (!near.continuous && near.order > exact.order)) rep.near.push_back(near);
    rep.turns.insert(rep.turns.end(), turns.begin(), turns.end());
  }
  std::stable_sort(rep.exact.begin(), rep.exact.end(), [](const AxisSymmetry& x, const AxisSymmetry& y) { return x.continuous > y.continuous; });

  // The models.json form: a continuous axis wins (its turns include the rest on that axis; a second exact axis
  // of a solid of revolution is a half turn, which canonicalisation covers only as a discrete extra, not
  // expressible beside a continuous axis in models.json, so it is printed as a note by the caller).
  std::string j;
  if (!rep.exact.empty() && rep.exact.front().continuous) {
    j = std::string("\"symmetry_type\": \"continuous\", \"symmetry_axis\": \"") + rep.exact.front().axis + "\"";
  } else if (!rep.exact.empty()) {
    std::string axes, orders;
    bool same = true;
    for (const auto& s : rep.exact) {
      axes += s.axis;
      orders += (orders.empty() ? "" : ", ") + std::to_string(s.order);
      same = same && s.order == rep.exact.front().order;
    }
    j = "\"symmetry_type\": \"discrete\", \"symmetry_axis\": \"" + axes + "\", \"symmetry_order\": " +
        (same ? std::to_string(rep.exact.front().order) : "[" + orders + "]");
  } else {
    j = "\"symmetry_type\": \"none\"";
  }
  // models.json holds one hint: the strongest near one (continuous first, then the highest order).
  if (!rep.near.empty()) {
    const auto best = std::max_element(rep.near.begin(), rep.near.end(), [](const AxisSymmetry& x, const AxisSymmetry& y) {
      return std::make_pair(x.continuous, x.order) < std::make_pair(y.continuous, y.order);
    });
    j += ", \"symmetry_hint\": " + hintJson(*best);
  }
  rep.models_json = j;
  return rep;
}

}  // namespace yk6d::model
