// The heart of the suite: what the renderer draws agrees with geometry/'s analytic projection.
// Runs on lavapipe in CI with the Khronos validation layer on; the suite ends by asserting it said nothing.
#include <gtest/gtest.h>
#include <nanoflann.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "yk6d/geometry/geometry.hpp"
#include "yk6d/model/model.hpp"
#include "yk6d/renderer/projection.hpp"
#include "yk6d/renderer/renderer.hpp"

#include "device_selector.hpp"  // renderer/src: the device choice as a pure function

using namespace yk6d;
using geometry::PinholeCamera;
using geometry::Pose;

namespace {

const char* kModels[] = {"tetrapak", "iphone", "kalender", "teddyBear", "woodToy", "kitchenaid", "mamadeira", "desklamp"};
constexpr int kPosesPerModel = 100;

std::string modelPath(const std::string& name) {
  const std::string file = name == "teddyBear" ? "teddyBear.obj" : name + ".obj";
  return std::string(YK6D_ASSETS_DIR) + "/models/" + name + "/" + file;
}

// One renderer and the bundled models for the whole suite (building Vulkan state per test is slow).
struct Shared {
  renderer::Renderer r;
  std::vector<model::Model> models;
  std::vector<renderer::MeshHandle> handles;
  renderer::MeshHandle disc = 0;  // unit disc in the model XY plane (keypoint markers)
};

Shared& shared() {
  static Shared* s = [] {
    auto r = renderer::RendererBuilder().validation(true).build();
    if (!r) {
      ADD_FAILURE() << r.error();
      std::abort();
    }
    auto* sh = new Shared{std::move(r).value(), {}, {}, 0};
    for (const char* name : kModels) {
      sh->models.push_back(model::loadModel(modelPath(name)).take());
      sh->handles.push_back(sh->r.addMesh(sh->models.back().mesh).take());
    }
    model::Mesh disc;
    constexpr int kSeg = 48;
    disc.positions.emplace_back(0, 0, 0);
    for (int i = 0; i < kSeg; ++i) {
      const float a = 2.0f * static_cast<float>(M_PI) * i / kSeg;
      disc.positions.emplace_back(std::cos(a), std::sin(a), 0.0f);
    }
    for (int i = 0; i < kSeg; ++i) disc.indices.insert(disc.indices.end(), {0u, 1u + i, 1u + (i + 1) % kSeg});
    disc.normals.assign(disc.positions.size(), Eigen::Vector3f(0, 0, -1));
    disc.materials.push_back(model::Material{});
    sh->disc = sh->r.addMesh(disc).take();
    return sh;
  }();
  return *s;
}

PinholeCamera randomCamera(std::mt19937& rng, int i) {
  const bool odd = i % 2 == 1;
  const int W = odd ? 333 : 640, H = odd ? 257 : 480;
  std::uniform_real_distribution<double> f(0.9 * W, 1.6 * W), ratio(0.85, 1.18), off(-0.12, 0.12);
  const double fx = f(rng);
  return PinholeCamera::fromIntrinsics(fx, fx * ratio(rng), W / 2.0 + off(rng) * W, H / 2.0 + off(rng) * H, W, H);
}

Eigen::Matrix3d randomRotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

// Object fills a fair part of the view; its origin projects inside the central part of the image.
Pose randomPose(std::mt19937& rng, const PinholeCamera& cam, double diameter) {
  std::uniform_real_distribution<double> dist(2.0, 4.5), u(0.3, 0.7), v(0.3, 0.7);
  const double z = diameter * dist(rng) * cam.fx() / cam.width;
  Pose p;
  p.R_m2c = randomRotation(rng);
  p.t_m2c = cam.backProject({u(rng) * cam.width, v(rng) * cam.height}, std::max(z, 0.1));
  return p;
}

renderer::Frame makeFrame(const PinholeCamera& cam) {
  renderer::Frame f;
  f.camera = cam;
  f.near_m = 0.01;
  f.far_m = 20.0;
  renderer::Light l;
  l.position_cam = Eigen::Vector3d(0.3, -0.5, 0.0);
  f.lights.push_back(l);
  return f;
}

// Renders model `mi` alone (id 1) at kPosesPerModel random cameras and poses.
std::vector<renderer::FrameResult> renderRandomPoses(Shared& sh, size_t mi, std::mt19937& rng, std::vector<PinholeCamera>& cams,
                                                     std::vector<Pose>& poses) {
  std::vector<renderer::Frame> frames;
  for (int pi = 0; pi < kPosesPerModel; ++pi) {
    cams.push_back(randomCamera(rng, pi));
    poses.push_back(randomPose(rng, cams.back(), sh.models[mi].diameter));
    renderer::Frame f = makeFrame(cams.back());
    renderer::Instance inst;
    inst.mesh = sh.handles[mi];
    inst.pose = poses.back();
    f.instances.push_back(inst);
    frames.push_back(f);
  }
  return sh.r.render(frames).take();
}

// CPU reference silhouette: pixel (u, v) is inside when its centre (u, v) lies in a projected triangle.
std::vector<std::uint8_t> cpuSilhouette(const model::Model& m, const Pose& pose, const PinholeCamera& cam) {
  std::vector<std::uint8_t> mask(static_cast<size_t>(cam.width) * cam.height, 0);
  std::vector<Eigen::Vector2d> px(m.mesh.positions.size());
  for (size_t i = 0; i < px.size(); ++i) px[i] = cam.project(pose.apply(m.mesh.positions[i].cast<double>()));
  const auto& idx = m.mesh.indices;
  for (size_t t = 0; t + 2 < idx.size(); t += 3) {
    const Eigen::Vector2d a = px[idx[t]], b = px[idx[t + 1]], c = px[idx[t + 2]];
    const double area = (b - a).x() * (c - a).y() - (b - a).y() * (c - a).x();
    if (std::abs(area) < 1e-12) continue;
    const int u0 = std::max(0, static_cast<int>(std::ceil(std::min({a.x(), b.x(), c.x()}))));
    const int u1 = std::min(cam.width - 1, static_cast<int>(std::floor(std::max({a.x(), b.x(), c.x()}))));
    const int v0 = std::max(0, static_cast<int>(std::ceil(std::min({a.y(), b.y(), c.y()}))));
    const int v1 = std::min(cam.height - 1, static_cast<int>(std::floor(std::max({a.y(), b.y(), c.y()}))));
    const double s = area > 0 ? 1.0 : -1.0;
    for (int v = v0; v <= v1; ++v) {
      for (int u = u0; u <= u1; ++u) {
        const Eigen::Vector2d p(u, v);
        auto edge = [&](const Eigen::Vector2d& e0, const Eigen::Vector2d& e1) {
          return s * ((e1 - e0).x() * (p - e0).y() - (e1 - e0).y() * (p - e0).x());
        };
        if (edge(a, b) >= 0 && edge(b, c) >= 0 && edge(c, a) >= 0) mask[static_cast<size_t>(v) * cam.width + u] = 1;
      }
    }
  }
  return mask;
}

Eigen::Vector2d centroid(const std::vector<std::uint8_t>& mask, int W) {
  double su = 0, sv = 0, n = 0;
  for (size_t i = 0; i < mask.size(); ++i)
    if (mask[i]) {
      su += static_cast<double>(i % W);
      sv += static_cast<double>(i / W);
      ++n;
    }
  return n > 0 ? Eigen::Vector2d(su / n, sv / n) : Eigen::Vector2d(NAN, NAN);
}

// Closest distance from p to triangle abc (Ericson, Real-Time Collision Detection, 5.1.5).
double pointTriangleDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                             const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return (p - a).norm();
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return (p - b).norm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return (p - (a + ab * (d1 / (d1 - d3)))).norm();
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return (p - c).norm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return (p - (a + ac * (d2 / (d2 - d6)))).norm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return (p - (b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))))).norm();
  const double denom = 1.0 / (va + vb + vc);
  return (p - (a + ab * (vb * denom) + ac * (vc * denom))).norm();
}

// Distance from points to a mesh: k-d tree over triangle centroids narrows the search; any triangle gives
// an upper bound, and a brute-force pass settles points whose bound exceeds the tolerance.
class MeshDistance {
 public:
  explicit MeshDistance(const model::Model& m) : m_(m) {
    const auto& idx = m.mesh.indices;
    for (size_t t = 0; t + 2 < idx.size(); t += 3)
      centroids_.push_back((m.mesh.positions[idx[t]] + m.mesh.positions[idx[t + 1]] + m.mesh.positions[idx[t + 2]]).cast<double>() / 3.0);
    tree_ = std::make_unique<Tree>(3, adaptor_, nanoflann::KDTreeSingleIndexAdaptorParams(10));
    tree_->buildIndex();
  }
  double distance(const Eigen::Vector3d& p, double tolerance) const {
    constexpr size_t k = 24;
    size_t ids[k];
    double d2[k];
    const size_t found = tree_->knnSearch(p.data(), k, ids, d2);
    double best = INFINITY;
    for (size_t i = 0; i < found; ++i) best = std::min(best, tri(ids[i], p));
    if (best > tolerance)
      for (size_t t = 0; t < centroids_.size(); ++t) best = std::min(best, tri(t, p));
    return best;
  }

 private:
  double tri(size_t t, const Eigen::Vector3d& p) const {
    const auto& idx = m_.mesh.indices;
    const auto& P = m_.mesh.positions;
    return pointTriangleDistance(p, P[idx[3 * t]].cast<double>(), P[idx[3 * t + 1]].cast<double>(), P[idx[3 * t + 2]].cast<double>());
  }
  struct Adaptor {
    const std::vector<Eigen::Vector3d>* pts;
    size_t kdtree_get_point_count() const { return pts->size(); }
    double kdtree_get_pt(size_t i, size_t d) const { return (*pts)[i][static_cast<int>(d)]; }
    template <class B> bool kdtree_get_bbox(B&) const { return false; }
  };
  using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Adaptor>, Adaptor, 3, size_t>;
  const model::Model& m_;
  std::vector<Eigen::Vector3d> centroids_;
  Adaptor adaptor_{&centroids_};
  std::unique_ptr<Tree> tree_;
};

// Every renderer test ends by checking that the validation layer (on for the whole suite) stayed silent.
class RendererTest : public ::testing::Test {
 protected:
  void TearDown() override { EXPECT_EQ(shared().r.validationMessages(), 0) << "Vulkan validation messages (see stderr)"; }
};

}  // namespace

TEST(Projection, ClipSpaceMatchesOpenCvPixelConvention) {
  std::mt19937 rng(7);
  for (int i = 0; i < 200; ++i) {
    PinholeCamera cam = randomCamera(rng, i);
    cam.K(0, 1) = (i % 3 == 0) ? 3.5 : 0.0;  // skew too
    const Eigen::Matrix4d P = renderer::projectionFromK(cam, 0.05, 10.0);
    std::uniform_real_distribution<double> xy(-0.4, 0.4), z(0.2, 5.0);
    const Eigen::Vector3d p(xy(rng), xy(rng), z(rng));
    const Eigen::Vector2d uv = renderer::clipToPixel(P * p.homogeneous(), cam.width, cam.height);
    EXPECT_NEAR((uv - cam.project(p)).norm(), 0.0, 1e-9);
    const Eigen::Vector4d clip = P * p.homogeneous();
    EXPECT_GT(clip.z() / clip.w(), 0.0);
    EXPECT_LT(clip.z() / clip.w(), 1.0);
  }
}

TEST_F(RendererTest, KeypointMarkersLandOnAnalyticProjections) {
  Shared& sh = shared();
  std::mt19937 rng(1234);
  constexpr double kMarkerPx = 5.0;  // marker radius in pixels (u direction)
  std::vector<double> errs;
  double sum_du = 0, sum_dv = 0;
  int n = 0;
  for (size_t mi = 0; mi < sh.models.size(); ++mi) {
    const auto kps_model = geometry::modelKeypoints(sh.models[mi].box);
    for (int pi = 0; pi < kPosesPerModel; ++pi) {
      const PinholeCamera cam = randomCamera(rng, pi);
      const Pose pose = randomPose(rng, cam, sh.models[mi].diameter);
      const auto kps_cam = geometry::keypointsInCamera(kps_model, pose);
      const auto kps_px = geometry::projectKeypoints(kps_model, pose, cam);
      // Place markers in as few frames as possible with no two closer than 3 radii in the same frame.
      std::vector<std::vector<int>> groups;
      for (int k = 0; k < geometry::kNumKeypoints; ++k) {
        const Eigen::Vector2d& p = kps_px[k];
        const double m = 2.0 * kMarkerPx;
        if (kps_cam[k].z() < 0.05 || p.x() < m || p.y() < m || p.x() > cam.width - 1 - m || p.y() > cam.height - 1 - m) continue;
        bool placed = false;
        for (auto& g : groups) {
          bool ok = true;
          for (int o : g) ok &= (kps_px[o] - p).norm() > 3.0 * kMarkerPx;
          if (ok) { g.push_back(k); placed = true; break; }
        }
        if (!placed) groups.push_back({k});
      }
      std::vector<renderer::Frame> frames;
      for (const auto& g : groups) {
        renderer::Frame f = makeFrame(cam);
        for (int k : g) {
          renderer::Instance inst;
          inst.mesh = sh.disc;
          inst.pose.t_m2c = kps_cam[k];  // fronto-parallel disc: its projection is an affine image, centre -> centre
          inst.scale = kMarkerPx * kps_cam[k].z() / cam.fx();
          inst.id = static_cast<std::uint16_t>(k + 1);
          f.instances.push_back(inst);
        }
        frames.push_back(f);
      }
      auto out = sh.r.render(frames).take();
      for (size_t fi = 0; fi < groups.size(); ++fi) {
        for (int k : groups[fi]) {
          double su = 0, sv = 0, cnt = 0;
          const auto& res = out[fi];
          for (int v = 0; v < res.height; ++v)
            for (int u = 0; u < res.width; ++u)
              if (res.idAt(u, v) == k + 1) { su += u; sv += v; ++cnt; }
          ASSERT_GT(cnt, 20) << "marker " << k << " missing";
          const double du = su / cnt - kps_px[k].x(), dv = sv / cnt - kps_px[k].y();
          errs.push_back(std::hypot(du, dv));
          sum_du += du;
          sum_dv += dv;
          ++n;
        }
      }
    }
  }
  ASSERT_GT(n, 8 * kPosesPerModel * 5);
  const double max_err = *std::max_element(errs.begin(), errs.end());
  double mean = 0;
  for (double e : errs) mean += e;
  mean /= n;
  RecordProperty("keypoints", n);
  std::printf("keypoints: %d  max %.4f px  mean %.4f px  bias u %+.4f v %+.4f px\n", n, max_err, mean, sum_du / n, sum_dv / n);
  EXPECT_LE(max_err, 0.5);
  EXPECT_LE(mean, 0.15);
  EXPECT_LT(std::abs(sum_du / n), 0.05);
  EXPECT_LT(std::abs(sum_dv / n), 0.05);
}

TEST_F(RendererTest, SilhouetteMatchesCpuRasterisation) {
  Shared& sh = shared();
  std::mt19937 rng(99);
  double worst_iou = 1, worst_centroid = 0;
  for (size_t mi = 0; mi < sh.models.size(); ++mi) {
    std::vector<Pose> poses;
    std::vector<PinholeCamera> cams;
    const auto out = renderRandomPoses(sh, mi, rng, cams, poses);
    for (int pi = 0; pi < kPosesPerModel; ++pi) {
      const auto ref = cpuSilhouette(sh.models[mi], poses[pi], cams[pi]);
      std::vector<std::uint8_t> got(ref.size());
      size_t inter = 0, uni = 0;
      for (size_t i = 0; i < ref.size(); ++i) {
        got[i] = out[pi].ids[i] == 1;
        inter += got[i] && ref[i];
        uni += got[i] || ref[i];
      }
      ASSERT_GT(uni, 100u);
      const double iou = static_cast<double>(inter) / uni;
      const double dc = (centroid(got, cams[pi].width) - centroid(ref, cams[pi].width)).norm();
      worst_iou = std::min(worst_iou, iou);
      worst_centroid = std::max(worst_centroid, dc);
      EXPECT_GE(iou, 0.98) << kModels[mi] << " pose " << pi;
      EXPECT_LE(dc, 0.1) << kModels[mi] << " pose " << pi;
    }
  }
  std::printf("silhouettes: worst IoU %.5f, worst centroid offset %.4f px\n", worst_iou, worst_centroid);
}

TEST_F(RendererTest, DepthIsMetric) {
  Shared& sh = shared();
  std::mt19937 rng(5);
  double worst = 0;
  size_t samples = 0;
  std::vector<double> all_d;
  for (size_t mi = 0; mi < sh.models.size(); ++mi) {
    MeshDistance md(sh.models[mi]);
    std::vector<Pose> poses;
    std::vector<PinholeCamera> cams;
    const auto out = renderRandomPoses(sh, mi, rng, cams, poses);
    for (int pi = 0; pi < kPosesPerModel; ++pi) {
      const auto& res = out[pi];
      std::vector<size_t> pix;
      for (size_t i = 0; i < res.ids.size(); ++i)
        if (res.ids[i] == 1) pix.push_back(i);
      ASSERT_FALSE(pix.empty());
      const Pose inv = poses[pi].inverse();
      const size_t step = std::max<size_t>(1, pix.size() / 60);
      for (size_t j = 0; j < pix.size(); j += step) {
        const size_t i = pix[j];
        const double z = res.depth[i];
        ASSERT_GT(z, 0.0);
        const Eigen::Vector3d p_cam = cams[pi].backProject({static_cast<double>(i % res.width), static_cast<double>(i / res.width)}, z);
        const double d = md.distance(inv.apply(p_cam), 1e-5);  // exact above 0.01 mm
        worst = std::max(worst, d);
        all_d.push_back(d);
        ++samples;
        const int pu = static_cast<int>(i % res.width), pv = static_cast<int>(i / res.width);
        bool boundary = false;
        for (auto [du, dv] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
          const int qu = pu + du, qv = pv + dv;
          boundary |= qu < 0 || qv < 0 || qu >= res.width || qv >= res.height || res.idAt(qu, qv) != 1;
        }
        EXPECT_LE(d, 1e-3) << kModels[mi] << " pose " << pi << " pixel " << pu << "," << pv << " boundary " << boundary
                           << " depth " << z;
      }
    }
  }
  std::sort(all_d.begin(), all_d.end());
  std::printf("depth: %zu samples, distance to mesh (exact above 0.01 mm): worst %.4f mm, 99.9%% %.4f mm, median %.5f mm\n", samples, worst * 1e3,
              all_d[all_d.size() * 999 / 1000] * 1e3, all_d[all_d.size() / 2] * 1e3);
}

TEST_F(RendererTest, ImageOrientationFollowsOpenCv) {
  Shared& sh = shared();
  const PinholeCamera cam = PinholeCamera::fromIntrinsics(500, 500, 319.5, 239.5, 640, 480);
  struct Case { Eigen::Vector3d t; bool right; bool lower; };
  const Case cases[] = {{{0.15, -0.1, 1.0}, true, false}, {{-0.15, -0.1, 1.0}, false, false},
                        {{0.15, 0.1, 1.0}, true, true}, {{-0.15, 0.1, 1.0}, false, true}};
  for (const auto& c : cases) {
    renderer::Frame f = makeFrame(cam);
    renderer::Instance inst;
    inst.mesh = sh.disc;
    inst.pose.t_m2c = c.t;
    inst.scale = 0.02;
    f.instances.push_back(inst);
    auto out = sh.r.render({f}).take();
    std::vector<std::uint8_t> m(out[0].ids.size());
    for (size_t i = 0; i < m.size(); ++i) m[i] = out[0].ids[i] != 0;
    const Eigen::Vector2d ctr = centroid(m, 640);
    EXPECT_EQ(ctr.x() > 319.5, c.right) << c.t.transpose();
    EXPECT_EQ(ctr.y() > 239.5, c.lower) << c.t.transpose();  // Y < 0 (up in OpenCV) -> upper half
  }
}

TEST_F(RendererTest, NearerModelOccludes) {
  Shared& sh = shared();
  const PinholeCamera cam = PinholeCamera::fromIntrinsics(600, 610, 300.2, 250.7, 640, 480);
  const size_t front = 4, back = 0;  // woodToy in front of tetrapak
  Pose pf, pb;
  pf.R_m2c = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 0.5).normalized()).toRotationMatrix();
  pf.t_m2c = {0.0, 0.0, 0.6};
  pb.R_m2c = Eigen::AngleAxisd(-0.7, Eigen::Vector3d(0.2, 1, 0).normalized()).toRotationMatrix();
  pb.t_m2c = {0.03, -0.02, 0.9};
  renderer::Frame f = makeFrame(cam);
  renderer::Instance a, b;
  a.mesh = sh.handles[back];
  a.pose = pb;
  a.id = 7;
  b.mesh = sh.handles[front];
  b.pose = pf;
  b.id = 3;
  f.instances = {a, b};  // far one first: the depth test, not draw order, must decide
  auto out = sh.r.render({f}).take()[0];
  const auto mf = cpuSilhouette(sh.models[front], pf, cam), mb = cpuSilhouette(sh.models[back], pb, cam);
  size_t overlap = 0, wrong = 0, back_only = 0, back_wrong = 0;
  for (size_t i = 0; i < mf.size(); ++i) {
    if (mf[i] && mb[i]) {
      ++overlap;
      wrong += out.ids[i] != 3;
      EXPECT_LT(out.depth[i], 0.75f);  // the nearer object's depth
    } else if (mb[i] && !mf[i]) {
      ++back_only;
      back_wrong += out.ids[i] != 7;
    }
  }
  ASSERT_GT(overlap, 500u);
  EXPECT_LE(static_cast<double>(wrong) / overlap, 0.01);
  EXPECT_LE(static_cast<double>(back_wrong) / back_only, 0.02);
}

TEST_F(RendererTest, BadInputIsAnErrorNotACrash) {
  Shared& sh = shared();
  renderer::Frame f = makeFrame(PinholeCamera::fromIntrinsics(500, 500, 0, 0, 0, 480));
  auto r0 = sh.r.render({f});
  ASSERT_FALSE(r0.ok());
  EXPECT_NE(r0.error().find("image size"), std::string::npos) << r0.error();
  f.camera = PinholeCamera::fromIntrinsics(500, 500, 0, 0, 1 << 20, 64);
  auto r1 = sh.r.render({f});
  ASSERT_FALSE(r1.ok());
  EXPECT_NE(r1.error().find("device limit"), std::string::npos) << r1.error();
  f.camera = PinholeCamera::fromIntrinsics(500, 500, 10, 10, 64, 64);
  renderer::Instance inst;
  inst.mesh = 9999;
  f.instances.push_back(inst);
  EXPECT_FALSE(sh.r.render({f}).ok());
  f.instances[0].mesh = sh.disc;
  f.instances[0].pose.t_m2c.x() = NAN;
  EXPECT_FALSE(sh.r.render({f}).ok());
  EXPECT_FALSE(sh.r.addMesh(model::Mesh{}).ok());
  const std::uint8_t px[4] = {1, 2, 3, 4};
  EXPECT_FALSE(sh.r.addBackground(0, 0, px).ok());
  auto none = renderer::RendererBuilder().device("no-such-device-xyz").build();
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.error().find("no device matches"), std::string::npos) << none.error();
}

TEST_F(RendererTest, BackgroundsLandPixelExact) {
  Shared& sh = shared();
  const int W = 333, H = 257;
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> byte(0, 255);
  std::vector<std::uint8_t> img(static_cast<size_t>(W) * H * 4);
  for (size_t i = 0; i < img.size(); ++i) img[i] = (i % 4 == 3) ? 255 : static_cast<std::uint8_t>(byte(rng));
  const renderer::TextureHandle tex = sh.r.addBackground(W, H, img.data()).take();
  renderer::Frame f = makeFrame(PinholeCamera::fromIntrinsics(300, 300, 166, 128, W, H));
  renderer::Instance inst;
  inst.mesh = sh.handles[4];
  inst.pose.t_m2c = {0, 0, 0.5};
  f.instances.push_back(inst);
  renderer::Frame f_copy = f, f_tex = f;
  f_copy.background_pixels = img.data();
  f_tex.background = tex;  // same size, full window: bilinear at texel centres returns the texels themselves
  auto out = sh.r.render({f_copy, f_tex}).take();
  for (int which = 0; which < 2; ++which) {
    size_t bg_pixels = 0, mismatches = 0, fg = 0;
    for (size_t p = 0; p < static_cast<size_t>(W) * H; ++p) {
      if (out[which].ids[p] != 0) { ++fg; continue; }
      ++bg_pixels;
      for (int c = 0; c < 3; ++c) mismatches += std::abs(out[which].rgba[p * 4 + c] - img[p * 4 + c]) > 1;
      EXPECT_EQ(out[which].depth[p], 0.0f);
    }
    EXPECT_GT(fg, 500u) << "the model must be drawn over the background";
    EXPECT_GT(bg_pixels, 50000u);
    EXPECT_EQ(mismatches, 0u) << (which == 0 ? "copied" : "sampled") << " background differs from its source";
  }
  // Both paths give the same frame.
  EXPECT_EQ(out[0].ids, out[1].ids);
}

// The device selector is a pure function over plain descriptions: the preference rules without Vulkan.
TEST(DeviceSelector, PreferencePicksTheExpectedCandidate) {
  using renderer::DeviceCandidate;
  const std::uint32_t v12 = renderer::kRequiredApiVersion, v13 = v12 + (1u << 12);
  const std::vector<DeviceCandidate> all = {{"llvmpipe (LLVM 15.0.6, 256 bits)", "cpu", v13, true},
                                            {"Intel(R) UHD Graphics 770", "integrated-gpu", v13, true},
                                            {"NVIDIA GeForce RTX 4090", "discrete-gpu", v12, true},
                                            {"Virtio GPU", "virtual-gpu", v13, true}};
  auto pick = [](const std::vector<DeviceCandidate>& c, const std::string& pref) {
    auto r = renderer::selectDevice(c, pref);
    EXPECT_TRUE(r.ok()) << pref << ": " << (r.ok() ? "" : r.error());
    return r.ok() ? static_cast<int>(r.value()) : -1;
  };
  EXPECT_EQ(pick(all, "cpu"), 0);
  EXPECT_EQ(pick(all, "gpu"), 2);   // discrete first
  EXPECT_EQ(pick(all, "auto"), 2);  // discrete > integrated > virtual > cpu
  EXPECT_EQ(pick(all, ""), 2);      // same as auto
  EXPECT_EQ(pick(all, "UHD"), 1);   // a substring of the name
  EXPECT_EQ(pick(all, "llvmpipe"), 0);
  EXPECT_EQ(pick(all, "Virtio"), 3);

  // Without a discrete GPU: "gpu" takes the first GPU listed, "auto" ranks integrated over virtual.
  const std::vector<DeviceCandidate> no_discrete = {all[0], all[3], all[1]};
  EXPECT_EQ(pick(no_discrete, "gpu"), 1);
  EXPECT_EQ(pick(no_discrete, "auto"), 2);
  // Only the CPU driver: "auto" falls back to it.
  EXPECT_EQ(pick({all[0]}, "auto"), 0);
  // Two names that match ("Graphics", "llvmpipe"): the first one listed.
  EXPECT_EQ(pick({all[2], all[1], all[0]}, "i"), 1);

  // Candidates below Vulkan 1.2 or without a graphics queue never qualify, whatever they would score.
  std::vector<DeviceCandidate> unfit = all;
  unfit[2].api_version = renderer::kRequiredApiVersion - (1u << 12);  // 1.1
  EXPECT_EQ(pick(unfit, "auto"), 1);
  unfit[1].has_graphics_queue = false;
  EXPECT_EQ(pick(unfit, "auto"), 3);
  EXPECT_EQ(pick(unfit, "gpu"), 3);
  EXPECT_FALSE(renderer::selectDevice(unfit, "NVIDIA").ok());
}

TEST(DeviceSelector, NoMatchIsAClearError) {
  const std::vector<renderer::DeviceCandidate> cpu_only = {{"llvmpipe (LLVM 15.0.6, 256 bits)", "cpu", renderer::kRequiredApiVersion, true}};
  for (const std::string pref : {"gpu", "no-such-device-xyz"}) {
    auto r = renderer::selectDevice(cpu_only, pref);
    ASSERT_FALSE(r.ok()) << pref;
    EXPECT_NE(r.error().find("no device matches '" + pref + "'"), std::string::npos) << r.error();
    EXPECT_NE(r.error().find("llvmpipe (LLVM 15.0.6, 256 bits)"), std::string::npos) << "names the devices: " << r.error();
  }
  auto none = renderer::selectDevice({}, "auto");
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.error().find("no device found"), std::string::npos) << none.error();
}

// Each renderer counts its own validation messages (the messenger's pUserData), so one renderer's mistake
// does not show up in another's count. A DrawData[] range above the device's maxStorageBufferRange (2^27 bytes
// on lavapipe) makes the layer complain while the noisy renderer is built; that message on stderr is expected.
TEST_F(RendererTest, ValidationMessagesArePerRenderer) {
  auto quiet = renderer::RendererBuilder().validation(true).maxFramesInFlight(1).build();
  ASSERT_TRUE(quiet.ok()) << quiet.error();
  constexpr int kTooManyDraws = 1 << 20;  // 160 MB of DrawData
  auto noisy = renderer::RendererBuilder().validation(true).maxFramesInFlight(1).maxDrawsPerFrame(kTooManyDraws).build();
  ASSERT_TRUE(noisy.ok()) << noisy.error();
  if (noisy->validationMessages() == 0) GTEST_SKIP() << "this device accepts a 160 MB storage buffer range: nothing to provoke";
  model::Mesh tri;
  tri.positions = {{-0.1f, -0.1f, 0.0f}, {0.1f, -0.1f, 0.0f}, {0.0f, 0.1f, 0.0f}};
  tri.indices = {0, 1, 2};
  renderer::Frame f = makeFrame(PinholeCamera::fromIntrinsics(100, 100, 31.5, 23.5, 64, 48));
  renderer::Instance inst;
  inst.mesh = quiet->addMesh(tri).take();
  inst.pose.t_m2c = {0, 0, 1};
  f.instances.push_back(inst);
  const auto out = quiet->render({f}).take();
  EXPECT_EQ(out[0].idAt(32, 24), 1) << "the quiet renderer still draws";
  EXPECT_EQ(quiet->validationMessages(), 0) << "the other renderer's messages leaked into this count";
  // TearDown checks that the suite's shared renderer stayed at 0 as well.
}
