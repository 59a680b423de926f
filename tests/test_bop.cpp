// BOP reader and check-labels on a small dataset built here, by hand, the way bop_toolkit lays one out:
// the reader gives back the numbers written (mm -> m), bad files give one-line errors naming the file, and
// check-labels passes on the clean set and fails when the poses move by 5 mm, turn by 2 degrees, or are
// written in metres.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Geometry>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <csignal>
#include <thread>
#include <sys/wait.h>
#include <unistd.h>

#include "temp_dir.hpp"
#include "yk6d/core/atomic_file.hpp"
#include "yk6d/core/file_lock.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/bop_source.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/generator/check_labels.hpp"
#include "yk6d/geometry/keypoints.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/model/model.hpp"
#include "yk6d/renderer/renderer.hpp"

using namespace yk6d;
using generator::bop::ImageGt;
using geometry::PinholeCamera;
using geometry::Pose;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr int kWidth = 320, kHeight = 240;
constexpr double kDepthScale = 0.1;            // mm per depth PNG unit, as our writer
constexpr double kKeypointOcclusionTol = 0.010;  // metres, the writer's default

// ---------------------------------------------------------------------------------------------- models

// Union of axis-aligned boxes (mm), re-centred on its 3D box as BOP models are.
struct Shape {
  std::vector<Eigen::Vector3d> vertices;  // mm
  std::vector<std::array<int, 3>> faces;
};

Shape boxes(const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>>& parts) {
  Shape s;
  for (const auto& [lo, hi] : parts) {
    const int base = static_cast<int>(s.vertices.size());
    for (int i = 0; i < 8; ++i)
      s.vertices.emplace_back(i & 1 ? hi.x() : lo.x(), i & 2 ? hi.y() : lo.y(), i & 4 ? hi.z() : lo.z());
    const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    for (const auto& q : quads) {
      s.faces.push_back({base + q[0], base + q[1], base + q[2]});
      s.faces.push_back({base + q[0], base + q[2], base + q[3]});
    }
  }
  Eigen::Vector3d mn = s.vertices[0], mx = s.vertices[0];
  for (const auto& v : s.vertices) {
    mn = mn.cwiseMin(v);
    mx = mx.cwiseMax(v);
  }
  for (auto& v : s.vertices) v -= 0.5 * (mn + mx);
  return s;
}

// Object 1: a bar with a block on one end (no symmetry; its length makes small turns show in the mask).
Shape barShape() { return boxes({{{0, 0, 0}, {120, 16, 24}}, {{90, 16, 0}, {120, 40, 24}}}); }
// Object 2: a square plate with a centred post (4-fold symmetric about z).
Shape plateShape() { return boxes({{{0, 0, 0}, {50, 50, 10}}, {{20, 20, 10}, {30, 30, 50}}}); }

void writePly(const fs::path& p, const Shape& s) {
  std::ofstream out(p);
  out << "ply\nformat ascii 1.0\nelement vertex " << s.vertices.size()
      << "\nproperty float x\nproperty float y\nproperty float z\nelement face " << s.faces.size()
      << "\nproperty list uchar int vertex_indices\nend_header\n";
  for (const auto& v : s.vertices) out << v.x() << " " << v.y() << " " << v.z() << "\n";
  for (const auto& f : s.faces) out << "3 " << f[0] << " " << f[1] << " " << f[2] << "\n";
}

json modelInfo(const Shape& s) {
  Eigen::Vector3d mn = s.vertices[0], mx = s.vertices[0];
  double diameter = 0;
  for (const auto& a : s.vertices) {
    mn = mn.cwiseMin(a);
    mx = mx.cwiseMax(a);
    for (const auto& b : s.vertices) diameter = std::max(diameter, (a - b).norm());
  }
  return {{"diameter", diameter}, {"min_x", mn.x()}, {"min_y", mn.y()}, {"min_z", mn.z()},
          {"size_x", mx.x() - mn.x()}, {"size_y", mx.y() - mn.y()}, {"size_z", mx.z() - mn.z()}};
}

// ---------------------------------------------------------------------------------------------- scenes

struct Inst {
  int obj_id;
  Pose pose;  // metres
};

struct Image {
  int im_id;
  PinholeCamera cam;
  std::vector<Inst> gt;
  std::vector<Inst> distractors;  // rendered, not labelled
};

Pose pose(double angle, Eigen::Vector3d axis, Eigen::Vector3d t_m) {
  Pose p;
  p.R_m2c = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  p.t_m2c = t_m;
  return p;
}

PinholeCamera camera(int i) {
  return PinholeCamera::fromIntrinsics(380.0 + 10 * i, 382.0 + 10 * i, 159.5 + 2 * i, 119.5 - i, kWidth, kHeight);
}

// Scene 0: our full layout (rgb PNG, depth, scene_gt_info, scene_gt_kp), with mutual occlusion, unlabelled
// occluders (one far in front, one touching) and an object crossing the image border. Scene 1: LINEMOD-like
// (gray JPEG, no depth, neither scene_gt_info.json nor scene_gt_kp.json, im_ids 3 and 10).
std::vector<Image> scene0() {
  return {
      {0, camera(0),
       {{1, pose(0.4, {0.2, 1, 0.3}, {-0.02, 0.01, 0.40})}, {2, pose(0.9, {1, 0.3, 0.1}, {0.04, -0.01, 0.47})}},
       {}},
      {1, camera(1),
       {{1, pose(-0.6, {0.5, 0.2, 1}, {0.0, 0.0, 0.42})}, {2, pose(0.3, {0, 1, 1}, {-0.06, 0.05, 0.50})}},
       {{2, pose(1.1, {1, 0, 0.2}, {0.025, -0.005, 0.30})}}},
      {2, camera(2),
       {{1, pose(1.2, {0.1, 0.2, 1}, {-0.17, 0.02, 0.40})}, {2, pose(-0.4, {1, -1, 0}, {0.05, 0.03, 0.38})}},
       {}},
      // The bar faces the camera (front face at z = 388 mm); an unlabelled plate lies 2 mm in front of it, post
      // towards the camera, so the plate's face is 12 mm nearer than the bar: inside BOP's 15 mm tolerance.
      {3, camera(5), {{1, pose(0.0, {1, 0, 0}, {0.0, 0.0, 0.40})}},
       {{2, pose(geometry::kPi, {1, 0, 0}, {0.04, 0.01, 0.361})}}},
  };
}

std::vector<Image> scene1() {
  return {
      {3, camera(3), {{1, pose(0.7, {0.3, 0.4, 1}, {0.01, -0.02, 0.45})}}, {}},
      {10, camera(4),
       {{2, pose(0.5, {1, 1, 0}, {-0.04, 0.02, 0.40})}, {1, pose(-1.0, {0.2, 0.1, 1}, {0.04, 0.04, 0.50})}},
       {}},
  };
}

json matJson(const Eigen::Matrix3d& M) {
  json j = json::array();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) j.push_back(M(r, c));
  return j;
}

json tJson(const Eigen::Vector3d& t_m) { return {t_m.x() * 1e3, t_m.y() * 1e3, t_m.z() * 1e3}; }

void writeJson(const fs::path& p, const json& j) {
  std::ofstream out(p);
  out << j.dump(1);
}

json readJson(const fs::path& p) {
  std::ifstream in(p);
  return json::parse(in);
}

json boxJson(const cv::Mat& mask) {
  // bop_toolkit's calc_2d_bbox: w = x_max - x_min over the pixels, one less than cv::Rect's width.
  const cv::Rect r = cv::boundingRect(mask);
  return r.width > 0 ? json{r.x, r.y, r.width - 1, r.height - 1} : json{-1, -1, -1, -1};
}

struct Built {
  fs::path root;
  std::map<int, model::Model> models;  // as check-labels and bop_toolkit read them: the PLY's frame, mm -> m
  std::map<int, std::vector<Image>> scenes;  // scene_id -> images
};

// Renders one scene and writes its BOP files. Masks come from the renderer directly: each instance alone
// (amodal) and everything together, distractors included, by instance id (visible). scene_gt_info.json as
// bop_toolkit's calc_gt_info computes it: each instance alone on a canvas 3x the image (the image in the
// middle), so that px_count_all, visib_fract and bbox_obj cover the silhouette beyond the border too.
void writeScene(renderer::Renderer& r, const std::map<int, renderer::MeshHandle>& meshes,
                const std::map<int, model::Model>& models, const fs::path& dir, const std::vector<Image>& images,
                bool full) {
  fs::create_directories(dir / "mask");
  fs::create_directories(dir / "mask_visib");
  fs::create_directories(dir / (full ? "rgb" : "gray"));
  if (full) fs::create_directories(dir / "depth");
  json gt = json::object(), cam = json::object(), info = json::object(), kp = json::object();
  for (const Image& im : images) {
    std::vector<renderer::Frame> frames;
    renderer::Frame all;
    all.camera = im.cam;
    all.lights.push_back(renderer::Light{});
    std::uint16_t id = 1;
    for (const Inst& g : im.gt) {
      renderer::Instance inst;
      inst.mesh = meshes.at(g.obj_id);
      inst.pose = g.pose;
      inst.id = id++;
      all.instances.push_back(inst);
      renderer::Frame alone = all;
      alone.instances = {inst};
      frames.push_back(alone);
    }
    for (const Inst& d : im.distractors) {
      renderer::Instance inst;
      inst.mesh = meshes.at(d.obj_id);
      inst.pose = d.pose;
      inst.id = 100;
      all.instances.push_back(inst);
    }
    frames.push_back(all);
    const std::size_t n = im.gt.size();
    for (std::size_t k = 0; k < n; ++k) {
      renderer::Frame wide = frames[k];
      wide.camera.K(0, 2) += kWidth;
      wide.camera.K(1, 2) += kHeight;
      wide.camera.width = 3 * kWidth;
      wide.camera.height = 3 * kHeight;
      frames.push_back(wide);
    }
    const std::vector<renderer::FrameResult> res = r.render(frames).take();
    const renderer::FrameResult& full_res = res[n];
    const cv::Mat ids_all(kHeight, kWidth, CV_16U, const_cast<std::uint16_t*>(full_res.ids.data()));
    const cv::Mat depth_all(kHeight, kWidth, CV_32F, const_cast<float*>(full_res.depth.data()));
    const cv::Mat rgba(kHeight, kWidth, CV_8UC4, const_cast<std::uint8_t*>(full_res.rgba.data()));
    const std::string stem = generator::bop::imageStem(im.im_id);
    cv::Mat bgr, grey;
    cv::cvtColor(rgba, bgr, cv::COLOR_RGBA2BGR);
    if (full) {
      ASSERT_TRUE(cv::imwrite((dir / "rgb" / (stem + ".png")).string(), bgr));
      cv::Mat depth_png;
      depth_all.convertTo(depth_png, CV_16U, 1e3 / kDepthScale);  // metres -> 0.1 mm units
      ASSERT_TRUE(cv::imwrite((dir / "depth" / (stem + ".png")).string(), depth_png));
    } else {
      cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
      ASSERT_TRUE(cv::imwrite((dir / "gray" / (stem + ".jpg")).string(), grey));
    }

    const std::string key = std::to_string(im.im_id);
    cam[key] = {{"cam_K", matJson(im.cam.K)}, {"depth_scale", kDepthScale}};
    gt[key] = json::array();
    info[key] = json::array();
    kp[key] = json::array();
    for (std::size_t k = 0; k < im.gt.size(); ++k) {
      const Inst& g = im.gt[k];
      gt[key].push_back({{"cam_R_m2c", matJson(g.pose.R_m2c)}, {"cam_t_m2c", tJson(g.pose.t_m2c)}, {"obj_id", g.obj_id}});
      const cv::Mat ids_alone(kHeight, kWidth, CV_16U, const_cast<std::uint16_t*>(res[k].ids.data()));
      const cv::Mat mask = ids_alone != 0;
      const cv::Mat visib = ids_all == static_cast<int>(k + 1);
      ASSERT_TRUE(cv::imwrite((dir / "mask" / generator::bop::maskName(im.im_id, static_cast<int>(k))).string(), mask));
      ASSERT_TRUE(cv::imwrite((dir / "mask_visib" / generator::bop::maskName(im.im_id, static_cast<int>(k))).string(), visib));
      const cv::Mat silhouette = cv::Mat(3 * kHeight, 3 * kWidth, CV_16U, const_cast<std::uint16_t*>(res[n + 1 + k].ids.data())) != 0;
      const int n_all = cv::countNonZero(silhouette), n_vis = cv::countNonZero(visib);
      json bbox_obj = boxJson(silhouette);
      if (n_vis == 0) bbox_obj = {-1, -1, -1, -1};
      else bbox_obj[0] = bbox_obj[0].get<int>() - kWidth, bbox_obj[1] = bbox_obj[1].get<int>() - kHeight;
      info[key].push_back({{"bbox_obj", bbox_obj},
                           {"bbox_visib", boxJson(visib)},
                           {"px_count_all", n_all},
                           {"px_count_valid", cv::countNonZero(mask)},
                           {"px_count_visib", n_vis},
                           {"visib_fract", n_all > 0 ? static_cast<double>(n_vis) / n_all : 0.0}});
      // Keypoints as the writer defines them (labels.hpp): outside, occluded (depth nearer by > 10 mm), visible.
      const model::Model& m = models.at(g.obj_id);
      const geometry::Keypoints3 kps = geometry::modelKeypoints(m.box);
      json list = json::array();
      for (const auto& p_model : kps) {
        const Eigen::Vector3d p_cam = g.pose.apply(p_model);
        const Eigen::Vector2d uv = im.cam.project(p_cam);
        int vis = 0;
        if (p_cam.z() > 0 && im.cam.inImage(uv)) {
          const int u = static_cast<int>(std::floor(uv.x() + 0.5)), v = static_cast<int>(std::floor(uv.y() + 0.5));
          const float d = depth_all.at<float>(v, u);
          vis = (d > 0 && d < p_cam.z() - kKeypointOcclusionTol) ? 1 : 2;
        }
        list.push_back({uv.x(), uv.y(), vis});
      }
      kp[key].push_back({{"obj_id", g.obj_id}, {"kp", list}});
    }
  }
  writeJson(dir / "scene_gt.json", gt);
  writeJson(dir / "scene_camera.json", cam);
  if (full) {
    writeJson(dir / "scene_gt_info.json", info);
    writeJson(dir / "scene_gt_kp.json", kp);
  }
}

Built* built = nullptr;  // made on first use, removed by BopEnvironment

Built& dataset() {
  static Built* b = [] {
    auto* out = new Built;
    out->root = fs::temp_directory_path() / ("yk6d_test_bop_" + std::to_string(::getpid()));
    fs::remove_all(out->root);
    fs::create_directories(out->root / "models");
    const Shape shapes[2] = {barShape(), plateShape()};
    json info = json::object();
    for (int obj_id = 1; obj_id <= 2; ++obj_id) {
      char name[32];
      std::snprintf(name, sizeof name, "obj_%06d.ply", obj_id);
      writePly(out->root / "models" / name, shapes[obj_id - 1]);
      info[std::to_string(obj_id)] = modelInfo(shapes[obj_id - 1]);
    }
    // The plate is 4-fold symmetric about z (its axis passes through the box centre).
    info["2"]["symmetries_discrete"] = json::array();
    for (int q = 1; q < 4; ++q) {
      const Eigen::Matrix3d R = geometry::rotZ(q * geometry::kPi / 2);
      info["2"]["symmetries_discrete"].push_back(
          {R(0, 0), R(0, 1), R(0, 2), 0, R(1, 0), R(1, 1), R(1, 2), 0, R(2, 0), R(2, 1), R(2, 2), 0, 0, 0, 0, 1});
    }
    writeJson(out->root / "models" / "models_info.json", info);
    writeJson(out->root / "camera.json", {{"cx", 159.5}, {"cy", 119.5}, {"fx", 380.0}, {"fy", 382.0},
                                          {"width", kWidth}, {"height", kHeight}, {"depth_scale", kDepthScale}});

    model::LoadOptions lo;
    lo.recentre = false;
    renderer::Renderer r = renderer::RendererBuilder().build().take();
    std::map<int, renderer::MeshHandle> meshes;
    for (int obj_id = 1; obj_id <= 2; ++obj_id) {
      char name[32];
      std::snprintf(name, sizeof name, "obj_%06d.ply", obj_id);
      out->models.emplace(obj_id, model::loadModel((out->root / "models" / name).string(), lo).take());
      meshes[obj_id] = r.addMesh(out->models.at(obj_id).mesh).take();
    }
    out->scenes[0] = scene0();
    out->scenes[1] = scene1();
    writeScene(r, meshes, out->models, out->root / "test" / "000000", out->scenes[0], true);
    writeScene(r, meshes, out->models, out->root / "test" / "000001", out->scenes[1], false);
    return out;
  }();
  built = b;
  return *b;
}

// A copy of the dataset, next to it.
fs::path copyOf(const std::string& name) {
  const Built& b = dataset();
  const fs::path dst = yk6d::test::removeAtExit(b.root.string() + "_" + name);
  fs::remove_all(dst);
  fs::copy(b.root, dst, fs::copy_options::recursive);
  return dst;
}

// A copy of the dataset whose scene_gt.json poses went through `change` (R_m2c, t_m2c in metres).
fs::path perturbedCopy(const std::string& name, const std::function<void(Pose&)>& change) {
  const fs::path dst = copyOf(name);
  for (const char* scene : {"000000", "000001"}) {
    const fs::path p = dst / "test" / scene / "scene_gt.json";
    json j = readJson(p);
    for (auto& [key, list] : j.items())
      for (auto& e : list) {
        Pose pose;
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) pose.R_m2c(r, c) = e["cam_R_m2c"][r * 3 + c].get<double>();
        for (int a = 0; a < 3; ++a) pose.t_m2c[a] = e["cam_t_m2c"][a].get<double>() * 1e-3;
        change(pose);
        e["cam_R_m2c"] = matJson(pose.R_m2c);
        e["cam_t_m2c"] = tJson(pose.t_m2c);
      }
    writeJson(p, j);
  }
  return dst;
}

class BopEnvironment : public ::testing::Environment {
 public:
  void TearDown() override {
    if (!built || std::getenv("YK6D_KEEP_TEST_DATA")) return;  // kept for looking at (or running the CLI on)
    const fs::path root = built->root;
    for (const char* suffix : {"", "_shift", "_turn", "_metres", "_bad", "_info_metres", "_depth_scale", "_edited"})
      fs::remove_all(root.string() + suffix);
  }
};
const auto* const kEnv = ::testing::AddGlobalTestEnvironment(new BopEnvironment);

std::string lineCount(const std::string& s) { return s.find('\n') == std::string::npos ? "one line" : "several lines: " + s; }

}  // namespace

// ---------------------------------------------------------------------------------------------- reader

TEST(BopNames, SixDigits) {
  EXPECT_EQ(generator::bop::sceneDirName(42), "000042");
  EXPECT_EQ(generator::bop::imageStem(7), "000007");
  EXPECT_EQ(generator::bop::maskName(7, 1), "000007_000001.png");
  EXPECT_EQ(generator::bop::maskName(123456, 12), "123456_000012.png");
}

TEST(BopReader, ModelsInfoInMetres) {
  const Built& b = dataset();
  const auto infos = generator::bop::readModelsInfo((b.root / "models" / "models_info.json").string()).take();
  ASSERT_EQ(infos.size(), 2u);
  for (const auto& [obj_id, info] : infos) {
    const model::Model& m = b.models.at(obj_id);
    EXPECT_EQ(info.obj_id, obj_id);
    // The mesh holds float32 positions: ~1e-8 m apart from the double-precision values written.
    EXPECT_NEAR(info.diameter, m.diameter, 1e-7);
    EXPECT_NEAR((info.box.min - m.box.min).norm(), 0.0, 1e-7);
    EXPECT_NEAR((info.box.max - m.box.max).norm(), 0.0, 1e-7);
  }
  EXPECT_NEAR(infos.at(1).box.size().x(), 0.120, 1e-12);  // the bar is 120 mm long
  EXPECT_TRUE(infos.at(1).symmetries.empty());
  ASSERT_EQ(infos.at(2).symmetries.discrete.size(), 3u);
  EXPECT_NEAR((infos.at(2).symmetries.discrete[0].R_m2c - geometry::rotZ(geometry::kPi / 2)).norm(), 0.0, 1e-12);
}

TEST(BopReader, ModelsInfoSymmetryUnits) {
  // Offsets and translations are mm in the file, metres in memory.
  const fs::path p = fs::temp_directory_path() / ("yk6d_test_bop_info_" + std::to_string(::getpid()) + ".json");
  writeJson(p, {{"5", {{"diameter", 250.0}, {"min_x", -10}, {"min_y", -20}, {"min_z", -30}, {"size_x", 20},
                       {"size_y", 40}, {"size_z", 60},
                       {"symmetries_discrete", {{-1, 0, 0, 4, 0, -1, 0, 6, 0, 0, 1, 0, 0, 0, 0, 1}}},
                       {"symmetries_continuous", {{{"axis", {0, 0, 2}}, {"offset", {1, 2, 3}}}}}}}});
  const auto infos = generator::bop::readModelsInfo(p.string()).take();
  fs::remove(p);
  const auto& m = infos.at(5);
  EXPECT_DOUBLE_EQ(m.diameter, 0.25);
  EXPECT_NEAR((m.box.min - Eigen::Vector3d(-0.01, -0.02, -0.03)).norm(), 0.0, 1e-15);
  EXPECT_NEAR((m.box.max - Eigen::Vector3d(0.01, 0.02, 0.03)).norm(), 0.0, 1e-15);
  ASSERT_EQ(m.symmetries.discrete.size(), 1u);
  EXPECT_NEAR((m.symmetries.discrete[0].t_m2c - Eigen::Vector3d(0.004, 0.006, 0)).norm(), 0.0, 1e-15);
  EXPECT_DOUBLE_EQ(m.symmetries.discrete[0].R_m2c(0, 0), -1.0);
  ASSERT_EQ(m.symmetries.continuous.size(), 1u);
  EXPECT_NEAR((m.symmetries.continuous[0].axis - Eigen::Vector3d::UnitZ()).norm(), 0.0, 1e-15);
  EXPECT_NEAR((m.symmetries.continuous[0].offset - Eigen::Vector3d(0.001, 0.002, 0.003)).norm(), 0.0, 1e-15);
}

TEST(BopReader, RoundTripsWhatWasWritten) {
  const Built& b = dataset();
  auto reader = generator::bop::Reader::open((b.root / "test").string() + "/");  // trailing slash allowed
  ASSERT_TRUE(reader) << reader.error();
  EXPECT_EQ(reader->sceneIds(), (std::vector<int>{0, 1}));
  EXPECT_EQ(reader->splitDir(), (b.root / "test").string());
  EXPECT_EQ(reader->modelsDir(), (b.root / "models").string());
  EXPECT_EQ(reader->sceneDir(1), (b.root / "test" / "000001").string());

  for (int scene_id : {0, 1}) {
    const std::vector<ImageGt> images = reader->scene(scene_id).take();
    const std::vector<Image>& written = b.scenes.at(scene_id);
    ASSERT_EQ(images.size(), written.size());
    for (std::size_t i = 0; i < images.size(); ++i) {
      const ImageGt& im = images[i];
      const Image& w = written[i];
      SCOPED_TRACE("scene " + std::to_string(scene_id) + " image " + std::to_string(w.im_id));
      EXPECT_EQ(im.scene_id, scene_id);
      EXPECT_EQ(im.im_id, w.im_id);  // im_id order, including 3 before 10 (not text order)
      EXPECT_EQ(im.camera.width, kWidth);
      EXPECT_EQ(im.camera.height, kHeight);
      EXPECT_NEAR((im.camera.K - w.cam.K).norm(), 0.0, 1e-12);
      EXPECT_DOUBLE_EQ(im.depth_scale, kDepthScale);
      const std::string stem = generator::bop::imageStem(w.im_id);
      const fs::path dir = b.root / "test" / generator::bop::sceneDirName(scene_id);
      EXPECT_EQ(im.rgb_path, (scene_id == 0 ? dir / "rgb" / (stem + ".png") : dir / "gray" / (stem + ".jpg")).string());
      EXPECT_EQ(im.depth_path, scene_id == 0 ? (dir / "depth" / (stem + ".png")).string() : "");
      ASSERT_EQ(im.instances.size(), w.gt.size());
      for (std::size_t k = 0; k < w.gt.size(); ++k) {
        const auto& g = im.instances[k];
        EXPECT_EQ(g.obj_id, w.gt[k].obj_id);
        EXPECT_NEAR((g.pose.R_m2c - w.gt[k].pose.R_m2c).norm(), 0.0, 1e-15);
        EXPECT_NEAR((g.pose.t_m2c - w.gt[k].pose.t_m2c).norm(), 0.0, 1e-15);  // metres again
        EXPECT_GT(g.pose.t_m2c.z(), 0.3);
        EXPECT_LT(g.pose.t_m2c.z(), 0.6);
        EXPECT_EQ(g.keypoints.has_value(), scene_id == 0);
        EXPECT_EQ(g.visib_fract.has_value(), scene_id == 0);
        if (scene_id != 0) continue;
        // scene_gt_info.json against the masks on disk.
        const std::string mask_name = generator::bop::maskName(w.im_id, static_cast<int>(k));
        const cv::Mat mask = cv::imread((dir / "mask" / mask_name).string(), cv::IMREAD_GRAYSCALE);
        const cv::Mat visib = cv::imread((dir / "mask_visib" / mask_name).string(), cv::IMREAD_GRAYSCALE);
        ASSERT_FALSE(mask.empty());
        // The whole silhouette: more than the mask only for the bar across the border (image 2).
        if (w.im_id == 2 && k == 0) EXPECT_GT(*g.px_count_all, cv::countNonZero(mask) + 100);
        else EXPECT_EQ(*g.px_count_all, cv::countNonZero(mask));
        EXPECT_EQ(*g.px_count_valid, cv::countNonZero(mask));
        EXPECT_EQ(*g.px_count_visib, cv::countNonZero(visib));
        EXPECT_GT(*g.px_count_all, 200);
        EXPECT_NEAR(*g.visib_fract, static_cast<double>(*g.px_count_visib) / *g.px_count_all, 1e-15);
        const cv::Rect r = cv::boundingRect(mask);
        if (w.im_id != 2 || k != 0) {
          EXPECT_EQ(g.bbox_obj->x, r.x);
          EXPECT_EQ(g.bbox_obj->y, r.y);
          EXPECT_EQ(g.bbox_obj->w, r.width - 1);
          EXPECT_EQ(g.bbox_obj->h, r.height - 1);
        } else {  // the whole bar's box holds the mask's
          EXPECT_LT(g.bbox_obj->x, r.x);
          EXPECT_LE(g.bbox_obj->y, r.y);
          EXPECT_GE(g.bbox_obj->x + g.bbox_obj->w, r.x + r.width - 1);
          EXPECT_GE(g.bbox_obj->y + g.bbox_obj->h, r.y + r.height - 1);
        }
        const geometry::Keypoints2 uv =
            geometry::projectKeypoints(geometry::modelKeypoints(b.models.at(g.obj_id).box), w.gt[k].pose, w.cam);
        for (int j = 0; j < geometry::kNumKeypoints; ++j) EXPECT_NEAR(((*g.keypoints)[j].uv - uv[j]).norm(), 0.0, 1e-9);
      }
    }
  }
  // The scenes exercise what they should: occlusion, an unlabelled occluder, an object across the border.
  const auto s0 = reader->scene(0).take();
  EXPECT_LT(*s0[0].instances[1].visib_fract, 0.95);  // the plate behind the bar
  EXPECT_LT(*s0[1].instances[0].visib_fract, 0.95);  // the bar behind the unlabelled plate
  EXPECT_LT(s0[2].instances[0].bbox_obj->x, -10);    // the bar crosses the left border
  EXPECT_LT(*s0[3].instances[0].visib_fract, 0.9);   // the bar under the touching plate
  int outside = 0, occluded = 0;
  for (const auto& im : s0)
    for (const auto& g : im.instances)
      for (const auto& kp : *g.keypoints) {
        outside += kp.visibility == generator::KeypointVisibility::Outside;
        occluded += kp.visibility == generator::KeypointVisibility::Occluded;
      }
  EXPECT_GT(outside, 0);
  EXPECT_GT(occluded, 0);
}

namespace {

// A scene folder holding only scene_camera.json (copied) and the given scene_gt.json text.
struct BadScene {
  fs::path split, scene;
  explicit BadScene(const std::string& gt_text, const std::string& extra_name = "", const std::string& extra_text = "") {
    const Built& b = dataset();
    split = b.root.string() + "_bad/test";
    fs::remove_all(split);
    scene = split / "000000";
    fs::create_directories(scene);
    fs::copy(b.root / "test" / "000000" / "scene_camera.json", scene / "scene_camera.json");
    fs::copy(b.root / "camera.json", split.parent_path() / "camera.json", fs::copy_options::overwrite_existing);
    if (!gt_text.empty()) std::ofstream(scene / "scene_gt.json") << gt_text;
    if (!extra_name.empty()) std::ofstream(scene / extra_name) << extra_text;
  }
  std::string error() const {
    auto r = generator::bop::Reader::open(split.string());
    if (!r) return r.error();
    auto s = r->scene(0);
    return s ? std::string() : s.error();
  }
};

const char* kGoodInstance =
    R"({"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [10, 20, 400], "obj_id": 1})";

std::string gtWith(const std::string& instance) { return std::string(R"({"0": [)") + instance + "]}"; }

}  // namespace

TEST(BopReader, BadInputNamesTheFileAndTheProblem) {
  const Built& b = dataset();
  struct Case {
    std::string what, gt, extra_name, extra, file, needle;
  };
  const std::string gt_ok = gtWith(kGoodInstance);
  const std::vector<Case> cases = {
      {"missing scene_gt.json", "", "", "", "scene_gt.json", "missing"},
      {"truncated JSON", R"({"0": [{"cam_R_m2c": [1, 0)", "", "", "scene_gt.json", "invalid JSON"},
      {"t with 2 numbers", gtWith(R"({"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [10, 20], "obj_id": 1})"),
       "", "", "scene_gt.json", "cam_t_m2c must be a list of 3 numbers (has 2)"},
      {"R with 8 numbers", gtWith(R"({"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0], "cam_t_m2c": [10, 20, 400], "obj_id": 1})"),
       "", "", "scene_gt.json", "cam_R_m2c must be a list of 9 numbers"},
      {"overflowing number",
       gtWith(R"({"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [10, 1e999, 400], "obj_id": 1})"), "", "",
       "scene_gt.json", "invalid JSON: [json.exception.out_of_range.406] number overflow"},
      {"NaN as text", gtWith(R"({"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [10, "NaN", 400], "obj_id": 1})"),
       "", "", "scene_gt.json", "cam_t_m2c[1] is not a number"},
      {"no obj_id", gtWith(R"({"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [10, 20, 400]})"), "", "",
       "scene_gt.json", "image 0, instance 0: no 'obj_id'"},
      {"not a rotation", gtWith(R"({"cam_R_m2c": [2, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [10, 20, 400], "obj_id": 1})"),
       "", "", "scene_gt.json", "not a rotation"},
      {"bad image key", R"({"x7": []})", "", "", "scene_gt.json", "key 'x7' is not an image id"},
      {"gt_info too short", gt_ok, "scene_gt_info.json", R"({"0": []})", "scene_gt_info.json",
       "image 0: 0 entries, scene_gt.json has 1"},
      {"gt_info fractional px count", gt_ok, "scene_gt_info.json", R"({"0": [{"px_count_all": 10.5}]})",
       "scene_gt_info.json", "px_count_all is not an integer"},
      {"kp wrong object", gt_ok, "scene_gt_kp.json", R"({"0": [{"obj_id": 2, "kp": []}]})", "scene_gt_kp.json",
       "obj_id 2 but scene_gt.json has 1"},
      {"kp 8 keypoints", gt_ok, "scene_gt_kp.json",
       R"({"0": [{"obj_id": 1, "kp": [[1,2,2],[1,2,2],[1,2,2],[1,2,2],[1,2,2],[1,2,2],[1,2,2],[1,2,2]]}]})",
       "scene_gt_kp.json", "kp must list 9 keypoints"},
      {"kp visibility 3", gt_ok, "scene_gt_kp.json",
       R"({"0": [{"obj_id": 1, "kp": [[1,2,3],[1,2,2],[1,2,2],[1,2,2],[1,2,2],[1,2,2],[1,2,2],[1,2,2],[1,2,2]]}]})",
       "scene_gt_kp.json", "visibility must be 0, 1 or 2"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    const BadScene bad(c.gt, c.extra_name, c.extra);
    const std::string err = bad.error();
    ASSERT_FALSE(err.empty()) << "no error";
    EXPECT_NE(err.find((bad.scene / c.file).string()), std::string::npos) << err;
    EXPECT_NE(err.find(c.needle), std::string::npos) << err;
    EXPECT_EQ(lineCount(err), "one line");
  }
  // The good instance itself reads (so each case above fails for its own reason), in metres.
  const BadScene good(gt_ok);
  EXPECT_EQ(good.error(), "");
  const auto images = generator::bop::Reader::open(good.split.string()).take().scene(0).take();
  EXPECT_NEAR((images[0].instances[0].pose.t_m2c - Eigen::Vector3d(0.01, 0.02, 0.4)).norm(), 0.0, 1e-15);

  // Folders.
  const std::string nowhere = (b.root / "no_such_split").string();
  auto r = generator::bop::Reader::open(nowhere);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error(), nowhere + ": no such folder");
  r = generator::bop::Reader::open((b.root / "camera.json").string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().find("not a folder"), std::string::npos);
  r = generator::bop::Reader::open((b.root / "models").string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().find("no scene folders"), std::string::npos) << r.error();

  // models_info.json.
  const fs::path info = b.root.string() + "_bad/models_info.json";
  fs::create_directories(info.parent_path());
  std::ofstream(info) << R"({"1": {"min_x": 0, "min_y": 0, "min_z": 0, "size_x": 1, "size_y": 1, "size_z": 1}})";
  auto mi = generator::bop::readModelsInfo(info.string());
  ASSERT_FALSE(mi);
  EXPECT_EQ(mi.error(), info.string() + ": object 1: no 'diameter'");
  std::ofstream(info) << R"({"1": {"diameter": 5, "min_x": 0, "min_y": 0, "min_z": 0, "size_x": 1, "size_y": 1,
                              "size_z": 1, "symmetries_discrete": [[1, 0, 0, 0]]}})";
  mi = generator::bop::readModelsInfo(info.string());
  ASSERT_FALSE(mi);
  EXPECT_NE(mi.error().find("symmetries_discrete[0] must be a list of 16 numbers"), std::string::npos) << mi.error();
}

// ---------------------------------------------------------------------------------------------- check-labels

namespace {

generator::CheckLabelsReport check(const fs::path& dir, generator::CheckLabelsOptions opts = {}) {
  auto r = generator::checkLabels(dir.string(), opts);
  if (!r) ADD_FAILURE() << r.error();
  return std::move(r).take();
}

const generator::ObjectCheck& object(const generator::CheckLabelsReport& rep, int obj_id) {
  for (const auto& o : rep.objects)
    if (o.obj_id == obj_id) return o;
  throw std::runtime_error("no object " + std::to_string(obj_id) + " in the report");
}

std::string text(const generator::CheckLabelsReport& rep) { return generator::formatReport(rep, {}); }

bool anyExampleHas(const generator::CheckLabelsReport& rep, const std::string& needle) {
  for (const auto& e : rep.examples)
    if (e.find(needle) != std::string::npos) return true;
  return false;
}

}  // namespace

TEST(CheckLabels, PassesOnCleanData) {
  const generator::CheckLabelsReport rep = check(dataset().root);
  EXPECT_TRUE(rep.passed) << text(rep);
  EXPECT_EQ(rep.splits, std::vector<std::string>{"test"});
  EXPECT_EQ(rep.images, 6);
  EXPECT_EQ(rep.instances, 10);
  EXPECT_EQ(rep.failed_instances, 0) << text(rep);
  EXPECT_TRUE(rep.problems.empty()) << text(rep);
  EXPECT_NEAR(rep.depth_ratio.value(), 1.0, 1e-3);
  EXPECT_GT(rep.median_translation_mm, 300);
  ASSERT_EQ(rep.objects.size(), 2u);
  for (const auto& o : rep.objects) {
    SCOPED_TRACE("object " + std::to_string(o.obj_id));
    EXPECT_EQ(o.mask_scored, o.instances);
    EXPECT_GT(o.iou_mask_min.value(), 0.999);
    EXPECT_GT(o.visib_scored, 0);
    EXPECT_GT(o.iou_visib_min.value(), 0.99);  // with an unlabelled occluder in front, seen through the depth image
    EXPECT_EQ(o.px_count_max_error.value(), 0);
    EXPECT_LT(o.visib_fract_max_error.value(), 1e-9);
    EXPECT_GE(o.keypoint_max_error_px.value(), 0.0);
    EXPECT_LT(o.keypoint_max_error_px.value(), 1e-4);  // float32 mesh box (keypoints written) vs models_info.json
  }
  // Scene 1 has no depth and no scene_gt_kp.json: said, not failed.
  const std::string t = text(rep);
  EXPECT_NE(t.find("no scene_gt_kp.json in 1 scene(s)"), std::string::npos) << t;
  EXPECT_NE(t.find("PASS"), std::string::npos);

  const json j = json::parse(generator::reportJson(rep, {}));
  EXPECT_EQ(j["passed"], true);
  EXPECT_EQ(j["instances"], 10);
  EXPECT_EQ(j["objects"].size(), 2u);
  EXPECT_GT(j["objects"][0]["iou_mask_min"].get<double>(), 0.999);
  EXPECT_DOUBLE_EQ(j["thresholds"]["min_iou"].get<double>(), 0.95);
}

TEST(CheckLabels, UnlabelledOccludersNeedTheDepthRules) {
  // Without the depth test (an enormous tolerance) the far occluder of image 1 is missed ...
  generator::CheckLabelsOptions opts;
  opts.visib_depth_tolerance_m = 10.0;
  opts.visib_depth_certain_m = 10.0;
  generator::CheckLabelsReport rep = check(dataset().root, opts);
  EXPECT_FALSE(rep.passed);
  EXPECT_TRUE(anyExampleHas(rep, "000000 image 1 gt 0 (obj 1): mask_visib IoU")) << text(rep);
  // ... and with bop_toolkit's rule alone (no unscored band) the touching plate of image 3 counts as visible.
  opts = {};
  opts.visib_depth_certain_m = opts.visib_depth_tolerance_m;
  rep = check(dataset().root, opts);
  EXPECT_FALSE(rep.passed);
  EXPECT_EQ(rep.failed_instances, 1) << text(rep);
  EXPECT_TRUE(anyExampleHas(rep, "000000 image 3 gt 0 (obj 1): mask_visib IoU")) << text(rep);
}

TEST(CheckLabels, MaxImagesSpreadsOverScenes) {
  generator::CheckLabelsOptions opts;
  opts.max_images = 3;
  int calls = 0;
  opts.progress = [&](int done, int total) {
    EXPECT_EQ(total, 3);
    EXPECT_EQ(done, calls);  // 0 before the first image, then 1, 2, 3
    ++calls;
  };
  const generator::CheckLabelsReport rep = check(dataset().root, opts);
  EXPECT_EQ(calls, 4);
  EXPECT_EQ(rep.images, 3);
  EXPECT_EQ(rep.images_total, 6);
  EXPECT_TRUE(rep.passed) << text(rep);
  // Images 0, 2 and 4 of the six: images 0 and 2 of scene 0 (4 instances), the first of scene 1 (1 instance).
  EXPECT_EQ(rep.instances, 5);
}

TEST(CheckLabels, FailsWhenPosesMoveBy5mm) {
  const Eigen::Vector3d shift = Eigen::Vector3d(1, 1, 1).normalized() * 0.005;  // 5 mm
  const fs::path dir = perturbedCopy("shift", [&](Pose& p) { p.t_m2c += shift; });
  const generator::CheckLabelsReport rep = check(dir);
  EXPECT_FALSE(rep.passed) << text(rep);
  EXPECT_EQ(rep.failed_instances, rep.instances) << text(rep);
  for (const auto& o : rep.objects) {
    SCOPED_TRACE("object " + std::to_string(o.obj_id));
    EXPECT_LT(o.iou_mask_min.value(), 0.95);        // the masks alone show it (scene 1 has no keypoints)
    EXPECT_GT(o.keypoint_max_error_px.value(), 1);  // and the keypoints
  }
}

TEST(CheckLabels, FailsWhenPosesTurnBy2Degrees) {
  const Eigen::Matrix3d Rz = geometry::rotZ(geometry::degToRad(2.0));  // about the optical axis, through the origin
  const fs::path dir = perturbedCopy("turn", [&](Pose& p) { p.R_m2c = Rz * p.R_m2c; });
  const generator::CheckLabelsReport rep = check(dir);
  EXPECT_FALSE(rep.passed) << text(rep);
  EXPECT_LT(object(rep, 1).iou_mask_min.value(), 0.95) << text(rep);  // the 12 cm bar shows a 2 degree turn in its mask
  for (const auto& o : rep.objects) EXPECT_GT(o.keypoint_max_error_px.value(), 0.5) << "object " << o.obj_id;
}

TEST(CheckLabels, FailsWhenTranslationsAreInMetres) {
  const fs::path dir = perturbedCopy("metres", [](Pose& p) { p.t_m2c *= 1e-3; });  // file now holds 0.4, not 400
  const generator::CheckLabelsReport rep = check(dir);
  EXPECT_FALSE(rep.passed);
  ASSERT_FALSE(rep.problems.empty());
  EXPECT_NE(rep.problems[0].find("look like metres"), std::string::npos) << text(rep);
  EXPECT_EQ(rep.failed_instances, rep.instances);
}

TEST(CheckLabels, BoxesMatchExactlyInBopToolkitsConvention) {
  // The writer's boxes follow bop_toolkit (w = x_max - x_min), and so does the check: with no tolerance at all
  // the clean data passes, and a box one pixel too wide fails.
  generator::CheckLabelsOptions exact;
  exact.max_bbox_error_px = 0;
  const generator::CheckLabelsReport clean = check(dataset().root, exact);
  EXPECT_TRUE(clean.passed) << text(clean);
  EXPECT_EQ(clean.failed_instances, 0) << text(clean);

  const fs::path dir = copyOf("box_wide");
  const fs::path p = dir / "test" / "000000" / "scene_gt_info.json";
  json info = readJson(p);
  int widened = 0;
  for (auto& [key, list] : info.items())
    for (auto& e : list) {
      if (e["bbox_visib"][2].get<int>() < 0) continue;  // nothing visible: no box
      e["bbox_visib"][2] = e["bbox_visib"][2].get<int>() + 1;
      ++widened;
    }
  writeJson(p, info);
  const generator::CheckLabelsReport rep = check(dir, exact);
  EXPECT_EQ(rep.failed_instances, widened) << text(rep);
  EXPECT_TRUE(anyExampleHas(rep, "bbox_visib does not bound mask_visib/")) << text(rep);
  EXPECT_EQ(check(dir).failed_instances, 0) << "1 px is within the default tolerance";
}

TEST(CheckLabels, FailsWhenModelsInfoIsInMetres) {
  const fs::path dir = copyOf("info_metres");
  const fs::path p = dir / "models" / "models_info.json";
  json info = readJson(p);
  for (auto& [key, e] : info.items())
    for (const char* f : {"diameter", "min_x", "min_y", "min_z", "size_x", "size_y", "size_z"})
      e[f] = e[f].get<double>() * 1e-3;
  writeJson(p, info);
  const generator::CheckLabelsReport rep = check(dir);
  EXPECT_FALSE(rep.passed);
  ASSERT_EQ(rep.problems.size(), 4u) << text(rep);  // per object: looks like metres, differs from the PLY
  EXPECT_NE(rep.problems[0].find("looks like metres"), std::string::npos) << text(rep);
  EXPECT_NE(rep.problems[1].find("ratio 0.001"), std::string::npos) << text(rep);
}

TEST(CheckLabels, FailsWhenDepthScaleIsWrong) {
  const fs::path dir = copyOf("depth_scale");
  const fs::path p = dir / "test" / "000000" / "scene_camera.json";
  json cam = readJson(p);
  for (auto& [key, e] : cam.items()) e["depth_scale"] = 1.0;  // says mm per unit; the PNGs hold 0.1 mm units
  writeJson(p, cam);
  const generator::CheckLabelsReport rep = check(dir);
  EXPECT_FALSE(rep.passed);
  EXPECT_NEAR(rep.depth_ratio.value(), 10.0, 0.01);
  ASSERT_EQ(rep.problems.size(), 1u) << text(rep);
  EXPECT_NE(rep.problems[0].find("depth_scale"), std::string::npos);
}

TEST(CheckLabels, FailsWhenSceneCameraIsMissing) {
  // camera.json holds K, so the reader can go on; check-labels must still say the split is not BOP.
  const fs::path dir = copyOf("no_scene_camera");
  fs::remove(dir / "test" / "000000" / "scene_camera.json");
  const generator::CheckLabelsReport rep = check(dir);
  EXPECT_FALSE(rep.passed);
  ASSERT_EQ(rep.problems.size(), 1u) << text(rep);
  EXPECT_NE(rep.problems[0].find("000000/scene_camera.json: missing"), std::string::npos) << text(rep);
}

TEST(BopReader, CameraFallbackIsFlaggedAndWarned) {
  // Without scene_camera.json the reader takes camera.json's K (it has one), and says so through the flag and
  // the one-line warning that eval and predict print.
  const fs::path dir = copyOf("fallback_camera");
  const std::string split = (dir / "test").string();
  const auto before = generator::bop::Reader::open(split).take().scene(0).take();
  for (const auto& im : before) EXPECT_FALSE(im.K_from_camera_json);
  EXPECT_EQ(generator::bop::cameraFallbackWarning(split, before), "");
  fs::remove(dir / "test" / "000000" / "scene_camera.json");
  const auto after = generator::bop::Reader::open(split).take().scene(0).take();
  ASSERT_EQ(after.size(), before.size());
  for (const auto& im : after) EXPECT_TRUE(im.K_from_camera_json);
  const std::string w = generator::bop::cameraFallbackWarning(split, after);
  EXPECT_EQ(w, "warning: " + split + ": " + std::to_string(after.size()) + " of " + std::to_string(after.size()) +
                   " images (in 1 scene(s)) have no scene_camera.json entry; their K is camera.json's");
}

TEST(BopReader, CameraSpecStringsAndFiles) {
  const auto cam = generator::bop::parseCameraSpec("500,510.5,320,240,640,480").take();
  EXPECT_EQ(cam.fx(), 500);
  EXPECT_EQ(cam.fy(), 510.5);
  EXPECT_EQ(cam.cx(), 320);
  EXPECT_EQ(cam.cy(), 240);
  EXPECT_EQ(cam.width, 640);
  EXPECT_EQ(cam.height, 480);
  // Each bad form is a one-line error that quotes what was given.
  for (const std::string bad : {"500,500,320,240,640", "500,500,320,240,640,480,1", "500,500,320,240,640.5,480",
                                "500,500,320,240,1e300,480", "500,500,320,240,-640,480", "0,500,320,240,640,480",
                                "nan,500,320,240,640,480", "500,,320,240,640,480", "", "fx=500"}) {
    auto r = generator::bop::parseCameraSpec(bad);
    ASSERT_FALSE(r) << bad;
    EXPECT_NE(r.error().find("'" + bad + "'"), std::string::npos) << r.error();
    EXPECT_EQ(r.error().find('\n'), std::string::npos);
  }
  const fs::path dir = yk6d::test::removeAtExit(fs::temp_directory_path() / ("yk6d_camera_spec_" + std::to_string(::getpid())));
  fs::create_directories(dir);
  std::ofstream(dir / "camera.json") << R"({"fx": 600, "fy": 601, "cx": 300, "cy": 200, "width": 640, "height": 400, "depth_scale": 0.1})";
  const auto from_file = generator::bop::parseCameraSpec((dir / "camera.json").string()).take();
  EXPECT_EQ(from_file.fy(), 601);
  EXPECT_EQ(from_file.height, 400);
  std::ofstream(dir / "no_k.json") << R"({"width": 640, "height": 400})";
  auto r = generator::bop::parseCameraSpec((dir / "no_k.json").string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().find("no_k.json: not a camera.json"), std::string::npos) << r.error();
  std::ofstream(dir / "huge.json") << R"({"fx": 600, "fy": 601, "cx": 300, "cy": 200, "width": 1000000, "height": 400})";
  r = generator::bop::parseCameraSpec((dir / "huge.json").string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().find("huge.json"), std::string::npos) << r.error();
  fs::remove_all(dir);
}

TEST(CheckLabels, FailsWhenInfoOrKeypointsDisagree) {
  const fs::path dir = copyOf("edited");
  const fs::path scene = dir / "test" / "000000";
  json info = readJson(scene / "scene_gt_info.json");
  info["0"][1]["px_count_visib"] = info["0"][1]["px_count_visib"].get<int>() + 3;
  info["1"][0]["visib_fract"] = info["1"][0]["visib_fract"].get<double>() + 0.05;
  writeJson(scene / "scene_gt_info.json", info);
  json kp = readJson(scene / "scene_gt_kp.json");
  kp["1"][1]["kp"][3][0] = kp["1"][1]["kp"][3][0].get<double>() + 0.05;  // 0.05 px
  // A keypoint flagged outside although it lies on the image.
  json& flags = kp["2"][1]["kp"];
  int flipped = -1;
  for (int j = 0; j < geometry::kNumKeypoints && flipped < 0; ++j)
    if (flags[j][2].get<int>() == 2) {
      flags[j][2] = 0;
      flipped = j;
    }
  ASSERT_GE(flipped, 0);
  writeJson(scene / "scene_gt_kp.json", kp);
  const generator::CheckLabelsReport rep = check(dir);
  EXPECT_FALSE(rep.passed);
  EXPECT_TRUE(rep.problems.empty()) << text(rep);
  EXPECT_EQ(rep.failed_instances, 4) << text(rep);
  EXPECT_TRUE(anyExampleHas(rep, "image 0 gt 1 (obj 2): px_count_visib")) << text(rep);
  EXPECT_TRUE(anyExampleHas(rep, "image 1 gt 0 (obj 1): visib_fract off by 0.050")) << text(rep);
  EXPECT_TRUE(anyExampleHas(rep, "image 1 gt 1 (obj 2): keypoints off by 0.05 px")) << text(rep);
  EXPECT_TRUE(anyExampleHas(rep, "image 2 gt 1 (obj 2): 1 keypoint visibility flags wrong")) << text(rep);
  EXPECT_GT(object(rep, 1).iou_mask_min.value(), 0.999);  // the masks still agree
}

// bop_toolkit counts the silhouette beyond the image border in px_count_all, visib_fract and bbox_obj; info
// that stops at the border (as yk6d wrote it before) is caught, and only on the instance that crosses it.
TEST(CheckLabels, FailsWhenInfoStopsAtTheBorder) {
  const fs::path dir = copyOf("clipped");
  const fs::path scene = dir / "test" / "000000";
  const cv::Mat mask = cv::imread((scene / "mask" / generator::bop::maskName(2, 0)).string(), cv::IMREAD_GRAYSCALE);
  const cv::Mat visib = cv::imread((scene / "mask_visib" / generator::bop::maskName(2, 0)).string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(mask.empty());
  json info = readJson(scene / "scene_gt_info.json");
  json& bar = info["2"][0];
  ASSERT_LT(bar["bbox_obj"][0].get<int>(), 0);  // the fixture is bop_toolkit's
  const int n_in = cv::countNonZero(mask);
  EXPECT_GT(bar["px_count_all"].get<int>(), n_in);
  bar["px_count_all"] = n_in;
  bar["visib_fract"] = static_cast<double>(cv::countNonZero(visib)) / n_in;
  bar["bbox_obj"] = boxJson(mask);
  writeJson(scene / "scene_gt_info.json", info);
  const generator::CheckLabelsReport rep = check(dir);
  EXPECT_FALSE(rep.passed);
  EXPECT_EQ(rep.failed_instances, 1) << text(rep);
  EXPECT_TRUE(anyExampleHas(rep, "image 2 gt 0 (obj 1): px_count_all " + std::to_string(n_in) +
                                     " but the silhouette (mask/ and beyond the border) has"))
      << text(rep);
  EXPECT_TRUE(anyExampleHas(rep, "bbox_obj does not bound the silhouette (beyond the border too)")) << text(rep);
  EXPECT_TRUE(anyExampleHas(rep, "visib_fract off by")) << text(rep);
}

// A model of two parts far apart (a shower head and its hose): one part can lie beyond the border while the
// in-image mask stays inside. check-labels must still find the silhouette beyond the border (not only where the
// mask touches it), and a BOP source must still take px_count_all's visib_fract.
TEST(CheckLabels, APartBeyondTheBorderWithTheMaskInside) {
  yk6d::test::TempDir dir("yk6d_test_dumbbell");
  std::string obj;
  int v0 = 1;
  for (double cx : {0.0, 0.3}) {  // two 3 cm cubes, 30 cm apart (metres)
    for (int c = 0; c < 8; ++c)
      obj += "v " + std::to_string(cx + (c & 1 ? 0.015 : -0.015)) + " " + std::to_string(c & 2 ? 0.015 : -0.015) + " " +
             std::to_string(c & 4 ? 0.015 : -0.015) + "\n";
    const int f[12][3] = {{0, 2, 3}, {0, 3, 1}, {4, 5, 7}, {4, 7, 6}, {0, 1, 5}, {0, 5, 4},
                          {2, 6, 7}, {2, 7, 3}, {0, 4, 6}, {0, 6, 2}, {1, 3, 7}, {1, 7, 5}};
    for (const auto& t : f) obj += "f " + std::to_string(v0 + t[0]) + " " + std::to_string(v0 + t[1]) + " " + std::to_string(v0 + t[2]) + "\n";
    v0 += 8;
  }
  const std::string mesh = dir.write("dumbbell.obj", obj);
  auto gc = generator::loadConfig("", {"objects=" + mesh + ":m", "width=160", "height=120", "fx=143.1", "fy=143.4", "cx=79.5",
                                       "cy=59.5", "d_min=0.3", "d_max=0.4", "distractors_per_image=0", "renderers=1", "hsv_h=0",
                                       "hsv_s=0", "hsv_v=0", "noise_std=0", "blur_prob=0", "split=test"})
                .take();
  auto g = generator::Generator::create(gc, 21).take();
  auto w = g.createWriter((dir.path() / "data").string()).take();
  std::vector<std::int64_t> idx;
  for (int i = 0; i < 40; ++i) idx.push_back(i);
  for (const auto& smp : g.generate(idx).take()) ASSERT_TRUE(w.write(smp).ok());
  ASSERT_TRUE(w.closeScene(0, 40).ok());
  const fs::path scene = dir.path() / "data" / "test" / "000000";
  const json info = readJson(scene / "scene_gt_info.json");
  int cases = 0;
  std::vector<double> file_fract;  // visib_fract of each such instance, in BopSource's image order
  std::vector<std::pair<int, int>> where;
  for (const auto& [key, list] : info.items()) {
    const json& e = list[0];
    const json& b = e["bbox_obj"];
    if (e["px_count_visib"].get<int>() == 0) continue;
    const bool leaves = b[0].get<int>() < 0 || b[1].get<int>() < 0 || b[0].get<int>() + b[2].get<int>() > 160 ||
                        b[1].get<int>() + b[3].get<int>() > 120;
    const cv::Mat mask = cv::imread((scene / "mask" / generator::bop::maskName(std::stoi(key), 0)).string(), cv::IMREAD_GRAYSCALE);
    const cv::Rect r = cv::boundingRect(mask);
    const bool touches = r.x == 0 || r.y == 0 || r.x + r.width == 160 || r.y + r.height == 120;
    if (leaves && !touches) {
      ++cases;
      where.emplace_back(std::stoi(key), 0);
      file_fract.push_back(e["visib_fract"].get<double>());
    }
  }
  ASSERT_GT(cases, 0) << "no image with a part beyond the border and the mask inside: the test would prove nothing";
  const generator::CheckLabelsReport rep = check(dir.path() / "data");
  EXPECT_TRUE(rep.passed) << text(rep);
  EXPECT_EQ(rep.failed_instances, 0) << text(rep);
  const auto src = generator::BopSource::open((dir.path() / "data" / "test").string()).take();
  int seen = 0;
  for (size_t i = 0; i < src.size(); ++i)
    for (size_t k = 0; k < where.size(); ++k)
      if (src.image(i).im_id == where[k].first) {
        const generator::Sample smp = src.load(i).take();
        ASSERT_EQ(smp.instances.size(), 1u);
        EXPECT_NEAR(smp.instances[0].visib_fract, file_fract[k], 1e-9) << "image " << where[k].first;
        EXPECT_LT(smp.instances[0].visib_fract, 1.0) << "image " << where[k].first;
        ++seen;
      }
  EXPECT_EQ(seen, cases);
}

TEST(CheckLabels, BadInputIsAnError) {
  const Built& b = dataset();
  auto r = generator::checkLabels((b.root / "nowhere").string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().find("no such folder"), std::string::npos);
  // A split that does not exist, and an object without a model file.
  generator::CheckLabelsOptions opts;
  opts.splits = {"val"};
  r = generator::checkLabels(b.root.string(), opts);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error(), (b.root / "val").string() + ": no such folder");
  const fs::path dir = perturbedCopy("bad", [](Pose&) {});
  fs::remove(dir / "models" / "obj_000002.ply");
  r = generator::checkLabels(dir.string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().find("obj_000002.ply"), std::string::npos) << r.error();
  EXPECT_EQ(lineCount(r.error()), "one line");
}

// ---------------------------------------------------------------------------------------------- CLI

namespace {

struct CliRun {
  int code;
  std::string out, err;
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// The yk6d binary: $YK6D_CLI, else the one this build makes.
std::string cli() {
  if (const char* env = std::getenv("YK6D_CLI"); env && *env) return env;
#ifdef YK6D_CLI
  return YK6D_CLI;
#else
  return "";
#endif
}

CliRun runCli(const std::string& args) {
  const fs::path out = dataset().root.string() + "_cli.out", err = dataset().root.string() + "_cli.err";
  const int status = std::system((cli() + " " + args + " >" + out.string() + " 2>" + err.string()).c_str());
  CliRun r{WIFEXITED(status) ? WEXITSTATUS(status) : -1, slurp(out), slurp(err)};
  fs::remove(out);
  fs::remove(err);
  return r;
}

}  // namespace

TEST(CheckLabelsCli, ExitCodes) {
  if (cli().empty() || !fs::exists(cli())) GTEST_SKIP() << "no yk6d binary at '" << cli() << "'";
  if (runCli("--help").out.find("check-labels") == std::string::npos)
    GTEST_SKIP() << cli() << " has no check-labels subcommand (app/ not wired yet)";
  const fs::path root = dataset().root;
  const fs::path json_path = root.string() + "_cli.json";

  CliRun r = runCli("check-labels " + root.string() + " --json " + json_path.string());
  EXPECT_EQ(r.code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("PASS: 0 of 10 instances failed"), std::string::npos) << r.out;
  const json j = readJson(json_path);
  fs::remove(json_path);
  EXPECT_EQ(j["passed"], true);
  EXPECT_EQ(j["objects"].size(), 2u);

  const fs::path shifted = perturbedCopy("shift", [](Pose& p) { p.t_m2c.x() += 0.005; });
  r = runCli("check-labels " + shifted.string() + " --quiet");
  EXPECT_EQ(r.code, 1) << r.out << r.err;
  EXPECT_NE(r.out.find("FAIL: 10 of 10 instances failed"), std::string::npos) << r.out;
  EXPECT_EQ(r.err, "");

  // Bad input: exit code 2 and one line naming the folder.
  const std::string nowhere = root.string() + "_nowhere";
  r = runCli("check-labels " + nowhere);
  EXPECT_EQ(r.code, 2);
  EXPECT_EQ(r.err, "error: " + nowhere + ": no such folder (expected a BOP dataset root)\n");
  r = runCli("check-labels " + root.string() + " --split val");
  EXPECT_EQ(r.code, 2);
  EXPECT_EQ(r.err, "error: " + (root / "val").string() + ": no such folder\n");
}

TEST(Errors, ControlCharactersInQuotedInputStayOnOneLine) {
  // A key, a value or a parser's complaint may carry a newline; an error is still one line (fuzz_*_config found it).
  EXPECT_EQ(makeError("scene\n1.json", "unknown key 'a\r\nb\tc'").message, "scene 1.json: unknown key 'a  b c'");
  EXPECT_STREQ(Failure("line one\nline two").what(), "line one line two");
  Result<int> r = Error{"bad\x7f\x01" "byte"};
  EXPECT_EQ(r.error(), "bad  byte");
  EXPECT_EQ(clipped(std::string(200, 'k')).size(), 80u);
  EXPECT_EQ(clipped(std::string(200, 'k')).substr(77), "...");
  EXPECT_EQ(clipped("short"), "short");
}

// ---------------------------------------------------------------------------------------------- atomic writes

namespace {
size_t filesIn(const fs::path& dir) {
  return static_cast<size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
}
}  // namespace

TEST(AtomicFile, FailedOrThrowingWritersLeaveTheOldFileAndNoTemporary) {
  const yk6d::test::TempDir scratch("yk6d_atomic");
  const fs::path& dir = scratch.path();
  const fs::path p = dir / "report.json";
  ASSERT_TRUE(yk6d::writeTextAtomic(p, "old"));
  ASSERT_TRUE(yk6d::writeTextAtomic(p, "new"));
  EXPECT_EQ(slurp(p), "new");
  EXPECT_EQ(filesIn(dir), 1u) << "no temporary stays behind after a success";

  auto failed = yk6d::writeAtomicWith(p, [](const std::string& tmp) -> yk6d::Result<bool> {
    std::ofstream(tmp) << "half";
    return yk6d::makeError(tmp, "disk full");
  });
  EXPECT_FALSE(failed);
  EXPECT_EQ(slurp(p), "new");
  EXPECT_EQ(filesIn(dir), 1u);
  EXPECT_THROW(yk6d::writeAtomicWith(p, [](const std::string& tmp) -> yk6d::Result<bool> {
                 std::ofstream(tmp) << "half";
                 throw std::runtime_error("serialiser threw");
               }),
               std::runtime_error);
  EXPECT_EQ(slurp(p), "new");
  EXPECT_EQ(filesIn(dir), 1u);

  // A folder that does not exist: an error naming the target.
  auto nowhere = yk6d::writeTextAtomic(dir / "missing" / "x.json", "x");
  ASSERT_FALSE(nowhere);
  EXPECT_NE(nowhere.error().find((dir / "missing" / "x.json").string()), std::string::npos) << nowhere.error();
}

TEST(AtomicFile, AWriterKilledMidWriteLeavesTheOldFileWhole) {
  const yk6d::test::TempDir scratch("yk6d_atomic_kill");
  const fs::path& dir = scratch.path();
  const fs::path p = dir / "last.pt";
  ASSERT_TRUE(yk6d::writeTextAtomic(p, "complete checkpoint"));
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    (void)yk6d::writeAtomicWith(p, [](const std::string& tmp) -> yk6d::Result<bool> {
      std::ofstream f(tmp);
      f << "half a chec" << std::flush;
      ::raise(SIGKILL);
      return true;
    });
    ::_exit(0);
  }
  int status = 0;
  ::waitpid(child, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status));
  EXPECT_EQ(slurp(p), "complete checkpoint");
  // Two processes (or threads) never share a temporary name.
  std::string other_thread;
  std::thread([&] { other_thread = yk6d::atomicTempName(p); }).join();
  EXPECT_NE(yk6d::atomicTempName(p), other_thread);
  EXPECT_NE(yk6d::atomicTempName(p).find(".tmp." + std::to_string(::getpid()) + "."), std::string::npos);
  EXPECT_EQ(fs::path(yk6d::atomicTempName(p)).parent_path(), dir) << "beside the target, so rename is atomic";

  // The killed writer's temporary is still there; a resumed run removes it and nothing else.
  EXPECT_EQ(filesIn(dir), 2u);
  EXPECT_TRUE(yk6d::isAtomicTempName(fs::path(yk6d::atomicTempName(p)).filename().string()));
  EXPECT_TRUE(yk6d::isAtomicTempName(fs::path(other_thread).filename().string()));
  const std::vector<std::string> kept = {"notes.tmp", "a.tmp.12", "a.tmp.12.x", "a.tmp.x.12", ".tmp.1.2", "a.tmp..2", "a.tmp.1."};
  for (const auto& name : kept) {
    EXPECT_FALSE(yk6d::isAtomicTempName(name)) << name;
    std::ofstream(dir / name) << "not a temporary";
  }
  fs::create_directories(dir / "sub");
  std::ofstream(dir / "sub" / "000001.png.tmp.41.7") << "half";
  EXPECT_EQ(yk6d::removeAtomicTemps(dir).take(), 2) << "the killed writer's, and one in a subfolder";
  EXPECT_EQ(slurp(p), "complete checkpoint");
  EXPECT_EQ(filesIn(dir), 2u + kept.size()) << "last.pt, the kept names and sub/";
  EXPECT_TRUE(fs::is_empty(dir / "sub"));
  EXPECT_EQ(yk6d::removeAtomicTemps(dir / "missing").take(), 0);
}

// ---------------------------------------------------------------------------------------------- one writer per folder

TEST(FileLock, SecondWriterIsRefusedAndNamesTheFirst) {
  const yk6d::test::TempDir scratch("yk6d_lock");
  const fs::path& dir = scratch.path();
  const fs::path p = dir / ".lock";
  {
    auto first = FileLock::acquire(p, FileLock::Mode::kExclusive, "first writer").take();
    // flock(2) locks belong to an open file, so a second open in this process conflicts as another process would.
    auto second = FileLock::acquire(p, FileLock::Mode::kExclusive, "second writer");
    ASSERT_FALSE(second);
    EXPECT_NE(second.error().find("in use by pid " + std::to_string(::getpid())), std::string::npos) << second.error();
    EXPECT_NE(second.error().find("(first writer)"), std::string::npos) << second.error();
    EXPECT_FALSE(FileLock::acquire(p, FileLock::Mode::kShared, "a shard"));
  }
  EXPECT_FALSE(fs::exists(p)) << "a released lock removes its file";
  {
    // Shards share the folder lock; a whole run is refused while any shard holds it.
    auto a = FileLock::acquire(p, FileLock::Mode::kShared, "shard 0").take();
    auto b = FileLock::acquire(p, FileLock::Mode::kShared, "shard 1").take();
    auto whole = FileLock::acquire(p, FileLock::Mode::kExclusive, "whole");
    ASSERT_FALSE(whole);
    a.release();
    EXPECT_TRUE(fs::exists(p)) << "shard 1 still holds it";
    EXPECT_FALSE(FileLock::acquire(p, FileLock::Mode::kExclusive, "whole"));
  }
  EXPECT_FALSE(fs::exists(p));
  EXPECT_TRUE(FileLock::acquire(p, FileLock::Mode::kExclusive, "after").take().held());
}

TEST(FileLock, StaleLockOfAKilledWriterIsTakenOver) {
  const yk6d::test::TempDir scratch("yk6d_lock_kill");
  const fs::path& dir = scratch.path();
  const fs::path p = dir / ".lock";
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    auto lock = FileLock::acquire(p, FileLock::Mode::kExclusive, "child");
    const char c = lock ? 'y' : 'n';
    if (::write(ready[1], &c, 1) != 1) ::_exit(3);
    ::pause();
    ::_exit(0);
  }
  char c = 0;
  ASSERT_EQ(::read(ready[0], &c, 1), 1);
  ASSERT_EQ(c, 'y');
  auto busy = FileLock::acquire(p, FileLock::Mode::kExclusive, "parent");
  ASSERT_FALSE(busy);
  EXPECT_NE(busy.error().find("pid " + std::to_string(child)), std::string::npos) << busy.error();
  ::kill(child, SIGKILL);
  int status = 0;
  ::waitpid(child, &status, 0);
  EXPECT_TRUE(fs::exists(p)) << "SIGKILL leaves the file behind";
  auto taken = FileLock::acquire(p, FileLock::Mode::kExclusive, "parent");
  EXPECT_TRUE(taken) << (taken ? "" : taken.error());
  ::close(ready[0]);
  ::close(ready[1]);
}
