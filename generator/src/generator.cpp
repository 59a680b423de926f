#include "yk6d/generator/generator.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <list>
#include <map>
#include <mutex>
#include <random>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <thread>

#include "yk6d/core/thread_nice.hpp"
#include "yk6d/generator/augment.hpp"
#include "yk6d/generator/backgrounds.hpp"
#include "yk6d/geometry/depth.hpp"
#include "yk6d/geometry/keypoints.hpp"
#include "yk6d/model/assets.hpp"
#include "yk6d/model/primitives.hpp"
#include "yk6d/model/simplify.hpp"
#include "yk6d/renderer/renderer.hpp"

namespace yk6d::generator {

namespace fs = std::filesystem;

namespace {

// "name", "path/to/mesh.ply" or "path/to/mesh.obj:cm".
Result<model::Model> resolveModel(const std::string& spec, const model::AssetRegistry* registry, double diameter = 0,
                                  bool missing_textures_ok = false) {
  std::string name = spec;
  model::LoadOptions opts;
  opts.diameter = diameter;
  opts.missing_textures_ok = missing_textures_ok;
  const auto colon = spec.rfind(':');
  if (colon != std::string::npos) {
    if (auto u = model::parseUnit(spec.substr(colon + 1))) {
      opts.unit = u;
      name = spec.substr(0, colon);
    }
  }
  if (registry) {
    if (const model::AssetEntry* e = registry->find(name)) return model::loadEntry(*e, opts);
  }
  return model::loadModelByNameOrPath(name, opts);
}

// Each loader warning once per process: training opens three generators (stream, validation, calibration).
void warnOnce(const std::vector<std::string>& warnings) {
  static std::mutex mu;
  static std::set<std::string> said;
  const std::lock_guard<std::mutex> lock(mu);
  for (const auto& w : warnings)
    if (said.insert(w).second) std::fprintf(stderr, "warning: %s\n", w.c_str());
}

// Pixel bounds of the projected 3D box (a superset of the silhouette); empty if any corner is behind the camera.
cv::Rect2d projectedBounds(const geometry::Box3& box, const geometry::Pose& pose, double scale, const geometry::PinholeCamera& cam) {
  double u0 = 1e30, v0 = 1e30, u1 = -1e30, v1 = -1e30;
  for (int i = 0; i < geometry::kNumCorners; ++i) {
    const Eigen::Vector3d p = pose.apply(box.corner(i) * scale);
    if (p.z() <= 1e-3) return {-1e6, -1e6, 2e6, 2e6};  // straddles the camera plane: assume it covers everything
    const Eigen::Vector2d uv = cam.project(p);
    u0 = std::min(u0, uv.x()), v0 = std::min(v0, uv.y()), u1 = std::max(u1, uv.x()), v1 = std::max(v1, uv.y());
  }
  return {u0 - 1, v0 - 1, u1 - u0 + 2, v1 - v0 + 2};
}

// A skin for clutter: half the time a crop of a background photo (an object-sized part of it), else a
// procedural texture.
model::Texture clutterTexture(std::mt19937_64& rng, BackgroundPhotos& photos) {
  constexpr int kTexture = 128;  // texture side, pixels
  auto u01 = [&] { return std::uniform_real_distribution<double>(0.0, 1.0)(rng); };
  const int n_photos = static_cast<int>(photos.files().size());
  const bool photo = n_photos > 0 && u01() < 0.5;
  cv::Mat bgr;
  if (photo) {
    BackgroundDraw d;
    d.photo = std::uniform_int_distribution<int>(0, n_photos - 1)(rng);
    const double side = 0.15 + 0.45 * u01();
    const double x0 = u01() * (1 - side);
    const double y0 = u01() * (1 - side);
    d.crop = {x0, y0, side, side};
    bgr = photos.frame(d, kTexture, kTexture);
  } else {
    bgr = proceduralBackground(rng() | 1, kTexture, kTexture);
  }
  cv::Mat rgba;
  cv::cvtColor(bgr, rgba, cv::COLOR_BGR2RGBA);
  model::Texture tex;
  tex.width = tex.height = kTexture;
  tex.rgba.assign(rgba.datastart, rgba.dataend);
  tex.source = photo ? "<crop of a background photo>" : "<procedural texture>";
  return tex;
}

// The procedural distractors of one seed (distractor_primitives): the shapes in turn, each in random
// proportions and a clutter skin.
Result<std::vector<model::Model>> primitivePool(const GeneratorConfig& cfg, std::uint64_t seed, BackgroundPhotos& photos) {
  std::vector<model::Model> pool;
  if (cfg.distractor_primitives <= 0) return pool;
  std::mt19937_64 rng(imageSeed(seed, -1));  // index -1: the stream of no image
  auto u01 = [&] { return std::uniform_real_distribution<double>(0.0, 1.0)(rng); };
  try {
    for (int k = 0; k < cfg.primitive_pool; ++k) {
      Eigen::Vector3d size_m;  // the sampler rescales it to a distractor diameter; the proportions stay
      for (int a = 0; a < 3; ++a) size_m[a] = 0.15 * (0.25 + 0.75 * u01());
      model::Texture tex = clutterTexture(rng, photos);
      pool.push_back(model::makePrimitive(static_cast<model::Primitive>(k % model::kNumPrimitives), size_m, std::move(tex)));
    }
  } catch (const std::exception& e) {
    return makeError("distractor_primitives", e.what());
  }
  return pool;
}

// The decoys of one seed (decoys): kDecoySkins per target, each a copy of the target with its every material
// white and one clutter skin. Vertices of untextured parts (or of an untextured mesh) get a planar map (x, y over
// the box), so that the skin covers them too.
constexpr int kDecoySkins = 8;
Result<std::vector<model::Model>> decoyPool(const GeneratorConfig& cfg, std::uint64_t seed, const std::vector<model::Model>& targets,
                                            BackgroundPhotos& photos) {
  std::vector<model::Model> pool;
  if (cfg.decoys <= 0 || targets.empty()) return pool;
  std::mt19937_64 rng(imageSeed(seed, -2));  // index -2: the decoys' own stream
  try {
    for (size_t k = 0; k < kDecoySkins * targets.size(); ++k) {
      model::Model m = targets[k % targets.size()];
      m.name = "decoy of " + m.name;
      model::Mesh& mesh = m.mesh;
      std::vector<bool> planar(mesh.positions.size(), !m.textured);
      for (const auto& sm : mesh.submeshes) {
        const bool untextured = sm.material < 0 || sm.material >= static_cast<int>(mesh.materials.size()) ||
                                mesh.materials[static_cast<size_t>(sm.material)].texture < 0;
        if (untextured)
          for (std::uint32_t i = sm.first_index; i < sm.first_index + sm.index_count; ++i) planar[mesh.indices[i]] = true;
      }
      const Eigen::Vector3f lo = m.box.min.cast<float>(), ext = (m.box.max - m.box.min).cast<float>().cwiseMax(1e-6f);
      for (size_t i = 0; i < mesh.positions.size(); ++i)
        if (planar[i]) mesh.uvs[i] = {(mesh.positions[i].x() - lo.x()) / ext.x(), (mesh.positions[i].y() - lo.y()) / ext.y()};
      mesh.textures.assign(1, clutterTexture(rng, photos));
      if (mesh.materials.empty()) mesh.materials.emplace_back();
      for (auto& mat : mesh.materials) {
        mat.diffuse = Eigen::Vector3f::Ones();
        mat.texture = 0;
        mat.opacity = 1.0f;
      }
      mesh.colors.assign(mesh.positions.size(), Eigen::Vector4f::Ones());
      m.textured = true;
      m.vertex_colors = false;
      pool.push_back(std::move(m));
    }
  } catch (const std::exception& e) {
    return makeError("decoys", e.what());
  }
  return pool;
}

}  // namespace

struct Generator::Impl {
  GeneratorConfig cfg;
  std::uint64_t seed = 0;
  std::vector<model::Model> targets, distractors;
  std::vector<int> obj_ids;
  std::unique_ptr<BackgroundPhotos> backgrounds;
  std::vector<std::unique_ptr<renderer::Renderer>> renderers;  // same meshes in the same order: same handles
  std::vector<std::unique_ptr<std::mutex>> render_mu;           // per renderer: one render() at a time on it
  std::vector<renderer::MeshHandle> target_meshes, distractor_meshes;
  std::unique_ptr<SceneSampler> sampler;
  std::vector<geometry::Keypoints3> target_kps;  // model frame
  GeneratorStats stats;

  cv::Mat backgroundRgba(const SceneSpec& s) {
    cv::Mat bgr;
    if (s.background.procedural != 0) {
      bgr = proceduralBackground(s.background.procedural, cfg.width, cfg.height);
    } else {
      const std::int64_t bad_before = backgrounds->unreadable();
      bgr = backgrounds->frame(s.background, cfg.width, cfg.height);
      stats.unreadable_backgrounds += backgrounds->unreadable() - bad_before;
    }
    cv::Mat rgba;
    cv::cvtColor(bgr, rgba, cv::COLOR_BGR2RGBA);
    return rgba;
  }
};

Generator::Generator(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Generator::Generator(Generator&&) noexcept = default;
Generator& Generator::operator=(Generator&&) noexcept = default;
Generator::~Generator() = default;

namespace {

// Runs `f` on a thread at `nice` (> 0), so that the threads it starts (Vulkan's) inherit it; at 0, here.
Result<bool> atNice(int nice, const std::function<Result<bool>()>& f) {
  if (nice <= 0) return f();
  Result<bool> out = true;
  std::thread maker([&] {
    setThisThreadNice(nice);
    out = f();
  });
  maker.join();
  return out;
}

}  // namespace

Result<Generator> Generator::create(const GeneratorConfig& cfg, std::uint64_t seed) {
  auto valid = cfg.validate();
  if (!valid) return Error{valid.error()};
  auto impl = std::make_unique<Impl>();
  impl->cfg = cfg;
  impl->seed = seed;
  const std::string root = cfg.assets.empty() ? model::AssetRegistry::defaultRoot() : cfg.assets;
  std::optional<model::AssetRegistry> registry;
  if (auto r = model::AssetRegistry::open(root)) registry = std::move(r).value();
  else if (!cfg.assets.empty()) return Error{r.error()};
  for (const auto& name : cfg.objects) {
    auto m = resolveModel(name, registry ? &*registry : nullptr, cfg.target_size);
    if (!m) return makeError("objects", m.error());
    warnOnce(m->warnings);
    impl->targets.push_back(std::move(m).value());
  }
  for (const auto& name : cfg.distractors) {
    // A distractor whose package lacks a texture file is still clutter: drawn in its material colours.
    auto m = resolveModel(name, registry ? &*registry : nullptr, /*diameter=*/0, /*missing_textures_ok=*/true);
    if (!m) return makeError("distractors", m.error());
    warnOnce(m->warnings);
    impl->distractors.push_back(std::move(m).value());
  }
  if (!cfg.distractor_assets.empty()) {
    // Every model of another pack as clutter: the more kinds of not-the-object, the fewer false positives.
    auto pack = model::AssetRegistry::open(cfg.distractor_assets);
    if (!pack) return makeError("distractor_assets", pack.error());
    std::set<std::string> target_paths, target_names;
    for (const auto& t : impl->targets) {
      std::error_code ec;
      target_paths.insert(fs::weakly_canonical(t.path, ec).string());
      target_names.insert(t.name);
    }
    model::LoadOptions opts;
    opts.missing_textures_ok = true;
    int added = 0;
    for (const auto& e : pack->entries()) {
      std::error_code ec;
      // A target is never its own clutter, by file or by name (a cache holds copies of the bundled models).
      if (target_names.count(e.name) || target_paths.count(fs::weakly_canonical(e.path, ec).string())) continue;
      auto m = model::loadEntry(e, opts);
      if (!m) return makeError("distractor_assets", m.error());
      warnOnce(m->warnings);
      impl->distractors.push_back(std::move(m).value());
      ++added;
    }
    if (added == 0) return makeError("distractor_assets", cfg.distractor_assets + ": no model besides the targets");
  }
  {
    std::vector<double> diameters;
    for (const auto& t : impl->targets) diameters.push_back(t.diameter);
    if (auto r = resolveDepthRange(impl->cfg, diameters); !r) return Error{r.error()};
    std::vector<Eigen::Vector3d> sizes;
    for (const auto& t : impl->targets) sizes.push_back(t.box.size());
    resolveTargetsPerImage(impl->cfg, sizes);
  }
  impl->obj_ids = cfg.obj_ids;
  if (impl->obj_ids.empty())
    for (size_t i = 0; i < cfg.objects.size(); ++i) impl->obj_ids.push_back(static_cast<int>(i) + 1);
  auto photos = BackgroundPhotos::open(backgroundsFolder(cfg), static_cast<size_t>(cfg.background_cache));
  if (!photos) return Error{photos.error()};
  impl->backgrounds = std::make_unique<BackgroundPhotos>(std::move(photos).value());
  // Procedural distractors go after the distractor models: the sampler numbers them so.
  std::vector<double> distractor_diameters, primitive_diameters;
  for (const auto& m : impl->distractors) distractor_diameters.push_back(m.diameter);
  auto pool = primitivePool(cfg, seed, *impl->backgrounds);
  if (!pool) return Error{pool.error()};
  for (auto& m : pool.value()) {
    primitive_diameters.push_back(m.diameter);
    impl->distractors.push_back(std::move(m));
  }
  auto decoys = decoyPool(cfg, seed, impl->targets, *impl->backgrounds);  // after the primitives: the sampler numbers them so
  if (!decoys) return Error{decoys.error()};
  const int n_decoys = static_cast<int>(decoys->size());
  for (auto& m : decoys.value()) impl->distractors.push_back(std::move(m));
  const size_t first_decoy = impl->distractors.size() - static_cast<size_t>(n_decoys);

  // With `nice`, the renderers (and the threads Vulkan starts for them) are made on a thread at that nice.
  auto build_renderers = [&]() -> Result<bool> {
    for (int k = 0; k < cfg.renderers; ++k) {
      // "auto" defers to $YK6D_VK_DEVICE, then the renderer's own preference (GPU, else lavapipe).
      renderer::RendererBuilder builder;
      builder.maxFramesInFlight(8);
      if (cfg.device != "auto") builder.device(cfg.device);
      auto r = builder.build();
      if (!r) return Error{r.error()};
      auto rend = std::make_unique<renderer::Renderer>(std::move(r).value());
      for (int pass = 0; pass < 2; ++pass) {
        const auto& models = pass == 0 ? impl->targets : impl->distractors;
        for (size_t i = 0; i < models.size(); ++i) {
          const model::Model& m = models[i];
          // Distractors only need a plausible silhouette: simplify big meshes (geometry is serial on lavapipe).
          // Targets and decoys keep every triangle: a decoy must differ from a target by its skin alone.
          const bool exact = pass == 0 || i >= first_decoy;
          auto h = exact ? rend->addMesh(m.mesh) : rend->addMesh(model::simplified(m.mesh, static_cast<std::size_t>(cfg.distractor_max_triangles)));
          if (!h) return makeError(m.path, h.error());
          if (k == 0) (pass == 0 ? impl->target_meshes : impl->distractor_meshes).push_back(h.value());
        }
      }
      impl->renderers.push_back(std::move(rend));
      impl->render_mu.push_back(std::make_unique<std::mutex>());
    }
    return true;
  };
  if (auto built = atNice(cfg.nice, build_renderers); !built) return Error{built.error()};
  for (const auto& m : impl->targets) impl->target_kps.push_back(geometry::modelKeypoints(m.box));
  std::vector<Eigen::Matrix3d> target_front;
  for (const auto& m : impl->targets) target_front.push_back(viewFront(impl->cfg, m.box.size()));
  impl->sampler = std::make_unique<SceneSampler>(impl->cfg, static_cast<int>(impl->targets.size()),
                                                 static_cast<int>(impl->backgrounds->files().size()), distractor_diameters,
                                                 primitive_diameters, n_decoys, std::move(target_front));
  return Generator(std::move(impl));
}

Result<std::vector<RenderedImage>> Generator::render(const std::vector<std::int64_t>& indices, int renderer) {
  std::vector<SceneSpec> specs;
  try {
    for (std::int64_t i : indices) specs.push_back(impl_->sampler->sample(imageSeed(impl_->seed, i)));
  } catch (const std::exception& e) {
    return Error{e.what()};
  }
  return renderScenes(std::move(specs), indices, renderer);
}

Result<std::vector<RenderedImage>> Generator::renderScenes(std::vector<SceneSpec> specs, const std::vector<std::int64_t>& indices, int renderer) {
  Impl& g = *impl_;
  if (renderer < 0 || renderer >= static_cast<int>(g.renderers.size())) return makeError("generator", "no such renderer");
  if (specs.size() != indices.size()) return makeError("generator", "one index per scene");
  for (const auto& s : specs)
    if (s.camera.width != g.cfg.width || s.camera.height != g.cfg.height) return makeError("generator", "a scene's camera is not the config's image size");
  // Two callers on one renderer (two Streams on one Generator) take turns instead of racing on its Vulkan state.
  std::lock_guard<std::mutex> renderer_lock(*g.render_mu[static_cast<size_t>(renderer)]);
  const auto t_start = std::chrono::steady_clock::now();
  std::vector<RenderedImage> out(indices.size());
  std::vector<cv::Mat> backgrounds(indices.size());
  std::vector<renderer::Frame> frames;
  // A target rendered alone, on one image-sized tile of bop_toolkit's canvas (3x3 images, the image in the
  // middle): the middle tile for its amodal mask when another instance may hide part of it, the others for
  // the part of its silhouette beyond the border, which BOP's px_count_all, visib_fract and bbox_obj count.
  struct AmodalJob {
    size_t image, target, frame;
    int tile_x, tile_y;  // -1, 0, 1: the tile's offset in image widths and heights
  };
  std::vector<AmodalJob> amodal_jobs;
  try {
    for (size_t i = 0; i < indices.size(); ++i) {
      out[i].index = indices[i];
      out[i].spec = std::move(specs[i]);
      backgrounds[i] = g.backgroundRgba(out[i].spec);
    }
  } catch (const std::exception& e) {
    return Error{e.what()};
  }
  const auto t_backgrounds = std::chrono::steady_clock::now();
  for (size_t i = 0; i < indices.size(); ++i) {
    const SceneSpec& s = out[i].spec;
    renderer::Frame f;
    f.camera = s.camera;
    f.lights = s.lights;
    f.ambient = s.ambient;
    f.background_pixels = backgrounds[i].data;
    std::vector<cv::Rect2d> bounds;
    std::vector<double> z_near, z_far;  // depth range each instance can occupy (centre depth -+ radius)
    std::uint16_t id = 1;
    auto add = [&](const PlacedObject& o, renderer::MeshHandle mesh, const model::Model& m, bool target) {
      renderer::Instance inst;
      inst.exact_depth = target;  // distractor depth only decides occlusion; skip the costly exact path
      inst.mesh = mesh;
      inst.pose = o.pose;
      inst.scale = o.scale;
      inst.id = id++;
      inst.material = o.material;
      f.instances.push_back(inst);
      bounds.push_back(projectedBounds(m.box, o.pose, o.scale, s.camera));
      const double radius = 0.5 * m.box.size().norm() * o.scale;  // origin = box centre: the box's half diagonal bounds it
      z_near.push_back(o.pose.t_m2c.z() - radius);
      z_far.push_back(o.pose.t_m2c.z() + radius);
    };
    for (const auto& t : s.targets) add(t, g.target_meshes[t.object], g.targets[t.object], true);
    for (const auto& d : s.distractors) add(d, g.distractor_meshes[d.object], g.distractors[d.object], false);
    frames.push_back(f);
    // A target needs its own (amodal) render only if another instance may hide part of it: its projected
    // box overlaps the target's and it is not entirely behind the target.
    for (size_t t = 0; t < s.targets.size(); ++t) {
      bool overlap = false;
      for (size_t o = 0; o < bounds.size() && !overlap; ++o)
        overlap = o != t && (bounds[o] & bounds[t]).area() > 0 && z_near[o] < z_far[t];
      if (overlap) amodal_jobs.push_back({i, t, 0, 0, 0});
      // Tiles around the image that the projected box reaches.
      const double W = s.camera.width, H = s.camera.height;
      for (int ty = -1; ty <= 1; ++ty)
        for (int tx = -1; tx <= 1; ++tx)
          if ((tx != 0 || ty != 0) && (bounds[t] & cv::Rect2d(tx * W - 0.5, ty * H - 0.5, W, H)).area() > 0)
            amodal_jobs.push_back({i, t, 0, tx, ty});
    }
  }
  // Amodal frames go after the visible ones (all image-sized, so they batch together).
  for (auto& job : amodal_jobs) {
    job.frame = frames.size();
    renderer::Frame alone;
    alone.camera = frames[job.image].camera;
    alone.camera.K(0, 2) -= job.tile_x * alone.camera.width;  // the tile's pixel (0, 0) is the image's (tile_x W, tile_y H)
    alone.camera.K(1, 2) -= job.tile_y * alone.camera.height;
    alone.instances = {frames[job.image].instances[job.target]};
    alone.read_color = alone.read_depth = false;  // only the mask is needed
    frames.push_back(alone);
  }
  std::vector<renderer::FrameResult> results;
  auto ok = g.renderers[static_cast<size_t>(renderer)]->render(frames, results);
  if (!ok) return Error{ok.error()};
  const int W = g.cfg.width, H = g.cfg.height;
  for (size_t i = 0; i < indices.size(); ++i) {
    renderer::FrameResult& res = results[i];
    RenderedImage& ri = out[i];
    cv::Mat rgba(H, W, CV_8UC4, res.rgba.data());
    cv::cvtColor(rgba, ri.rgb, cv::COLOR_RGBA2BGR);
    ri.depth = cv::Mat(H, W, CV_32F, res.depth.data()).clone();
    ri.ids = cv::Mat(H, W, CV_16U, res.ids.data()).clone();
    ri.amodal.resize(ri.spec.targets.size());
    ri.canvas.assign(ri.spec.targets.size(), cv::Mat());
    for (size_t t = 0; t < ri.spec.targets.size(); ++t) ri.amodal[t] = (ri.ids == static_cast<int>(t + 1));
  }
  for (const auto& job : amodal_jobs) {
    const renderer::FrameResult& res = results[job.frame];
    const cv::Mat silhouette = cv::Mat(H, W, CV_16U, const_cast<std::uint16_t*>(res.ids.data())) != 0;
    if (job.tile_x == 0 && job.tile_y == 0) {
      out[job.image].amodal[job.target] = silhouette;
      continue;
    }
    if (cv::countNonZero(silhouette) == 0) continue;
    cv::Mat& canvas = out[job.image].canvas[job.target];
    if (canvas.empty()) canvas = cv::Mat::zeros(3 * H, 3 * W, CV_8U);  // finish() fills the middle with the mask
    silhouette.copyTo(canvas(cv::Rect((job.tile_x + 1) * W, (job.tile_y + 1) * H, W, H)));
  }
  g.stats.amodal_renders += static_cast<std::int64_t>(amodal_jobs.size());
  g.stats.render_us += std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - t_start).count();
  g.stats.background_us += std::chrono::duration_cast<std::chrono::microseconds>(t_backgrounds - t_start).count();
  return out;
}

Sample Generator::finish(RenderedImage&& r) const {
  Impl& g = *impl_;  // finish() changes nothing but the (atomic) stats
  const auto t_start = std::chrono::steady_clock::now();
  Sample s;
  s.index = r.index;
  s.scene_id = static_cast<int>(r.index / g.cfg.images_per_scene);
  s.im_id = static_cast<int>(r.index % g.cfg.images_per_scene);
  s.camera = r.spec.camera;
  s.rgb = std::move(r.rgb);
  s.depth = std::move(r.depth);
  for (size_t t = 0; t < r.spec.targets.size(); ++t) {
    const PlacedObject& o = r.spec.targets[t];
    InstanceLabel l;
    l.obj_id = g.obj_ids[o.object];
    l.pose = o.pose;
    l.mask = std::move(r.amodal[t]);
    l.mask_visib = (r.ids == static_cast<int>(t + 1));
    if (!r.canvas[t].empty()) {
      l.mask_canvas = std::move(r.canvas[t]);
      l.mask.copyTo(l.mask_canvas(cv::Rect(s.camera.width, s.camera.height, s.camera.width, s.camera.height)));
    }
    const auto kps_cam = geometry::keypointsInCamera(g.target_kps[o.object], o.pose);
    for (int k = 0; k < geometry::kNumKeypoints; ++k) {
      l.keypoints[k].z = kps_cam[k].z();
      l.keypoints[k].uv = s.camera.project(kps_cam[k]);
      l.keypoints[k].visibility = keypointVisibility(l.keypoints[k].uv, kps_cam[k].z(), s.depth, g.cfg.visib_tolerance);
    }
    updateMaskStatistics(l);
    s.instances.push_back(std::move(l));
  }
  applyAugment(s, r.spec.augment, g.cfg);
  GeneratorStats& stats = g.stats;
  ++stats.images;
  stats.finish_us += std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - t_start).count();
  for (const auto& l : s.instances)
    if (l.px_count_visib == 0) ++stats.invisible_targets;
  return s;
}

Result<std::vector<Sample>> Generator::generate(const std::vector<std::int64_t>& indices) {
  auto rendered = render(indices);
  if (!rendered) return Error{rendered.error()};
  std::vector<Sample> out;
  for (auto& r : rendered.value()) out.push_back(finish(std::move(r)));
  return out;
}

Result<bop::Writer> Generator::createWriter(const std::string& dataset_dir) const {
  const GeneratorConfig& cfg = impl_->cfg;
  std::vector<std::pair<int, const model::Model*>> models;
  for (size_t i = 0; i < impl_->targets.size(); ++i) models.emplace_back(impl_->obj_ids[i], &impl_->targets[i]);
  bop::WriterOptions wo;
  wo.split = cfg.split;
  wo.images_per_scene = cfg.images_per_scene;
  wo.jpeg_quality = cfg.jpeg_quality;
  wo.depth_scale = cfg.depth_scale;
  const auto cam = geometry::PinholeCamera::fromIntrinsics(cfg.fx, cfg.fy, cfg.cx, cfg.cy, cfg.width, cfg.height);
  return bop::Writer::create(dataset_dir, wo, models, cam);
}

const GeneratorConfig& Generator::config() const { return impl_->cfg; }
const std::vector<model::Model>& Generator::targets() const { return impl_->targets; }
const std::vector<int>& Generator::objIds() const { return impl_->obj_ids; }
const std::vector<model::Model>& Generator::distractors() const { return impl_->distractors; }
const std::vector<std::string>& Generator::backgroundFiles() const { return impl_->backgrounds->files(); }
const GeneratorStats& Generator::stats() const { return impl_->stats; }
std::string Generator::deviceName() const { return impl_->renderers.front()->device().name; }
int Generator::renderers() const { return static_cast<int>(impl_->renderers.size()); }

}  // namespace yk6d::generator
