// Model loading: the bundled assets against the hand-checked facts in assets/models/models.json, small
// files written here in each supported format, and bad input (every failure is a one-line error naming the file).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <Eigen/Dense>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

#include "temp_dir.hpp"
#include "yk6d/geometry/metrics.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/model/assets.hpp"
#include "yk6d/model/model.hpp"
#include "yk6d/model/primitives.hpp"
#include "yk6d/model/symmetry_finder.hpp"

namespace fs = std::filesystem;
namespace m = yk6d::model;
namespace g = yk6d::geometry;
using nlohmann::json;

namespace {

const std::string kAssets = YK6D_ASSETS_DIR;

const json& modelsJson() {
  static const json j = [] {
    std::ifstream in(kAssets + "/models/models.json");
    return json::parse(in);
  }();
  return j;
}

const json& entryOf(const std::string& name) {
  for (const auto& e : modelsJson())
    if (e["name"] == name) return e;
  throw std::runtime_error("no models.json entry " + name);
}

Eigen::Vector3d vec3(const json& a) { return {a[0].get<double>(), a[1].get<double>(), a[2].get<double>()}; }

struct TempDir : yk6d::test::TempDir {
  TempDir() : yk6d::test::TempDir("yk6d_test_model") {}
};

// A failed load: not ok, a single line, naming the file.
void expectCleanError(const yk6d::Result<m::Model>& r, const std::string& path) {
  ASSERT_FALSE(r.ok()) << path << " loaded although it should not";
  const std::string& e = r.error();
  EXPECT_NE(e.find(path), std::string::npos) << "error does not name " << path << ": " << e;
  EXPECT_EQ(e.find('\n'), std::string::npos) << "error is not one line: " << e;
  EXPECT_EQ(e.find('\r'), std::string::npos) << "error is not one line: " << e;
  EXPECT_FALSE(e.empty());
}

// As expectCleanError, and the error says what is wrong (needle: a phrase or the name of an extension).
void expectErrorNaming(const yk6d::Result<m::Model>& r, const std::string& path, const std::string& needle) {
  expectCleanError(r, path);
  if (!r.ok()) {
    EXPECT_NE(r.error().find(needle), std::string::npos) << "error does not say '" << needle << "': " << r.error();
  }
}

// loadModel that turns an escaping exception into a test failure, so the remaining cases still run.
yk6d::Result<m::Model> loadNoThrow(const std::string& path, const m::LoadOptions& o = {}) {
  try {
    return m::loadModel(path, o);
  } catch (const std::exception& e) {
    ADD_FAILURE() << "loadModel(" << path << ") threw " << e.what();
    return yk6d::Error{"exception"};
  } catch (...) {
    ADD_FAILURE() << "loadModel(" << path << ") threw";
    return yk6d::Error{"exception"};
  }
}

std::string base64(const std::string& bytes) {
  static const char* tbl = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const unsigned v = (static_cast<unsigned char>(bytes[i]) << 16) | (static_cast<unsigned char>(bytes[i + 1]) << 8) |
                       static_cast<unsigned char>(bytes[i + 2]);
    out += {tbl[(v >> 18) & 63], tbl[(v >> 12) & 63], tbl[(v >> 6) & 63], tbl[v & 63]};
  }
  if (i + 1 == bytes.size()) {
    const unsigned v = static_cast<unsigned char>(bytes[i]) << 16;
    out += {tbl[(v >> 18) & 63], tbl[(v >> 12) & 63], '=', '='};
  } else if (i + 2 == bytes.size()) {
    const unsigned v = (static_cast<unsigned char>(bytes[i]) << 16) | (static_cast<unsigned char>(bytes[i + 1]) << 8);
    out += {tbl[(v >> 18) & 63], tbl[(v >> 12) & 63], tbl[(v >> 6) & 63], '='};
  }
  return out;
}

template <typename T>
void append(std::string& buf, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  buf.append(b, sizeof(T));
}

// Corner i of the box [lo, hi] with the keypoint bit rule, and the 12 triangles of its 6 faces.
Eigen::Vector3d corner(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, int i) {
  return {(i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(), (i & 4) ? hi.z() : lo.z()};
}
const int kQuads[6][4] = {{0, 2, 6, 4}, {1, 5, 7, 3}, {0, 4, 5, 1}, {2, 3, 7, 6}, {0, 1, 3, 2}, {4, 6, 7, 5}};

// Cube (0,0,0)-(0.1,0.2,0.3): 8 float positions then 36 uint16 indices (168 bytes).
std::string cubeBuffer() {
  std::string buf;
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d p = corner({0, 0, 0}, {0.1, 0.2, 0.3}, i);
    for (int k = 0; k < 3; ++k) append<float>(buf, static_cast<float>(p[k]));
  }
  for (const auto& q : kQuads)
    for (int idx : {q[0], q[1], q[2], q[0], q[2], q[3]}) append<std::uint16_t>(buf, static_cast<std::uint16_t>(idx));
  return buf;
}

// glTF document for the cube under a parent node translated by (1, 2, 3) and a child scaled by (2, 1, 1).
json cubeGltf(const std::string& buffer_uri, bool with_scene) {
  json j;
  j["asset"] = {{"version", "2.0"}};
  if (with_scene) {
    j["scene"] = 0;
    j["scenes"] = json::array({{{"nodes", {0}}}});
  }
  j["nodes"] = json::array({{{"translation", {1.0, 2.0, 3.0}}, {"children", {1}}},
                            {{"scale", {2.0, 1.0, 1.0}}, {"mesh", 0}}});
  j["meshes"] = json::array({{{"primitives", json::array({{{"attributes", {{"POSITION", 0}}}, {"indices", 1}}})}}});
  json buffer = {{"byteLength", 168}};
  if (!buffer_uri.empty()) buffer["uri"] = buffer_uri;
  j["buffers"] = json::array({buffer});
  j["bufferViews"] = json::array({{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 96}, {"target", 34962}},
                                  {{"buffer", 0}, {"byteOffset", 96}, {"byteLength", 72}, {"target", 34963}}});
  j["accessors"] = json::array(
      {{{"bufferView", 0}, {"componentType", 5126}, {"count", 8}, {"type", "VEC3"}, {"min", {0.0, 0.0, 0.0}}, {"max", {0.1, 0.2, 0.3}}},
       {{"bufferView", 1}, {"componentType", 5123}, {"count", 36}, {"type", "SCALAR"}}});
  return j;
}

std::string glb(const json& doc, const std::string& bin) {
  std::string js = doc.dump();
  while (js.size() % 4) js += ' ';
  std::string b = bin;
  while (b.size() % 4) b += '\0';
  std::string out = "glTF";
  append<std::uint32_t>(out, 2);
  append<std::uint32_t>(out, static_cast<std::uint32_t>(12 + 8 + js.size() + 8 + b.size()));
  append<std::uint32_t>(out, static_cast<std::uint32_t>(js.size()));
  append<std::uint32_t>(out, 0x4E4F534Au);  // JSON
  out += js;
  append<std::uint32_t>(out, static_cast<std::uint32_t>(b.size()));
  append<std::uint32_t>(out, 0x004E4942u);  // BIN
  out += b;
  return out;
}

// What the cube of cubeGltf() must load as: world box (1, 2, 3)-(1.2, 2.2, 3.3) in metres, re-centred.
void expectLoadedGltfCube(const m::Model& mod) {
  EXPECT_EQ(mod.unit, m::Unit::Metre);
  EXPECT_FALSE(mod.unit_guessed);
  EXPECT_EQ(mod.mesh.triangleCount(), 12u);
  EXPECT_EQ(mod.unique_vertices, 8u);
  EXPECT_LT((mod.recentre_offset - Eigen::Vector3d(1.1, 2.1, 3.15)).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((mod.box.size() - Eigen::Vector3d(0.2, 0.2, 0.3)).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT(mod.box.centre().cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_NEAR(mod.diameter, std::sqrt(0.17), 1e-6);
  EXPECT_FALSE(mod.textured);
}

std::string objCube(const std::string& mtllib = "", const std::string& usemtl = "") {
  std::ostringstream o;
  if (!mtllib.empty()) o << "mtllib " << mtllib << "\n";
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d p = corner({-1, -1, -1}, {1, 1, 1}, i);
    o << "v " << p.x() << " " << p.y() << " " << p.z() << "\n";
  }
  o << "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n";
  if (!usemtl.empty()) o << "usemtl " << usemtl << "\n";
  for (const auto& q : kQuads) o << "f " << q[0] + 1 << "/1 " << q[1] + 1 << "/2 " << q[2] + 1 << "/3 " << q[3] + 1 << "/4\n";
  return o.str();
}

std::string plyCube(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  std::ostringstream o;
  o << "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\n"
       "element face 6\nproperty list uchar int vertex_indices\nend_header\n";
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d p = corner(lo, hi, i);
    o << p.x() << " " << p.y() << " " << p.z() << "\n";
  }
  for (const auto& q : kQuads) o << "4 " << q[0] << " " << q[1] << " " << q[2] << " " << q[3] << "\n";
  return o.str();
}

// Triangles of the box, each as 3 corners, for STL.
std::vector<std::array<Eigen::Vector3d, 3>> boxTriangles(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  std::vector<std::array<Eigen::Vector3d, 3>> t;
  for (const auto& q : kQuads) {
    t.push_back({corner(lo, hi, q[0]), corner(lo, hi, q[1]), corner(lo, hi, q[2])});
    t.push_back({corner(lo, hi, q[0]), corner(lo, hi, q[2]), corner(lo, hi, q[3])});
  }
  return t;
}

bool containsPoint(const std::vector<Eigen::Vector3d>& pts, const Eigen::Vector3d& q, double tol) {
  for (const auto& p : pts)
    if ((p - q).norm() < tol) return true;
  return false;
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------
// The bundled models vs models.json
// ---------------------------------------------------------------------------------------------------------

const char* const kBundled[] = {"tetrapak", "iphone", "kalender", "teddyBear", "woodToy", "kitchenaid", "mamadeira", "desklamp"};

TEST(BundledAssets, RegistryListsTheEightModels) {
  auto reg = m::AssetRegistry::open(kAssets);
  ASSERT_TRUE(reg.ok()) << reg.error();
  ASSERT_EQ(reg->entries().size(), 8u);
  ASSERT_EQ(modelsJson().size(), 8u);
  for (const char* name : kBundled) {
    const m::AssetEntry* e = reg->find(name);
    ASSERT_NE(e, nullptr) << name;
    EXPECT_TRUE(fs::exists(e->path)) << e->path;
    ASSERT_TRUE(e->unit.has_value());
    EXPECT_EQ(*e->unit, m::Unit::Centimetre);
    EXPECT_EQ(reg->findByPath(kAssets + "/" + entryOf(name)["path"].get<std::string>()), e);
  }
  EXPECT_EQ(reg->find("noSuchModel"), nullptr);
}

class BundledModel : public ::testing::TestWithParam<const char*> {};

TEST_P(BundledModel, MatchesModelsJson) {
  const std::string name = GetParam();
  const json& e = entryOf(name);
  const std::string path = kAssets + "/" + e["path"].get<std::string>();
  const auto r = m::loadModel(path);
  ASSERT_TRUE(r.ok()) << r.error();
  const m::Model& mod = r.value();
  const double s = e["scale_to_m"].get<double>();
  ASSERT_EQ(s, 0.01);
  ASSERT_EQ(e["native_unit"], "cm");

  EXPECT_EQ(mod.name, name);
  EXPECT_EQ(mod.unit, m::Unit::Centimetre);
  EXPECT_FALSE(mod.unit_guessed);
  EXPECT_EQ(mod.mesh.triangleCount(), e["triangles_after_fan"].get<size_t>());
  const Eigen::Vector3d extent = vec3(e["extent_native"]) * s;
  EXPECT_LT((mod.box.size() - extent).cwiseAbs().maxCoeff(), 1e-6) << mod.box.size().transpose() << " vs " << extent.transpose();
  EXPECT_NEAR(mod.diameter, e["diameter_native"].get<double>() * s, 1e-6);
  EXPECT_LT(mod.box.centre().cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((mod.recentre_offset - vec3(e["bbox_center_native"]) * s).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_EQ(mod.textured, e["textured"].get<bool>());
  EXPECT_EQ(mod.mesh.textures.empty(), !e["textured"].get<bool>());

  // Mesh invariants the renderer relies on.
  const Eigen::Index n = static_cast<Eigen::Index>(mod.mesh.positions.size());
  EXPECT_EQ(mod.mesh.normals.size(), mod.mesh.positions.size());
  EXPECT_EQ(mod.mesh.uvs.size(), mod.mesh.positions.size());
  EXPECT_EQ(mod.mesh.colors.size(), mod.mesh.positions.size());
  for (auto i : mod.mesh.indices) ASSERT_LT(static_cast<Eigen::Index>(i), n);
  size_t sub_total = 0;
  for (const auto& sm : mod.mesh.submeshes) {
    sub_total += sm.index_count;
    EXPECT_GE(sm.material, 0);
    EXPECT_LT(sm.material, static_cast<int>(mod.mesh.materials.size()));
  }
  EXPECT_EQ(sub_total, mod.mesh.indices.size());
  for (const auto& nn : mod.mesh.normals) ASSERT_NEAR(nn.norm(), 1.0f, 1e-4f);

  // Symmetries: continuous about Y through the re-centred origin where models.json says so, else none.
  if (e["symmetry_type"] == "continuous") {
    ASSERT_EQ(e["symmetry_axis"], "Y");
    ASSERT_EQ(mod.symmetries.continuous.size(), 1u);
    EXPECT_TRUE(mod.symmetries.discrete.empty());
    EXPECT_LT((mod.symmetries.continuous[0].axis - Eigen::Vector3d::UnitY()).norm(), 1e-12);
    EXPECT_LT(mod.symmetries.continuous[0].offset.norm(), 1e-12);
  } else {
    EXPECT_EQ(e["symmetry_type"], "none");
    EXPECT_TRUE(mod.symmetries.empty());
  }
}

INSTANTIATE_TEST_SUITE_P(Assets, BundledModel, ::testing::ValuesIn(kBundled),
                         [](const ::testing::TestParamInfo<const char*>& i) { return std::string(i.param); });

TEST(BundledAssets, ExpectedSymmetricModels) {
  // The brief: mamadeira and desklamp, continuous about Y.
  for (const char* name : {"mamadeira", "desklamp"}) {
    const auto r = m::loadModel(kAssets + "/models/" + name + "/" + name + ".obj");
    ASSERT_TRUE(r.ok()) << r.error();
    ASSERT_EQ(r->symmetries.continuous.size(), 1u) << name;
    EXPECT_NEAR(r->symmetries.continuous[0].axis.y(), 1.0, 1e-12) << name;
  }
}

TEST(BundledAssets, DeclaredSymmetryHoldsOnTheGeometry) {
  // The declared axis (Y through the re-centred origin) really is an axis of revolution of the vertex set:
  // rotating about it moves the surface far less than rotating about X. For mamadeira the axis is off the
  // OBJ origin (x = -2.79 cm), so this also checks the re-centring moved it.
  for (const char* name : {"mamadeira", "desklamp"}) {
    const auto r = m::loadModel(kAssets + "/models/" + name + "/" + name + ".obj");
    ASSERT_TRUE(r.ok()) << r.error();
    const std::vector<Eigen::Vector3d> pts = r->points();
    g::AddSScorer scorer(pts);
    const auto& sym = r->symmetries.continuous.at(0);
    for (double deg : {90.0, 180.0}) {
      g::Pose about_axis;
      about_axis.R_m2c = g::rotationFromAxisAngle<double>(sym.axis, g::degToRad(deg));
      about_axis.t_m2c = sym.offset - about_axis.R_m2c * sym.offset;
      g::Pose about_x;
      about_x.R_m2c = g::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitX(), g::degToRad(deg));
      const double e_axis = scorer.error(about_axis, g::Pose{}) / r->diameter;
      const double e_x = scorer.error(about_x, g::Pose{}) / r->diameter;
      EXPECT_LT(e_axis, 0.01) << name << " " << deg;
      EXPECT_GT(e_x, 0.03) << name << " " << deg;
      // The same rotation about a parallel axis through the OBJ origin (not re-centred) is clearly worse
      // for mamadeira, whose box centre is 2.8 cm off it.
      if (std::string(name) == "mamadeira") {
        g::Pose off = about_axis;
        off.t_m2c = -r->recentre_offset - off.R_m2c * -r->recentre_offset;
        EXPECT_GT(scorer.error(off, g::Pose{}) / r->diameter, 0.1) << deg;
      }
    }
  }
}

TEST(BundledAssets, UndeclaredModelsAreNotSymmetricAboutY) {
  // The same check tells the non-symmetric models apart: models.json's "none" is not an oversight.
  for (const char* name : {"tetrapak", "woodToy", "kalender"}) {
    const auto r = m::loadModel(kAssets + "/models/" + name + "/" + name + ".obj");
    ASSERT_TRUE(r.ok()) << r.error();
    g::Pose about_y;
    about_y.R_m2c = g::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitY(), g::degToRad(90.0));
    EXPECT_GT(g::addsError(r->points(), about_y, g::Pose{}) / r->diameter, 0.02) << name;
  }
}

TEST(BundledAssets, UnitOverrideScales) {
  const std::string path = kAssets + "/models/woodToy/woodToy.obj";
  const auto cm = m::loadModel(path);
  m::LoadOptions o;
  o.unit = m::Unit::Millimetre;
  const auto mm = m::loadModel(path, o);
  ASSERT_TRUE(cm.ok()) << cm.error();
  ASSERT_TRUE(mm.ok()) << mm.error();
  EXPECT_EQ(mm->unit, m::Unit::Millimetre);
  EXPECT_FALSE(mm->unit_guessed);
  EXPECT_LT((mm->box.size() - 0.1 * cm->box.size()).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_NEAR(mm->diameter, 0.1 * cm->diameter, 1e-8);
  EXPECT_LT((mm->recentre_offset - 0.1 * cm->recentre_offset).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_EQ(mm->mesh.triangleCount(), cm->mesh.triangleCount());
  ASSERT_EQ(mm->mesh.positions.size(), cm->mesh.positions.size());
  for (size_t i = 0; i < mm->mesh.positions.size(); ++i)
    ASSERT_LT((mm->mesh.positions[i] - 0.1f * cm->mesh.positions[i]).norm(), 1e-6f);
  // Metres: x100 relative to cm.
  o.unit = m::Unit::Metre;
  const auto metre = m::loadModel(path, o);
  ASSERT_TRUE(metre.ok());
  EXPECT_NEAR(metre->diameter, 100.0 * cm->diameter, 1e-5);
}

TEST(BundledAssets, NoRecentreKeepsTheFileFrame) {
  const json& e = entryOf("kalender");
  m::LoadOptions o;
  o.recentre = false;
  const auto r = m::loadModel(kAssets + "/" + e["path"].get<std::string>(), o);
  ASSERT_TRUE(r.ok()) << r.error();
  EXPECT_EQ(r->recentre_offset, Eigen::Vector3d::Zero());
  EXPECT_LT((r->box.min - vec3(e["bbox_native"]["min"]) * 0.01).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((r->box.max - vec3(e["bbox_native"]["max"]) * 0.01).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(BundledAssets, WithoutTexturesNotTextured) {
  m::LoadOptions o;
  o.load_textures = false;
  const auto r = m::loadModel(kAssets + "/models/iphone/iphone.obj", o);
  ASSERT_TRUE(r.ok()) << r.error();
  EXPECT_FALSE(r->textured);
  EXPECT_TRUE(r->mesh.textures.empty());
}

TEST(BundledAssets, LoadByNameOrPath) {
  const auto byname = m::loadModelByNameOrPath("desklamp");
  ASSERT_TRUE(byname.ok()) << byname.error();
  EXPECT_EQ(byname->name, "desklamp");
  EXPECT_EQ(byname->mesh.triangleCount(), entryOf("desklamp")["triangles_after_fan"].get<size_t>());
  const auto unknown = m::loadModelByNameOrPath("noSuchObject");
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.error().find("noSuchObject"), std::string::npos);
  EXPECT_NE(unknown.error().find("woodToy"), std::string::npos);  // lists the known names
  expectCleanError(m::loadModelByNameOrPath("/no/such/dir/model.obj"), "/no/such/dir/model.obj");
}

TEST(BundledAssets, ARegistryEntryDeclaresItsMeshEvenWhenItLiesElsewhere) {
  // A second asset folder that points at the bundled mamadeira (continuous about Y beside it) and declares it
  // otherwise: loading through that registry takes the registry's entry, a plain loadModel the file's own.
  TempDir tmp;
  fs::create_directories(tmp.path() / "models");
  const std::string mesh = kAssets + "/models/mamadeira/mamadeira.obj";
  std::ofstream(tmp.path() / "models" / "models.json")
      << json::array({{{"name", "bottle"}, {"path", mesh}, {"symmetry_type", "none"},
                       {"symmetry_hint", {{"type", "discrete"}, {"axis", "X"}, {"order", 2}}}}}).dump();
  auto reg = m::AssetRegistry::open(tmp.path().string());
  ASSERT_TRUE(reg.ok()) << reg.error();
  const m::AssetEntry* e = reg->find("bottle");
  ASSERT_NE(e, nullptr);
  const auto mine = m::loadEntry(*e);
  ASSERT_TRUE(mine.ok()) << mine.error();
  EXPECT_EQ(mine->name, "bottle");
  EXPECT_TRUE(mine->symmetries.empty());
  ASSERT_EQ(mine->symmetry_hint.discrete.size(), 1u);
  EXPECT_NEAR(mine->symmetry_hint.discrete[0].R_m2c(0, 0), 1.0, 1e-12);  // a half turn about X
  EXPECT_NEAR(mine->symmetry_hint.discrete[0].R_m2c(1, 1), -1.0, 1e-12);
  const auto beside = m::loadModel(e->path);
  ASSERT_TRUE(beside.ok()) << beside.error();
  EXPECT_EQ(beside->name, "mamadeira");
  EXPECT_EQ(beside->symmetries.continuous.size(), 1u);
}

// ---------------------------------------------------------------------------------------------------------
// exactDiameter vs brute force
// ---------------------------------------------------------------------------------------------------------

namespace {
double bruteDiameter(const std::vector<Eigen::Vector3d>& pts) {
  double best = 0.0;
  for (size_t i = 0; i < pts.size(); ++i)
    for (size_t j = i + 1; j < pts.size(); ++j) best = std::max(best, (pts[i] - pts[j]).norm());
  return best;
}
}  // namespace

TEST(Diameter, ExactMatchesBruteForce) {
  std::mt19937 gen(7);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  std::normal_distribution<double> N(0.0, 1.0);
  for (int trial = 0; trial < 40; ++trial) {
    const int n = 2 + trial * 37;
    std::vector<Eigen::Vector3d> pts(n);
    const int kind = trial % 5;
    for (auto& p : pts) {
      switch (kind) {
        case 0: p = Eigen::Vector3d(U(gen), U(gen), U(gen)); break;                       // cube
        case 1: p = Eigen::Vector3d(N(gen), N(gen), N(gen)); break;                       // gaussian
        case 2: p = Eigen::Vector3d(N(gen), N(gen), N(gen)).normalized(); break;          // sphere shell
        case 3: p = Eigen::Vector3d(10 * U(gen), 0.5 * U(gen), 0.1 * U(gen)); break;      // elongated
        default: p = Eigen::Vector3d(U(gen), U(gen), 0.0) + Eigen::Vector3d(5, -3, 2); break;  // flat, off-origin
      }
    }
    if (trial % 3 == 0) pts.insert(pts.end(), pts.begin(), pts.begin() + n / 2);  // duplicates
    EXPECT_DOUBLE_EQ(m::exactDiameter(pts), bruteDiameter(pts)) << "trial " << trial << " kind " << kind;
  }
  EXPECT_EQ(m::exactDiameter({}), 0.0);
  EXPECT_EQ(m::exactDiameter({Eigen::Vector3d(1, 2, 3)}), 0.0);
  EXPECT_DOUBLE_EQ(m::exactDiameter({Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(3, 4, 0)}), 5.0);
  EXPECT_DOUBLE_EQ(m::exactDiameter({Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(1, 1, 1)}), 0.0);
}

// ---------------------------------------------------------------------------------------------------------
// Formats written here: glTF, GLB, PLY + BOP models_info.json, STL, OBJ
// ---------------------------------------------------------------------------------------------------------

TEST(Formats, GltfEmbeddedBufferWithNodeTransforms) {
  TempDir dir;
  const std::string p = dir.write(
      "cube.gltf", cubeGltf("data:application/octet-stream;base64," + base64(cubeBuffer()), true).dump(1));
  const auto r = m::loadModel(p);
  ASSERT_TRUE(r.ok()) << r.error();
  expectLoadedGltfCube(r.value());
  EXPECT_EQ(r->name, "cube");
  EXPECT_EQ(r->path, p);
}

TEST(Formats, GltfWithoutSceneVisitsEachNodeOnce) {
  // No "scenes": every root node is drawn once; the child must not also be drawn as a root of its own.
  TempDir dir;
  const std::string p = dir.write(
      "cube.gltf", cubeGltf("data:application/octet-stream;base64," + base64(cubeBuffer()), false).dump(1));
  const auto r = m::loadModel(p);
  ASSERT_TRUE(r.ok()) << r.error();
  expectLoadedGltfCube(r.value());
}

TEST(Formats, Glb) {
  TempDir dir;
  const std::string p = dir.write("cube.glb", glb(cubeGltf("", true), cubeBuffer()));
  const auto r = m::loadModel(p);
  ASSERT_TRUE(r.ok()) << r.error();
  expectLoadedGltfCube(r.value());
}

TEST(Formats, GlbUpperCaseExtension) {
  TempDir dir;
  const std::string p = dir.write("cube.Glb", glb(cubeGltf("", true), cubeBuffer()));
  const auto r = m::loadModel(p);
  ASSERT_TRUE(r.ok()) << r.error();
  expectLoadedGltfCube(r.value());
}

// Signed volume of a mesh by the divergence theorem: the solid's volume when every triangle winds outward, its
// negative when every one winds inward, something between when they disagree.
double signedVolume(const m::Mesh& mesh) {
  double v = 0;
  for (size_t i = 0; i + 2 < mesh.indices.size(); i += 3) {
    const Eigen::Vector3d a = mesh.positions[mesh.indices[i]].cast<double>(), b = mesh.positions[mesh.indices[i + 1]].cast<double>(),
                          c = mesh.positions[mesh.indices[i + 2]].cast<double>();
    v += a.dot(b.cross(c)) / 6.0;
  }
  return v;
}

TEST(Formats, GltfSparseAccessorsAreApplied) {
  TempDir dir;
  // Sparse substitution on top of a buffer view: vertex 7 (the hi corner) moves from z 0.3 to z 0.5.
  std::string buf = cubeBuffer();  // 168 bytes
  append<std::uint8_t>(buf, 7);
  buf += std::string(3, '\0');  // values aligned to 4
  for (float v : {0.1f, 0.2f, 0.5f}) append<float>(buf, v);
  // A POSITION accessor without a buffer view (zeros by the spec) whose sparse values give all 8 corners.
  for (int i = 0; i < 8; ++i) append<std::uint16_t>(buf, static_cast<std::uint16_t>(i));
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d p = corner({0, 0, 0}, {0.1, 0.2, 0.3}, i);
    for (int k = 0; k < 3; ++k) append<float>(buf, static_cast<float>(p[k]));
  }
  ASSERT_EQ(buf.size(), 168u + 16u + 16u + 96u);
  auto doc = [&](bool from_zeros) {
    json j = cubeGltf("data:application/octet-stream;base64," + base64(buf), true);
    j["buffers"][0]["byteLength"] = buf.size();
    j["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", 168}, {"byteLength", 4}});
    j["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", 172}, {"byteLength", 12}});
    j["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", 184}, {"byteLength", 16}});
    j["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", 200}, {"byteLength", 96}});
    json& pos = j["accessors"][0];
    if (from_zeros) {
      pos.erase("bufferView");
      pos["sparse"] = {{"count", 8}, {"indices", {{"bufferView", 4}, {"componentType", 5123}}}, {"values", {{"bufferView", 5}}}};
    } else {
      pos["sparse"] = {{"count", 1}, {"indices", {{"bufferView", 2}, {"componentType", 5121}}}, {"values", {{"bufferView", 3}}}};
      pos["max"] = {0.1, 0.2, 0.5};
    }
    return j.dump();
  };
  const auto zeros = m::loadModel(dir.write("zeros.gltf", doc(true)));
  ASSERT_TRUE(zeros.ok()) << zeros.error();
  expectLoadedGltfCube(zeros.value());
  const auto moved = m::loadModel(dir.write("moved.gltf", doc(false)));
  ASSERT_TRUE(moved.ok()) << moved.error();
  // World box (1, 2, 3)-(1.2, 2.2, 3.5): the child's x scale 2, the parent's translation.
  EXPECT_LT((moved->box.size() - Eigen::Vector3d(0.2, 0.2, 0.5)).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((moved->recentre_offset - Eigen::Vector3d(1.1, 2.1, 3.25)).cwiseAbs().maxCoeff(), 1e-6);
  // A sparse index past the accessor's count is a clean error, not a write past the vertices.
  json bad = json::parse(doc(false));
  buf[168] = 9;
  bad["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64(buf);
  const std::string p = dir.write("badsparse.gltf", bad.dump());
  expectCleanError(loadNoThrow(p), p);
}

TEST(Formats, GltfTriangleStripsAndFansWindLikeTheTriangleList) {
  TempDir dir;
  // The cube's six faces, each quad (a, b, c, d) as one primitive: the list (a b c, a c d), a fan (a b c d) and a
  // strip (b c a d), which the spec's winding rule turns into (b c a) and (c d a).
  std::string buf = cubeBuffer().substr(0, 96);
  for (const auto& q : kQuads)
    for (int idx : {q[0], q[1], q[2], q[3]}) append<std::uint16_t>(buf, static_cast<std::uint16_t>(idx));  // fans
  for (const auto& q : kQuads)
    for (int idx : {q[1], q[2], q[0], q[3]}) append<std::uint16_t>(buf, static_cast<std::uint16_t>(idx));  // strips
  auto doc = [&](int mode) {
    json j = cubeGltf("data:application/octet-stream;base64," + base64(cubeBuffer() + buf.substr(96)), true);
    j["buffers"][0]["byteLength"] = 168 + 96;
    json prims = json::array();
    for (int f = 0; f < 6; ++f) {
      j["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", 168 + (mode == 5 ? 48 : 0) + f * 8}, {"byteLength", 8}});
      j["accessors"].push_back({{"bufferView", j["bufferViews"].size() - 1}, {"componentType", 5123}, {"count", 4}, {"type", "SCALAR"}});
      prims.push_back({{"attributes", {{"POSITION", 0}}}, {"indices", j["accessors"].size() - 1}, {"mode", mode}});
    }
    j["meshes"][0]["primitives"] = prims;
    return j.dump();
  };
  const auto list = m::loadModel(dir.write("list.gltf", cubeGltf("data:application/octet-stream;base64," + base64(cubeBuffer()), true).dump()));
  ASSERT_TRUE(list.ok()) << list.error();
  const double volume = signedVolume(list->mesh);
  ASSERT_NEAR(std::abs(volume), 0.2 * 0.2 * 0.3, 1e-6);  // consistently wound
  for (int mode : {5, 6}) {
    SCOPED_TRACE(mode == 5 ? "strip" : "fan");
    const auto r = m::loadModel(dir.write("mode.gltf", doc(mode)));
    ASSERT_TRUE(r.ok()) << r.error();
    expectLoadedGltfCube(r.value());
    EXPECT_NEAR(signedVolume(r->mesh), volume, 1e-6);  // same winding as the list, face for face
  }
}

TEST(Formats, GltfTexturesSixteenBitGreyAndSpecularGlossiness) {
  TempDir dir;
  // Two UV sets: the material's texture names set 1, whose UVs are all (0.25, 0.75); set 0 is all zeros.
  std::string buf = cubeBuffer();
  for (int i = 0; i < 8; ++i) append<float>(buf, 0.0f), append<float>(buf, 0.0f);
  for (int i = 0; i < 8; ++i) append<float>(buf, 0.25f), append<float>(buf, 0.75f);
  auto png = [](const cv::Mat& img) {
    std::vector<uchar> bytes;
    cv::imencode(".png", img, bytes);
    return "data:image/png;base64," + base64(std::string(bytes.begin(), bytes.end()));
  };
  cv::Mat rgb16(1, 2, CV_16UC3), grey(1, 2, CV_8UC1);
  rgb16.at<cv::Vec<std::uint16_t, 3>>(0, 0) = {0x1234, 0x5678, 0x9abc};  // B, G, R as OpenCV orders them
  rgb16.at<cv::Vec<std::uint16_t, 3>>(0, 1) = {0xffff, 0x00ff, 0x0100};
  grey.at<uchar>(0, 0) = 17;
  grey.at<uchar>(0, 1) = 200;
  json j = cubeGltf("data:application/octet-stream;base64," + base64(buf), true);
  j["buffers"][0]["byteLength"] = buf.size();
  j["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", 168}, {"byteLength", 64}});
  j["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", 232}, {"byteLength", 64}});
  j["accessors"].push_back({{"bufferView", 2}, {"componentType", 5126}, {"count", 8}, {"type", "VEC2"}});
  j["accessors"].push_back({{"bufferView", 3}, {"componentType", 5126}, {"count", 8}, {"type", "VEC2"}});
  j["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = 2;
  j["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"] = 3;
  j["meshes"][0]["primitives"][0]["material"] = 0;
  j["images"] = json::array({{{"uri", png(rgb16)}}, {{"uri", png(grey)}}});
  j["textures"] = json::array({{{"source", 0}}, {{"source", 1}}});
  json metal_rough, spec_gloss;
  metal_rough["pbrMetallicRoughness"]["baseColorTexture"] = {{"index", 0}, {"texCoord", 1}};
  spec_gloss["extensions"]["KHR_materials_pbrSpecularGlossiness"]["diffuseFactor"] = {0.5, 0.25, 0.125, 1.0};
  spec_gloss["extensions"]["KHR_materials_pbrSpecularGlossiness"]["diffuseTexture"]["index"] = 1;
  j["materials"] = json::array({metal_rough, spec_gloss});
  j["extensionsUsed"] = {"KHR_materials_pbrSpecularGlossiness"};
  const auto r = m::loadModel(dir.write("tex.gltf", j.dump()));
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_EQ(r->mesh.textures.size(), 2u);
  // 16 bits per channel scale by 1/257 and round, as OBJ textures (OpenCV decodes both), in R, G, B order:
  // 0x9abc / 257 = 154.1, 0x5678 -> 86.1, 0x1234 -> 18.1; 0x0100 -> 1.0, 0x00ff -> 0.99, 0xffff -> 255.
  EXPECT_EQ(r->mesh.textures[0].rgba, (std::vector<std::uint8_t>{154, 86, 18, 255, 1, 1, 255, 255}));
  ASSERT_FALSE(r->mesh.uvs.empty());
  for (const auto& uv : r->mesh.uvs) EXPECT_EQ(uv, Eigen::Vector2f(0.25f, 0.75f));  // TEXCOORD_1, as the material says
  // KHR_texture_transform: scale (2, 4), a quarter turn, then offset (0.1, 0.2). By hand, for (0.25, 0.75):
  // S -> (0.5, 3); R(pi/2) = [[0, 1], [-1, 0]] -> (3, -0.5); + offset -> (3.1, -0.3).
  j["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"]["KHR_texture_transform"] = {
      {"offset", {0.1, 0.2}}, {"rotation", M_PI / 2}, {"scale", {2.0, 4.0}}};
  const auto tr = m::loadModel(dir.write("transform.gltf", j.dump()));
  ASSERT_TRUE(tr.ok()) << tr.error();
  for (const auto& uv : tr->mesh.uvs) EXPECT_LT((uv - Eigen::Vector2f(3.1f, -0.3f)).norm(), 1e-5) << uv.transpose();
  // Grey fills R, G and B; the specular-glossiness material takes its diffuse colour and texture.
  EXPECT_EQ(r->mesh.textures[1].rgba, (std::vector<std::uint8_t>{17, 17, 17, 255, 200, 200, 200, 255}));
  ASSERT_EQ(r->mesh.materials.size(), 2u);
  EXPECT_EQ(r->mesh.materials[0].texture, 0);
  EXPECT_EQ(r->mesh.materials[1].texture, 1);
  EXPECT_LT((r->mesh.materials[1].diffuse - Eigen::Vector3f(0.5f, 0.25f, 0.125f)).norm(), 1e-6);
}

TEST(Formats, GltfUnitOverride) {
  TempDir dir;
  const std::string p = dir.write(
      "cube.gltf", cubeGltf("data:application/octet-stream;base64," + base64(cubeBuffer()), true).dump());
  m::LoadOptions o;
  o.unit = m::Unit::Centimetre;
  const auto r = m::loadModel(p, o);
  ASSERT_TRUE(r.ok()) << r.error();
  EXPECT_EQ(r->unit, m::Unit::Centimetre);
  EXPECT_NEAR(r->diameter, 0.01 * std::sqrt(0.17), 1e-8);
}

namespace {

// A BOP models folder of two 40 mm cubes from (10, 20, 30) to (50, 60, 70) mm, centre (30, 40, 50):
// object 1 with 90 deg about z through (30, 40) (t = c - R c = (70, 10, 0)) and 180 deg about x through
// (y, z) = (40, 50) (t = (0, 80, 100)); object 2 continuous about z through (30, 40, 0).
void writeSymmetricCubes(const TempDir& dir) {
  dir.write("obj_000001.ply", plyCube({10, 20, 30}, {50, 60, 70}));
  dir.write("obj_000002.ply", plyCube({10, 20, 30}, {50, 60, 70}));
  const json info = {
      {"1", {{"diameter", 69.282},
             {"symmetries_discrete", {{0, -1, 0, 70, 1, 0, 0, 10, 0, 0, 1, 0, 0, 0, 0, 1},
                                      {1, 0, 0, 0, 0, -1, 0, 80, 0, 0, -1, 100, 0, 0, 0, 1}}}}},
      {"2", {{"diameter", 69.282}, {"symmetries_continuous", {{{"axis", {0, 0, 1}}, {"offset", {30, 40, 0}}}}}}}};
  dir.write("models_info.json", info.dump(1));
}

}  // namespace

TEST(Formats, PlyInBopFolderWithSymmetries) {
  TempDir dir;
  writeSymmetricCubes(dir);

  const auto r = m::loadModel(dir.file("obj_000001.ply"));
  ASSERT_TRUE(r.ok()) << r.error();
  EXPECT_EQ(r->unit, m::Unit::Millimetre);
  EXPECT_FALSE(r->unit_guessed);
  EXPECT_EQ(r->mesh.triangleCount(), 12u);
  EXPECT_EQ(r->unique_vertices, 8u);
  EXPECT_LT((r->recentre_offset - Eigen::Vector3d(0.03, 0.04, 0.05)).cwiseAbs().maxCoeff(), 1e-7);
  EXPECT_LT((r->box.size() - Eigen::Vector3d::Constant(0.04)).cwiseAbs().maxCoeff(), 1e-7);
  EXPECT_NEAR(r->diameter, 0.04 * std::sqrt(3.0), 1e-7);
  ASSERT_EQ(r->symmetries.discrete.size(), 2u);
  EXPECT_TRUE(r->symmetries.continuous.empty());
  Eigen::Matrix3d Rz90;
  Rz90 << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  EXPECT_EQ(r->symmetries.discrete[0].R_m2c, Rz90);
  EXPECT_EQ(r->symmetries.discrete[1].R_m2c, Eigen::Matrix3d(Eigen::Vector3d(1, -1, -1).asDiagonal()));
  // Both axes pass through the box centre, which is the re-centred origin: no translation left.
  for (const auto& S : r->symmetries.discrete) EXPECT_LT(S.t_m2c.norm(), 1e-7) << S.t_m2c.transpose();
  // And each maps the loaded cube onto itself.
  const std::vector<Eigen::Vector3d> pts = r->points();
  for (const auto& S : r->symmetries.discrete)
    for (const auto& p : pts) EXPECT_TRUE(containsPoint(pts, S.apply(p), 1e-7)) << p.transpose();

  const auto r2 = m::loadModel(dir.file("obj_000002.ply"));
  ASSERT_TRUE(r2.ok()) << r2.error();
  ASSERT_EQ(r2->symmetries.continuous.size(), 1u);
  const auto& c = r2->symmetries.continuous[0];
  EXPECT_LT((c.axis - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
  // (30, 40, 0) mm is (0, 0, -0.05) m in the re-centred frame: on the z axis through the origin.
  EXPECT_LT((c.offset - Eigen::Vector3d(0, 0, -0.05)).norm(), 1e-7);
}

// LoadOptions::diameter scales about the box centre: in the file's frame (no re-centring) the centre stays put,
// the box shrinks by k about it, and each declared symmetry still maps the scaled cube onto itself.
TEST(Formats, DiameterOptionScalesAboutTheBoxCentre) {
  TempDir dir;
  writeSymmetricCubes(dir);
  m::LoadOptions o;
  o.recentre = false;
  o.diameter = 0.1;
  const auto r = m::loadModel(dir.file("obj_000001.ply"), o);
  ASSERT_TRUE(r.ok()) << r.error();
  const double k = 0.1 / (0.04 * std::sqrt(3.0));  // hand-computed: the 40 mm cube's diameter is 40 sqrt(3) mm
  const Eigen::Vector3d c(0.03, 0.04, 0.05);
  EXPECT_NEAR(r->diameter, 0.1, 1e-7);
  EXPECT_LT((r->box.min - (c - Eigen::Vector3d::Constant(0.02 * k))).cwiseAbs().maxCoeff(), 1e-7);
  EXPECT_LT((r->box.max - (c + Eigen::Vector3d::Constant(0.02 * k))).cwiseAbs().maxCoeff(), 1e-7);
  ASSERT_EQ(r->symmetries.discrete.size(), 2u);
  const std::vector<Eigen::Vector3d> pts = r->points();
  ASSERT_EQ(pts.size(), 8u);
  for (const auto& S : r->symmetries.discrete)
    for (const auto& p : pts) EXPECT_TRUE(containsPoint(pts, S.apply(p), 1e-7)) << p.transpose();
  // The continuous axis still passes through the centre's (x, y).
  const auto r2 = m::loadModel(dir.file("obj_000002.ply"), o);
  ASSERT_TRUE(r2.ok()) << r2.error();
  ASSERT_EQ(r2->symmetries.continuous.size(), 1u);
  const auto& a = r2->symmetries.continuous[0];
  EXPECT_NEAR(a.offset.x(), 0.03, 1e-7);
  EXPECT_NEAR(a.offset.y(), 0.04, 1e-7);
  // Re-centred: every vertex is k times the unscaled one's.
  const auto plain = m::loadModel(dir.file("obj_000001.ply"));
  o.recentre = true;
  const auto scaled = m::loadModel(dir.file("obj_000001.ply"), o);
  ASSERT_TRUE(plain.ok() && scaled.ok());
  ASSERT_EQ(plain->mesh.positions.size(), scaled->mesh.positions.size());
  for (size_t i = 0; i < plain->mesh.positions.size(); ++i)
    EXPECT_LT((scaled->mesh.positions[i].cast<double>() - k * plain->mesh.positions[i].cast<double>()).norm(), 1e-6);
}

TEST(Formats, PlyWithoutMetadataGuessesUnit) {
  TempDir dir;
  const auto r = m::loadModel(dir.write("cube.ply", plyCube({10, 20, 30}, {50, 60, 70})));
  ASSERT_TRUE(r.ok()) << r.error();
  EXPECT_TRUE(r->unit_guessed);
  EXPECT_EQ(r->unit, m::Unit::Millimetre);  // 40 units across: read as mm
  EXPECT_TRUE(r->symmetries.empty());
}

TEST(Formats, AsciiStl) {
  TempDir dir;
  std::ostringstream o;
  o << "solid box\n";
  for (const auto& t : boxTriangles({0, 0, 0}, {4, 6, 3})) {
    o << "facet normal 0 0 0\nouter loop\n";
    for (const auto& v : t) o << "vertex " << v.x() << " " << v.y() << " " << v.z() << "\n";
    o << "endloop\nendfacet\n";
  }
  o << "endsolid box\n";
  const auto r = m::loadModel(dir.write("box.stl", o.str()));
  ASSERT_TRUE(r.ok()) << r.error();
  EXPECT_TRUE(r->unit_guessed);
  EXPECT_EQ(r->unit, m::Unit::Centimetre);  // 6 units across: read as cm
  EXPECT_EQ(r->mesh.triangleCount(), 12u);
  EXPECT_EQ(r->unique_vertices, 8u);  // STL repeats corners per facet; points() keeps each position once
  EXPECT_LT((r->box.size() - Eigen::Vector3d(0.04, 0.06, 0.03)).cwiseAbs().maxCoeff(), 1e-7);
  EXPECT_LT((r->recentre_offset - Eigen::Vector3d(0.02, 0.03, 0.015)).cwiseAbs().maxCoeff(), 1e-7);
  EXPECT_NEAR(r->diameter, std::sqrt(0.04 * 0.04 + 0.06 * 0.06 + 0.03 * 0.03), 1e-7);
}

TEST(Formats, BinaryStl) {
  TempDir dir;
  std::string b(80, ' ');
  b.replace(0, 10, "binary stl");
  const auto tris = boxTriangles({-0.1, 0.0, 0.2}, {0.2, 0.5, 0.3});
  append<std::uint32_t>(b, static_cast<std::uint32_t>(tris.size()));
  for (const auto& t : tris) {
    for (int k = 0; k < 3; ++k) append<float>(b, 0.0f);
    for (const auto& v : t)
      for (int k = 0; k < 3; ++k) append<float>(b, static_cast<float>(v[k]));
    append<std::uint16_t>(b, 0);
  }
  const auto r = m::loadModel(dir.write("box.stl", b));
  ASSERT_TRUE(r.ok()) << r.error();
  EXPECT_EQ(r->unit, m::Unit::Metre);  // 0.5 across: read as m
  EXPECT_EQ(r->mesh.triangleCount(), 12u);
  EXPECT_EQ(r->unique_vertices, 8u);
  EXPECT_LT((r->box.size() - Eigen::Vector3d(0.3, 0.5, 0.1)).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((r->recentre_offset - Eigen::Vector3d(0.05, 0.25, 0.25)).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(Formats, ObjWithTexture) {
  TempDir dir;
  // A 2x1 BMP (written by hand: 24-bit, bottom-up rows padded to 4 bytes).
  std::string bmp = "BM";
  append<std::uint32_t>(bmp, 54 + 8);
  append<std::uint32_t>(bmp, 0);
  append<std::uint32_t>(bmp, 54);
  append<std::uint32_t>(bmp, 40);
  append<std::int32_t>(bmp, 2);
  append<std::int32_t>(bmp, 1);
  append<std::uint16_t>(bmp, 1);
  append<std::uint16_t>(bmp, 24);
  for (int i = 0; i < 6; ++i) append<std::uint32_t>(bmp, 0);
  bmp += std::string("\x00\x00\xff\x00\xff\x00\x00\x00", 8);  // red, green (BGR), 2 pad bytes
  dir.write("tex.bmp", bmp);
  dir.write("cube.mtl", "newmtl m\nKd 1 1 1\nmap_Kd tex.bmp\n");
  const auto r = m::loadModel(dir.write("cube.obj", objCube("cube.mtl", "m")), m::LoadOptions{m::Unit::Metre});
  ASSERT_TRUE(r.ok()) << r.error();
  EXPECT_TRUE(r->textured);
  ASSERT_EQ(r->mesh.textures.size(), 1u);
  const m::Texture& t = r->mesh.textures[0];
  ASSERT_EQ(t.width, 2);
  ASSERT_EQ(t.height, 1);
  EXPECT_EQ(t.rgba, (std::vector<std::uint8_t>{255, 0, 0, 255, 0, 255, 0, 255}));
  EXPECT_EQ(r->mesh.triangleCount(), 12u);
  EXPECT_NEAR(r->diameter, 2.0 * std::sqrt(3.0), 1e-6);
  // Blanks after the file name (as some exporters write them) name the same file.
  dir.write("blanks.mtl", "newmtl m\nKd 1 1 1\nmap_Kd tex.bmp  \t\n");
  const auto b = m::loadModel(dir.write("blanks.obj", objCube("blanks.mtl", "m")), m::LoadOptions{m::Unit::Metre});
  ASSERT_TRUE(b.ok()) << b.error();
  ASSERT_EQ(b->mesh.textures.size(), 1u);
  EXPECT_EQ(b->mesh.textures[0].rgba, t.rgba);
}

// BOP's own model files, as their datasets ship them: binary little-endian PLY with uchar vertex colours
// (LINEMOD, T-LESS) and with a "comment TextureFile" and per-vertex texture_u / texture_v (YCB-V, HOPE).
TEST(Formats, BopBinaryPlyVertexColoursAndTextureFile) {
  TempDir dir;
  const auto header = [](const std::string& comment, const std::string& props) {
    return "ply\nformat binary_little_endian 1.0\n" + comment + "element vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
           "property float nx\nproperty float ny\nproperty float nz\n" + props +
           "element face 2\nproperty list uchar int vertex_indices\nend_header\n";
  };
  const float xy[4][2] = {{0, 0}, {100, 0}, {100, 50}, {0, 50}};  // millimetres, a 100 x 50 quad
  const std::uint8_t rgb[4][3] = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}, {51, 102, 153}};
  const float uv[4][2] = {{0.25f, 0.25f}, {0.75f, 0.25f}, {0.75f, 0.75f}, {0.25f, 0.75f}};
  const auto faces = [](std::string& b) {
    for (const std::array<int, 3> f : {std::array<int, 3>{0, 1, 2}, std::array<int, 3>{0, 2, 3}}) {
      append<std::uint8_t>(b, 3);
      for (int i : f) append<std::int32_t>(b, i);
    }
  };
  std::string coloured = header("", "property uchar red\nproperty uchar green\nproperty uchar blue\n");
  std::string textured = header("comment TextureFile obj_000002.png\n", "property float texture_u\nproperty float texture_v\n");
  for (int v = 0; v < 4; ++v) {
    for (std::string* b : {&coloured, &textured}) {
      for (float c : {xy[v][0], xy[v][1], 0.0f, 0.0f, 0.0f, 1.0f}) append<float>(*b, c);
    }
    for (int c = 0; c < 3; ++c) append<std::uint8_t>(coloured, rgb[v][c]);
    for (int c = 0; c < 2; ++c) append<float>(textured, uv[v][c]);
  }
  faces(coloured);
  faces(textured);
  cv::Mat tex(2, 2, CV_8UC3, cv::Scalar(0, 0, 0));
  tex.at<cv::Vec3b>(0, 0) = {255, 0, 0};  // BGR: blue at the top-left
  ASSERT_TRUE(cv::imwrite(dir.file("obj_000002.png"), tex));

  const auto c = m::loadModel(dir.write("obj_000001.ply", coloured), m::LoadOptions{m::Unit::Millimetre});
  ASSERT_TRUE(c.ok()) << c.error();
  EXPECT_TRUE(c->vertex_colors);
  EXPECT_FALSE(c->textured);
  EXPECT_EQ(c->mesh.triangleCount(), 2u);
  ASSERT_EQ(c->mesh.colors.size(), 4u);
  // Vertex v of the file in a loaded mesh, by position (a loader may reorder them): metres about the box centre.
  const auto find = [&](const m::Mesh& mesh, int v) {
    const Eigen::Vector3f want(xy[v][0] / 1000.0f - 0.05f, xy[v][1] / 1000.0f - 0.025f, 0.0f);
    for (size_t i = 0; i < mesh.positions.size(); ++i)
      if ((mesh.positions[i] - want).norm() < 1e-6f) return static_cast<int>(i);
    return -1;
  };
  for (int v = 0; v < 4; ++v) {
    const int hit = find(c->mesh, v);
    ASSERT_GE(hit, 0) << "vertex " << v;
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(c->mesh.colors[static_cast<size_t>(hit)][k], rgb[v][k] / 255.0f, 1e-6f) << "vertex " << v;
  }

  const auto t = m::loadModel(dir.write("obj_000002.ply", textured), m::LoadOptions{m::Unit::Millimetre});
  ASSERT_TRUE(t.ok()) << t.error();
  EXPECT_TRUE(t->textured);
  ASSERT_EQ(t->mesh.textures.size(), 1u);
  EXPECT_EQ(t->mesh.textures[0].width, 2);
  EXPECT_EQ((std::vector<std::uint8_t>(t->mesh.textures[0].rgba.begin(), t->mesh.textures[0].rgba.begin() + 4)),
            (std::vector<std::uint8_t>{0, 0, 255, 255}));
  ASSERT_EQ(t->mesh.uvs.size(), 4u);
  for (int v = 0; v < 4; ++v) {
    const int hit = find(t->mesh, v);
    ASSERT_GE(hit, 0) << "vertex " << v;
    // Files put uv (0, 0) at the image's bottom-left; the mesh keeps the top-left.
    EXPECT_NEAR(t->mesh.uvs[static_cast<size_t>(hit)].x(), uv[v][0], 1e-6f);
    EXPECT_NEAR(t->mesh.uvs[static_cast<size_t>(hit)].y(), 1.0f - uv[v][1], 1e-6f);
  }
}

// ---------------------------------------------------------------------------------------------------------
// Bad input: a one-line error naming the file, never a crash
// ---------------------------------------------------------------------------------------------------------

TEST(BadFiles, MissingFile) {
  TempDir dir;
  expectCleanError(loadNoThrow(dir.file("nope.obj")), dir.file("nope.obj"));
  expectCleanError(loadNoThrow("/nonexistent/model.obj"), "/nonexistent/model.obj");
}

TEST(BadFiles, Directory) {
  TempDir dir;
  fs::create_directories(dir.file("adir.obj"));
  expectCleanError(loadNoThrow(dir.file("adir.obj")), dir.file("adir.obj"));
  expectCleanError(loadNoThrow(dir.path().string()), dir.path().string());
}

TEST(BadFiles, EmptyFiles) {
  TempDir dir;
  for (const char* name : {"empty.obj", "empty.ply", "empty.stl", "empty.gltf", "empty.glb", "empty.fbx"}) {
    const std::string p = dir.write(name, "");
    expectCleanError(loadNoThrow(p), p);
  }
}

TEST(BadFiles, GarbageBytes) {
  TempDir dir;
  std::mt19937 gen(99);
  std::string junk;
  for (int i = 0; i < 4096; ++i) junk += static_cast<char>(gen() & 0xff);
  for (const char* name : {"junk.obj", "junk.ply", "junk.stl", "junk.gltf", "junk.glb", "junk.xyz", "junk"}) {
    const std::string p = dir.write(name, junk);
    expectCleanError(loadNoThrow(p), p);
  }
  // Plausible headers followed by garbage.
  const std::string ply = dir.write("hdr.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n" + junk);
  expectCleanError(loadNoThrow(ply), ply);
  const std::string glbf = dir.write("hdr.glb", std::string("glTF\x02\0\0\0", 8) + junk);
  expectCleanError(loadNoThrow(glbf), glbf);
  const std::string gl = dir.write("trunc.gltf", "{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [");
  expectCleanError(loadNoThrow(gl), gl);
}

TEST(BadFiles, ObjWithoutFaces) {
  TempDir dir;
  const std::string p = dir.write("nofaces.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n");
  expectCleanError(loadNoThrow(p), p);
  // Only lines and points: no triangles either.
  const std::string q = dir.write("lines.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\nl 2 3\np 1\n");
  expectCleanError(loadNoThrow(q), q);
}

TEST(BadFiles, NonFiniteVertices) {
  TempDir dir;
  const std::string p = dir.write("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
  expectCleanError(loadNoThrow(p), p);
  const std::string q = dir.write("inf.obj", "v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n");
  expectCleanError(loadNoThrow(q), q);
}

TEST(BadFiles, DegenerateMesh) {
  TempDir dir;
  const std::string p = dir.write("point.obj", "v 1 1 1\nv 1 1 1\nv 1 1 1\nf 1 2 3\n");
  expectCleanError(loadNoThrow(p), p);
}

TEST(BadFiles, ObjTextureMissingOrCorrupt) {
  TempDir dir;
  dir.write("missing.mtl", "newmtl m\nKd 1 1 1\nmap_Kd not_there.png\n");
  const std::string p = dir.write("missing_tex.obj", objCube("missing.mtl", "m"));
  expectErrorNaming(loadNoThrow(p), p, "not_there.png");
  // Without textures the same file loads.
  m::LoadOptions no_tex;
  no_tex.load_textures = false;
  const auto r_ok = m::loadModel(p, no_tex);
  ASSERT_TRUE(r_ok.ok()) << r_ok.error();
  EXPECT_FALSE(r_ok->textured);
  EXPECT_TRUE(r_ok->warnings.empty());
  // missing_textures_ok (distractors): the material keeps its diffuse colour, untextured, and one warning names
  // the model, the material and the file; a texture that is there still loads beside it.
  dir.write("two.mtl", "newmtl gone\nKd 0.8 0.1 0.2\nmap_Kd not_there.png\nnewmtl here\nKd 1 1 1\nmap_Kd here.ppm\n");
  dir.write("here.ppm", "P3\n2 2\n255\n10 20 30 10 20 30 10 20 30 10 20 30\n");
  const std::string two = dir.write("two_tex.obj", "mtllib two.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                                                   "usemtl gone\nf 1 2 3\nusemtl here\nf 1 2 4\n");
  expectCleanError(loadNoThrow(two), two);
  m::LoadOptions lenient;
  lenient.missing_textures_ok = true;
  const auto r_lenient = m::loadModel(two, lenient);
  ASSERT_TRUE(r_lenient.ok()) << r_lenient.error();
  ASSERT_EQ(r_lenient->warnings.size(), 1u);
  EXPECT_NE(r_lenient->warnings[0].find(two), std::string::npos) << r_lenient->warnings[0];
  EXPECT_NE(r_lenient->warnings[0].find("'gone'"), std::string::npos) << r_lenient->warnings[0];
  EXPECT_NE(r_lenient->warnings[0].find("not_there.png"), std::string::npos) << r_lenient->warnings[0];
  EXPECT_TRUE(r_lenient->textured);  // the other material's texture
  ASSERT_EQ(r_lenient->mesh.textures.size(), 1u);
  int gone_seen = 0;
  for (const auto& mat : r_lenient->mesh.materials) {
    if (mat.name != "gone") continue;
    ++gone_seen;
    EXPECT_EQ(mat.texture, -1);
    EXPECT_NEAR(mat.diffuse.x(), 0.8f, 1e-6f);
    EXPECT_NEAR(mat.diffuse.y(), 0.1f, 1e-6f);
    EXPECT_NEAR(mat.diffuse.z(), 0.2f, 1e-6f);
  }
  EXPECT_EQ(gone_seen, 1);

  dir.write("bad.png", "\x89PNG\r\n\x1a\nthis is not really a png image at all, just bytes");
  dir.write("corrupt.mtl", "newmtl m\nKd 1 1 1\nmap_Kd bad.png\n");
  const std::string q = dir.write("corrupt_tex.obj", objCube("corrupt.mtl", "m"));
  const auto rq = loadNoThrow(q);
  expectCleanError(rq, q);
  if (!rq.ok()) {
    EXPECT_NE(rq.error().find("bad.png"), std::string::npos) << rq.error();
  }
}

TEST(BadFiles, MtlStatementBeforeAnyNewmtl) {
  // assimp 5.2 dereferences a null material here (found by fuzz_obj_model): each statement kind that it reads
  // into the current material, placed before the first newmtl, is an error naming the MTL and its line.
  TempDir dir;
  for (const std::string stmt : {"map_Kd tex.png", "Kd 1 0 0", "d 0.5", "Ns 10", "illum 2", "bump b.png", "Tr 0.1"}) {
    SCOPED_TRACE(stmt);
    const std::string mtl = dir.write("early.mtl", "# exported\n\n" + stmt + "\nnewmtl m\nKd 1 1 1\n");
    const std::string p = dir.write("early.obj", objCube("early.mtl", "m"));
    const std::string word = stmt.substr(0, stmt.find(' '));
    expectErrorNaming(loadNoThrow(p), mtl, "line 3: '" + word + "' comes before any 'newmtl'");
  }
  // Comments, blank lines and a byte-order mark before newmtl are fine; so is an MTL the OBJ does not name.
  dir.write("fine.mtl", "\xEF\xBB\xBF# exported\n  \n\tnewmtl m\nKd 1 1 1\n");
  const auto ok = m::loadModel(dir.write("fine.obj", objCube("fine.mtl", "m")));
  EXPECT_TRUE(ok.ok()) << ok.error();
  dir.write("unused.mtl", "Kd 1 0 0\n");
  const auto unused = m::loadModel(dir.write("other.obj", objCube("fine.mtl", "m")));
  EXPECT_TRUE(unused.ok()) << unused.error();
}

TEST(BadFiles, GltfStructuralErrors) {
  TempDir dir;
  const std::string uri = "data:application/octet-stream;base64," + base64(cubeBuffer());
  {  // index beyond the vertex count
    SCOPED_TRACE("index beyond the vertex count");
    std::string buf = cubeBuffer();
    const std::uint16_t bad = 99;
    std::memcpy(&buf[96], &bad, 2);
    const std::string p = dir.write("badindex.gltf", cubeGltf("data:application/octet-stream;base64," + base64(buf), true).dump());
    // Refused before anything reads vertex 99 (normals are computed from the indices; ASan saw the overrun).
    expectErrorNaming(loadNoThrow(p), p, "index 99 beyond its primitive's");
  }
  {  // accessor reaching past the end of its buffer
    SCOPED_TRACE("accessor reaching past the end of its buffer");
    json j = cubeGltf(uri, true);
    j["accessors"][0]["count"] = 800;
    const std::string p = dir.write("overrun.gltf", j.dump());
    expectCleanError(loadNoThrow(p), p);
  }
  {  // default scene that does not exist
    SCOPED_TRACE("default scene that does not exist");
    json j = cubeGltf(uri, true);
    j["scene"] = 7;
    const std::string p = dir.write("badscene.gltf", j.dump());
    expectCleanError(loadNoThrow(p), p);
  }
  {  // node referencing itself
    SCOPED_TRACE("node referencing itself");
    json j = cubeGltf(uri, true);
    j["nodes"][1]["children"] = {1};
    const std::string p = dir.write("cycle.gltf", j.dump());
    expectCleanError(loadNoThrow(p), p);
  }
  {  // compressed geometry that nothing here decodes: the error names the extension
    SCOPED_TRACE("KHR_draco_mesh_compression required");
    json j = cubeGltf(uri, true);
    j["extensionsUsed"] = {"KHR_draco_mesh_compression"};
    j["extensionsRequired"] = {"KHR_draco_mesh_compression"};
    const std::string p = dir.write("draco.gltf", j.dump());
    expectErrorNaming(loadNoThrow(p), p, "KHR_draco_mesh_compression");
  }
  {  // counts that would overflow or allocate without bound: refused before anything is allocated or read
    SCOPED_TRACE("huge accessor counts");
    for (const std::uint64_t count : {std::uint64_t{1} << 40, (std::uint64_t{1} << 63) / 3 + 1}) {
      json j = cubeGltf(uri, true);
      j["accessors"][0]["count"] = count;
      const std::string p = dir.write("huge.gltf", j.dump());
      expectCleanError(loadNoThrow(p), p);
      j = cubeGltf(uri, true);
      j["accessors"][0].erase("bufferView");  // zeros by the spec: no buffer to bound them
      j["accessors"][0]["count"] = count;
      const std::string q = dir.write("huge_zeros.gltf", j.dump());
      expectCleanError(loadNoThrow(q), q);
    }
  }
  {  // a signed index type (5120, BYTE): indices are unsigned by the spec
    SCOPED_TRACE("signed index type");
    json j = cubeGltf(uri, true);
    j["accessors"][1]["componentType"] = 5120;
    const std::string p = dir.write("signed.gltf", j.dump());
    expectCleanError(loadNoThrow(p), p);
  }
  {  // a texture that does not decode: named, with its MIME type; a required WebP extension is named too
    SCOPED_TRACE("undecodable texture");
    json j = cubeGltf(uri, true);
    j["images"] = json::array({{{"uri", "data:image/png;base64," + base64("not a png at all")}}});
    j["textures"] = json::array({{{"source", 0}}});
    j["materials"] = json::array({{{"pbrMetallicRoughness", {{"baseColorTexture", {{"index", 0}}}}}}});
    j["meshes"][0]["primitives"][0]["material"] = 0;
    const std::string p = dir.write("badtex.gltf", j.dump());
    expectErrorNaming(loadNoThrow(p), p, "texture image 0 cannot be decoded");
    j["extensionsUsed"] = {"EXT_texture_webp"};
    j["extensionsRequired"] = {"EXT_texture_webp"};
    const std::string q = dir.write("webp.gltf", j.dump());
    expectErrorNaming(loadNoThrow(q), q, "EXT_texture_webp");
  }
  {  // buffer file that is not there
    SCOPED_TRACE("buffer file that is not there");
    const std::string p = dir.write("nobuf.gltf", cubeGltf("cube.bin", true).dump());
    expectCleanError(loadNoThrow(p), p);
  }
}

// ------------------------------------------------------------------------------------------- primitives

// Each primitive is a closed surface with outward normals: the divergence theorem over its triangles (each
// oriented by its vertex normals) gives the shape's analytic volume, which a missing face or an inward normal
// would change. Its box is exactly the requested one and its diameter the hand-computed one.
TEST(Primitives, ClosedOutwardAndTheAnalyticVolumeBoxAndDiameter) {
  const Eigen::Vector3d size(0.10, 0.06, 0.04);
  const double hx = size.x() / 2, hy = size.y() / 2, hz = size.z() / 2, pi = M_PI;
  struct Want {
    m::Primitive shape;
    double volume, diameter, tol;  // tol: relative, for a tessellation with 64 segments
  };
  const std::vector<Want> wants = {
      {m::Primitive::Box, 8 * hx * hy * hz, size.norm(), 1e-6},
      {m::Primitive::Cylinder, pi * hx * hz * 2 * hy, std::hypot(2 * hx, 2 * hy), 0.01},
      {m::Primitive::Cone, pi * hx * hz * 2 * hy / 3, 0, 0.01},  // diameter below
      {m::Primitive::Ellipsoid, 4.0 / 3 * pi * hx * hy * hz, 2 * hx, 0.01},
  };
  for (const auto& w : wants) {
    SCOPED_TRACE(m::primitiveName(w.shape));
    const m::Model model = m::makePrimitive(w.shape, size, {}, /*segments=*/64);
    const m::Mesh& mesh = model.mesh;
    ASSERT_EQ(mesh.indices.size() % 3, 0u);
    ASSERT_GT(mesh.indices.size(), 0u);
    ASSERT_EQ(mesh.normals.size(), mesh.positions.size());
    ASSERT_EQ(mesh.uvs.size(), mesh.positions.size());
    for (auto i : mesh.indices) ASSERT_LT(i, mesh.positions.size());
    EXPECT_LT((model.box.min + size / 2).norm(), 1e-12);
    EXPECT_LT((model.box.max - size / 2).norm(), 1e-12);
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e9), hi = -lo;
    for (size_t v = 0; v < mesh.positions.size(); ++v) {
      const Eigen::Vector3d p = mesh.positions[v].cast<double>();
      lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
      EXPECT_NEAR(mesh.normals[v].norm(), 1.0, 1e-5);
      EXPECT_GE(mesh.normals[v].cast<double>().dot(p), -1e-9) << "inward normal at vertex " << v;  // convex, centred
      EXPECT_TRUE(mesh.uvs[v].x() >= 0 && mesh.uvs[v].x() <= 1 && mesh.uvs[v].y() >= 0 && mesh.uvs[v].y() <= 1);
    }
    EXPECT_LT((lo + size / 2).norm(), 1e-6) << "the vertices do not reach the box";
    EXPECT_LT((hi - size / 2).norm(), 1e-6);
    double volume = 0;
    for (size_t t = 0; t < mesh.indices.size(); t += 3) {
      const Eigen::Vector3d p0 = mesh.positions[mesh.indices[t]].cast<double>(), p1 = mesh.positions[mesh.indices[t + 1]].cast<double>(),
                            p2 = mesh.positions[mesh.indices[t + 2]].cast<double>();
      Eigen::Vector3d n = (p1 - p0).cross(p2 - p0);
      const Eigen::Vector3f nv = mesh.normals[mesh.indices[t]] + mesh.normals[mesh.indices[t + 1]] + mesh.normals[mesh.indices[t + 2]];
      if (n.dot(nv.cast<double>()) < 0) n = -n;
      volume += p0.dot(n) / 6;
    }
    EXPECT_NEAR(volume, w.volume, w.tol * w.volume);
    // Cone: the apex to the far rim, or across the base, whichever is longer.
    const double diameter = w.shape == m::Primitive::Cone ? std::max(std::hypot(hx, 2 * hy), 2 * hx) : w.diameter;
    EXPECT_NEAR(model.diameter, diameter, w.tol * diameter);
    EXPECT_FALSE(model.textured);
  }
  m::Texture tex;
  tex.width = tex.height = 2;
  tex.rgba.assign(16, 200);
  const m::Model textured = m::makePrimitive(m::Primitive::Cylinder, size, tex);
  EXPECT_TRUE(textured.textured);
  ASSERT_EQ(textured.mesh.textures.size(), 1u);
  EXPECT_EQ(textured.mesh.materials.at(0).texture, 0);
}

// ---------------------------------------------------------------------------------------------------------
// `info --symmetry`'s measurement (model::findSymmetries), against shapes whose symmetries are known by
// construction and the bundled models' catalogue.

namespace {

// A box whose +z face carries a texture with no symmetry (a dark corner square and a gradient) and whose other
// faces are plain: the geometry is 2-fold about each axis, the texture breaks every turn.
m::Model boxWithOneTexturedFace(const Eigen::Vector3d& size) {
  m::Model box = m::makePrimitive(m::Primitive::Box, size);
  m::Texture tex;
  tex.width = tex.height = 64;
  tex.rgba.resize(64 * 64 * 4);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) {
      const bool corner = x < 24 && y < 24;
      std::uint8_t* p = &tex.rgba[4 * (y * 64 + x)];
      p[0] = corner ? 10 : static_cast<std::uint8_t>(60 + 3 * x);
      p[1] = corner ? 10 : static_cast<std::uint8_t>(240 - 3 * y);
      p[2] = corner ? 10 : 120;
      p[3] = 255;
    }
  box.mesh.textures.push_back(tex);
  m::Material printed = box.mesh.materials.at(0);
  printed.texture = static_cast<int>(box.mesh.textures.size()) - 1;
  box.mesh.materials.push_back(printed);
  // Triangles of the +z face move to their own run with the printed material.
  std::vector<std::uint32_t> plain, face;
  for (size_t t = 0; t + 2 < box.mesh.indices.size(); t += 3) {
    const auto& P = box.mesh.positions;
    const std::uint32_t* i = &box.mesh.indices[t];
    const Eigen::Vector3f n = (P[i[1]] - P[i[0]]).cross(P[i[2]] - P[i[0]]);
    (n.normalized().z() > 0.99f ? face : plain).insert((n.normalized().z() > 0.99f ? face : plain).end(), i, i + 3);
  }
  EXPECT_FALSE(face.empty());
  box.mesh.indices = plain;
  box.mesh.indices.insert(box.mesh.indices.end(), face.begin(), face.end());
  box.mesh.submeshes = {{0, static_cast<std::uint32_t>(plain.size()), 0},
                        {static_cast<std::uint32_t>(plain.size()), static_cast<std::uint32_t>(face.size()), 1}};
  box.textured = true;
  return box;
}

bool hasAxis(const std::vector<m::AxisSymmetry>& v, char axis, bool continuous, int order) {
  for (const auto& s : v)
    if (s.axis == axis && s.continuous == continuous && (continuous || s.order == order)) return true;
  return false;
}

}  // namespace

TEST(SymmetryFinder, MamadeiraIsContinuousAboutY) {
  const auto r = m::loadModel(kAssets + "/models/mamadeira/mamadeira.obj");
  ASSERT_TRUE(r.ok()) << r.error();
  const m::SymmetryReport rep = m::findSymmetries(r.value());
  ASSERT_EQ(rep.exact.size(), 1u) << rep.models_json;
  EXPECT_TRUE(hasAxis(rep.exact, 'Y', true, 0)) << rep.models_json;
  EXPECT_EQ(rep.models_json, "\"symmetry_type\": \"continuous\", \"symmetry_axis\": \"Y\"");
  // What the catalogue declares is what was measured.
  EXPECT_TRUE(hasAxis(rep.exact, 'Y', true, 0) && r->symmetries.continuous.size() == 1);
}

TEST(SymmetryFinder, PlainBoxHasItsThreeHalfTurnsAndACubeItsQuarterTurns) {
  const m::Model box = m::makePrimitive(m::Primitive::Box, Eigen::Vector3d(0.10, 0.06, 0.03));
  const m::SymmetryReport rep = m::findSymmetries(box);
  EXPECT_EQ(rep.exact.size(), 3u) << rep.models_json;
  for (char a : {'X', 'Y', 'Z'}) EXPECT_TRUE(hasAxis(rep.exact, a, false, 2)) << a << ": " << rep.models_json;
  EXPECT_EQ(rep.models_json, "\"symmetry_type\": \"discrete\", \"symmetry_axis\": \"XYZ\", \"symmetry_order\": 2");
  // A quarter turn of a 10 x 6 cm face is no symmetry at all: far from both thresholds.
  for (const auto& t : rep.turns) {
    if (std::abs(t.angle_deg - 90) < 1e-9) {
      EXPECT_EQ(t.verdict, m::SymmetryVerdict::None) << t.axis;
    }
  }
  const m::SymmetryReport cube = m::findSymmetries(m::makePrimitive(m::Primitive::Box, Eigen::Vector3d(0.05, 0.05, 0.05)));
  for (char a : {'X', 'Y', 'Z'}) EXPECT_TRUE(hasAxis(cube.exact, a, false, 4)) << a << ": " << cube.models_json;
  // A square prism: 4-fold about its long axis, half turns about the others, one order per axis.
  const m::SymmetryReport prism = m::findSymmetries(m::makePrimitive(m::Primitive::Box, Eigen::Vector3d(0.04, 0.04, 0.12)));
  EXPECT_EQ(prism.models_json, "\"symmetry_type\": \"discrete\", \"symmetry_axis\": \"XYZ\", \"symmetry_order\": [2, 2, 4]");
}

TEST(SymmetryFinder, ATextureOnOneFaceBreaksEveryTurn) {
  const m::Model box = boxWithOneTexturedFace(Eigen::Vector3d(0.10, 0.06, 0.03));
  const m::SymmetryReport rep = m::findSymmetries(box);
  EXPECT_TRUE(rep.exact.empty()) << rep.models_json;
  EXPECT_EQ(rep.models_json.rfind("\"symmetry_type\": \"none\"", 0), 0u) << rep.models_json;
  // The geometry alone would say otherwise: the same box, untextured, keeps its half turns (above).
  double half_turn_shape = 1;
  for (const auto& t : rep.turns)
    if (t.axis == 'Z' && std::abs(t.angle_deg - 180) < 1e-9) half_turn_shape = t.geometry;
  EXPECT_LT(half_turn_shape, 0.002);
}

TEST(SymmetryFinder, WoodToyHasNoExactSymmetryAndTetrapaksLabelKeepsOnlyAHint) {
  const auto wood = m::loadModel(kAssets + "/models/woodToy/woodToy.obj");
  ASSERT_TRUE(wood.ok()) << wood.error();
  const m::SymmetryReport w = m::findSymmetries(wood.value());
  EXPECT_TRUE(w.exact.empty()) << w.models_json;
  EXPECT_FALSE(hasAxis(w.near, 'X', false, 2) || hasAxis(w.near, 'Z', false, 2)) << w.models_json;
  // The carton's shape is 2-fold about Y (0.07% of the diameter) but its printed label is not quite: a hint.
  const auto pak = m::loadModel(kAssets + "/models/tetrapak/tetrapak.obj");
  ASSERT_TRUE(pak.ok()) << pak.error();
  const m::SymmetryReport t = m::findSymmetries(pak.value());
  EXPECT_TRUE(t.exact.empty()) << t.models_json;
  EXPECT_TRUE(hasAxis(t.near, 'Y', false, 2)) << t.models_json;
}

// A catalogue entry marked "textured": false (a package whose MTL names texture files it lacks, docs/assets.md)
// loads in its material colours with one warning, as any use of it would; unmarked, the same mesh is an error
// naming the file.
TEST(BundledAssets, AnEntryMarkedUntexturedLoadsWithoutTheFilesItsMtlNames) {
  TempDir dir;
  const fs::path root = dir.path();
  fs::create_directories(root / "models");
  std::ofstream(root / "models" / "pen.mtl") << "newmtl body\nKd 0.6 0.8 0.0\nmap_Kd back.png\n";
  std::ofstream(root / "models" / "pen.obj") << objCube("pen.mtl", "body");
  auto write_json = [&](const char* textured) {
    std::ofstream(root / "models" / "models.json")
        << "[{\"name\": \"pen\", \"path\": \"models/pen.obj\", \"native_unit\": \"cm\"" << textured << "}]";
  };
  write_json(", \"textured\": false");
  auto reg = m::AssetRegistry::open(root.string());
  ASSERT_TRUE(reg.ok()) << reg.error();
  const auto pen = m::loadEntry(*reg->find("pen"), m::LoadOptions{});
  ASSERT_TRUE(pen.ok()) << pen.error();
  EXPECT_FALSE(pen->textured);
  ASSERT_EQ(pen->warnings.size(), 1u);
  EXPECT_NE(pen->warnings[0].find("back.png"), std::string::npos) << pen->warnings[0];
  const auto body = std::find_if(pen->mesh.materials.begin(), pen->mesh.materials.end(), [](const auto& mat) { return mat.name == "body"; });
  ASSERT_NE(body, pen->mesh.materials.end());
  EXPECT_EQ(body->texture, -1);
  EXPECT_NEAR(body->diffuse.y(), 0.8f, 1e-6f);  // the MTL's Kd
  write_json("");
  auto reg_plain = m::AssetRegistry::open(root.string());
  ASSERT_TRUE(reg_plain.ok()) << reg_plain.error();
  const auto strict = m::loadEntry(*reg_plain->find("pen"), m::LoadOptions{});
  ASSERT_FALSE(strict.ok());
  EXPECT_NE(strict.error().find("back.png"), std::string::npos) << strict.error();
  EXPECT_NE(strict.error().find("texture file not found"), std::string::npos) << strict.error();
}

// models.json may give one order per axis (a square prism: half turns about x and y, quarter turns about z):
// the group they generate has 8 members (7 besides the identity); a list of the wrong length is an error
// naming the model.
TEST(BundledAssets, DiscreteSymmetryTakesOneOrderPerAxis) {
  TempDir dir;
  const fs::path root = dir.path();
  fs::create_directories(root / "models");
  std::ofstream(root / "models" / "prism.obj") << "v -1 -1 -3\nv 1 -1 -3\nv 1 1 -3\nv -1 1 -3\nv -1 -1 3\nv 1 -1 3\nv 1 1 3\nv -1 1 3\n"
                                                  "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";
  std::ofstream(root / "models" / "models.json")
      << R"([{"name": "prism", "path": "models/prism.obj", "native_unit": "cm", "symmetry_type": "discrete", "symmetry_axis": "XYZ", "symmetry_order": [2, 2, 4]}])";
  auto reg = m::AssetRegistry::open(root.string());
  ASSERT_TRUE(reg.ok()) << reg.error();
  const g::Symmetries s = m::symmetriesOf(*reg->find("prism"));
  EXPECT_EQ(s.discrete.size(), 7u);
  int quarter_turns = 0;
  for (const auto& d : s.discrete) quarter_turns += std::abs(d.R_m2c.trace() - 1.0) < 1e-9;  // trace 1 + 2 cos 90
  EXPECT_EQ(quarter_turns, 2);  // +-90 about z
  std::ofstream(root / "models" / "models.json")
      << R"([{"name": "prism", "path": "models/prism.obj", "native_unit": "cm", "symmetry_type": "discrete", "symmetry_axis": "XYZ", "symmetry_order": [2, 4]}])";
  auto bad = m::AssetRegistry::open(root.string());
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().find("model 'prism': discrete symmetry needs symmetry_order"), std::string::npos) << bad.error();
}
