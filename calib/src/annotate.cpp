#include "yk6d/calib/annotate.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/core/optim.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "yk6d/core/atomic_file.hpp"
#include "yk6d/core/stats.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/renderer/renderer.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/viz/overlay.hpp"

namespace yk6d::calib {
namespace fs = std::filesystem;

namespace {

geometry::Pose fromRvecTvec(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  geometry::Pose p;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) p.R_m2c(r, c) = R.at<double>(r, c);
    p.t_m2c[r] = tvec.at<double>(r);
  }
  return p;
}

// The generator set up to label one object seen by `cam` exactly as placed: no distractors, no augmentation.
generator::GeneratorConfig labelConfig(const geometry::PinholeCamera& cam, const std::string& model_path, const AnnotateOptions& opts) {
  generator::GeneratorConfig cfg;
  cfg.objects = {model_path};
  cfg.obj_ids = {opts.obj_id};
  cfg.distractors.clear();
  cfg.distractors_per_image = 0;
  cfg.targets_per_image = 1;
  cfg.width = cam.width;
  cfg.height = cam.height;
  cfg.fx = cam.fx();
  cfg.fy = cam.fy();
  cfg.cx = cam.cx();
  cfg.cy = cam.cy();
  cfg.d_min = 0.05;  // unused (the poses are given), but must be valid
  cfg.d_max = 20.0;
  cfg.hsv_h = cfg.hsv_s = cfg.hsv_v = 0;
  cfg.blur_prob = 0;
  cfg.noise_std = 0;
  cfg.split = opts.split;
  cfg.jpeg_quality = opts.jpeg_quality;
  cfg.renderers = 1;
  if (!opts.device.empty()) cfg.device = opts.device;
  return cfg;
}

}  // namespace

int AnnotateReport::written() const {
  return static_cast<int>(std::count_if(photos.begin(), photos.end(), [](const AnnotatedPhoto& p) { return p.used; }));
}

Result<BoardPose> boardPose(const BoardSpec& board, const geometry::PinholeCamera& camera, const BoardDetection& det, int min_corners) {
  if (board.type != BoardType::Charuco) return makeError("board", "a chessboard has no up, so it gives no board pose; annotate needs a charuco board");
  if (static_cast<int>(det.ids.size()) < min_corners)
    return makeError("board", det.ids.empty() ? "not found" : "only " + std::to_string(det.ids.size()) + " corners (needs " + std::to_string(min_corners) + ")");
  if (!det.spansAPlane(board)) return makeError("board", "its corners lie on one line of the board");
  const std::vector<cv::Point3f> obj = det.objectPoints(board);
  const cv::Mat K = cameraMatrix(camera);
  cv::Mat rvec, tvec;
  if (!cv::solvePnP(obj, det.image_px, K, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_IPPE)) return makeError("board", "no pose (PnP failed)");
  cv::solvePnPRefineLM(obj, det.image_px, K, cv::noArray(), rvec, tvec);
  std::vector<cv::Point2f> proj;
  cv::projectPoints(obj, rvec, tvec, K, cv::noArray(), proj);
  double ss = 0;
  for (size_t i = 0; i < proj.size(); ++i) ss += std::pow(cv::norm(proj[i] - det.image_px[i]), 2);
  BoardPose bp;
  bp.T_b2c = fromRvecTvec(rvec, tvec);
  bp.corners = static_cast<int>(det.ids.size());
  bp.rms_px = std::sqrt(ss / static_cast<double>(proj.size()));
  if (bp.T_b2c.t_m2c.z() <= 0) return makeError("board", "pose behind the camera");
  return bp;
}

Result<geometry::Pose> parseObjectPose(const std::string& text) {
  std::string t = text;
  std::replace(t.begin(), t.end(), ',', ' ');
  std::istringstream in(t);
  std::vector<double> v;
  for (std::string w; in >> w;) {
    char* end = nullptr;
    const double d = std::strtod(w.c_str(), &end);
    if (*end || !std::isfinite(d)) return makeError("--object-pose", "'" + w + "' is not a number");
    v.push_back(d);
  }
  if (v.size() != 12) return makeError("--object-pose", "expected 12 numbers, R (9, row-major) then t (3, mm); got " + std::to_string(v.size()));
  geometry::Pose p;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) p.R_m2c(r, c) = v[3 * r + c];
  p.t_m2c = Eigen::Vector3d(v[9], v[10], v[11]) / 1000.0;
  if ((p.R_m2c * p.R_m2c.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-3 || p.R_m2c.determinant() < 0)
    return makeError("--object-pose", "R is not a rotation (orthonormal, det +1)");
  // Orthonormalise what rounding in the user's numbers left.
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(p.R_m2c, Eigen::ComputeFullU | Eigen::ComputeFullV);
  p.R_m2c = svd.matrixU() * svd.matrixV().transpose();
  return p;
}

std::string formatObjectPose(const geometry::Pose& T_m2b) {
  std::string out;
  char num[32];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      std::snprintf(num, sizeof num, "%.9f ", T_m2b.R_m2c(r, c));
      out += num;
    }
  const Eigen::Vector3d t_mm = T_m2b.t_m2c * 1e3;
  std::snprintf(num, sizeof num, " %.4f %.4f %.4f", t_mm.x(), t_mm.y(), t_mm.z());
  return out + num;
}

Result<BoardViews> locateBoards(const BoardSpec& board, const Calibration& cal, const std::vector<Frame>& frames, const AnnotateOptions& opts) {
  if (frames.empty()) return makeError("annotate", "no photos");
  const cv::Size size = frames.front().bgr.size();
  if (size.width != cal.camera.width || size.height != cal.camera.height)
    return makeError("camera.json", "is " + std::to_string(cal.camera.width) + "x" + std::to_string(cal.camera.height) + ", the photos " +
                                        std::to_string(size.width) + "x" + std::to_string(size.height) + " (calibrate at the photos' size)");
  if (board.type != BoardType::Charuco) return makeError("board", "a chessboard has no up, so it gives no board pose; annotate needs a charuco board");
  BoardViews v;
  v.undistorted.resize(frames.size());
  for (size_t i = 0; i < frames.size(); ++i) {
    AnnotatedPhoto p;
    p.name = frames[i].name;
    if (frames[i].bgr.size() != size) {
      p.reason = "its size differs from the first photo's";
      v.photos.push_back(p);
      continue;
    }
    cv::Mat und = undistortImage(frames[i].bgr, cal);
    auto bp = boardPose(board, cal.camera, detectBoard(board, und), opts.min_corners);
    if (!bp) {
      p.reason = bp.error().substr(std::string("board: ").size());
    } else if (bp->rms_px > opts.max_board_rms_px) {
      char why[96];
      std::snprintf(why, sizeof why, "board corners fit to %.2f px RMS (over %.2f px)", bp->rms_px, opts.max_board_rms_px);
      p.reason = why;
    } else {
      p.used = true;
      p.board = *bp;
      v.undistorted[i] = und;
    }
    v.photos.push_back(p);
  }
  if (std::none_of(v.photos.begin(), v.photos.end(), [](const AnnotatedPhoto& p) { return p.used; }))
    return makeError("annotate", "the board was not found in any of the " + std::to_string(frames.size()) + " photos");
  return v;
}

Result<AnnotateReport> annotate(const BoardSpec& board, const Calibration& cal, const std::vector<Frame>& frames, const std::string& model_path,
                                const geometry::Pose& T_m2b, const std::string& dataset_dir, const AnnotateOptions& opts) {
  auto views = locateBoards(board, cal, frames, opts);
  if (!views) return Error{views.error()};
  return writeAnnotated(std::move(views).value(), cal, model_path, T_m2b, dataset_dir, opts);
}

Result<AnnotateReport> writeAnnotated(BoardViews views, const Calibration& cal, const std::string& model_path, const geometry::Pose& T_m2b,
                                      const std::string& dataset_dir, const AnnotateOptions& opts) {
  AnnotateReport rep;
  rep.photos = std::move(views.photos);
  std::vector<cv::Mat>& undistorted = views.undistorted;
  for (auto& p : rep.photos)
    if (p.used) p.T_m2c = p.board.T_b2c * T_m2b;
  auto gen = generator::Generator::create(labelConfig(cal.camera, model_path, opts), /*seed=*/0);
  if (!gen) return Error{gen.error()};
  auto writer = gen->createWriter(dataset_dir);
  if (!writer) return Error{writer.error()};
  rep.split_dir = writer->splitDir();
  // Photos in order, numbered by their place among the used ones; 1000 per scene (BOP).
  std::int64_t index = 0;
  std::vector<std::int64_t> batch_idx;
  std::vector<generator::SceneSpec> batch;
  std::vector<size_t> batch_photo;
  const auto flush = [&]() -> Result<bool> {
    if (batch.empty()) return true;
    auto rendered = gen->renderScenes(batch, batch_idx);
    if (!rendered) return Error{rendered.error()};
    for (size_t k = 0; k < rendered->size(); ++k) {
      generator::Sample s = gen->finish(std::move((*rendered)[k]));
      s.rgb = undistorted[batch_photo[k]];  // the photo itself; the render gave the labels
      s.depth = cv::Mat();                  // a photo has no depth
      rep.photos[batch_photo[k]].visib_fract = s.instances.empty() ? 0 : s.instances[0].visib_fract;
      if (auto w = writer->write(s); !w) return w;
    }
    batch.clear();
    batch_idx.clear();
    batch_photo.clear();
    return true;
  };
  for (size_t i = 0; i < rep.photos.size(); ++i) {
    if (!rep.photos[i].used) continue;
    generator::SceneSpec spec;
    spec.camera = cal.camera;
    generator::PlacedObject o;
    o.object = 0;
    o.pose = rep.photos[i].T_m2c;
    spec.targets.push_back(o);
    const std::int64_t idx = index++;
    if (writer->done(static_cast<int>(idx / 1000), static_cast<int>(idx % 1000))) continue;  // resumed
    batch.push_back(spec);
    batch_idx.push_back(idx);
    batch_photo.push_back(i);
    if (batch.size() == 8)
      if (auto f = flush(); !f) return Error{f.error()};
  }
  if (auto f = flush(); !f) return Error{f.error()};
  const int n = static_cast<int>(index);
  for (int scene = 0; scene * 1000 < n; ++scene)
    if (!writer->sceneClosed(scene))
      if (auto c = writer->closeScene(scene, std::min(1000, n - scene * 1000)); !c) return Error{c.error()};
  return rep;
}

}  // namespace yk6d::calib

namespace yk6d::calib {

Result<std::string> annotateOverlays(const std::string& split_dir, const std::string& out_jpg, int max_images) {
  auto reader = generator::bop::Reader::open(split_dir);
  if (!reader) return Error{reader.error()};
  auto infos = generator::bop::readModelsInfo((fs::path(reader->modelsDir()) / "models_info.json").string());
  if (!infos) return Error{infos.error()};
  constexpr int kThumbW = 320, kCols = 4;
  std::vector<cv::Mat> thumbs;
  for (int scene : reader->sceneIds()) {
    auto images = reader->scene(scene);
    if (!images) return Error{images.error()};
    for (const auto& im : *images) {
      if (static_cast<int>(thumbs.size()) >= max_images) break;
      cv::Mat bgr = cv::imread(im.rgb_path, cv::IMREAD_COLOR);
      if (bgr.empty()) return makeError(im.rgb_path, "cannot be read as an image");
      for (size_t g = 0; g < im.instances.size(); ++g) {
        const auto& inst = im.instances[g];
        const cv::Mat mask = cv::imread((fs::path(reader->sceneDir(scene)) / "mask_visib" / generator::bop::maskName(im.im_id, static_cast<int>(g))).string(),
                                        cv::IMREAD_GRAYSCALE);
        if (!mask.empty()) {
          std::vector<std::vector<cv::Point>> contours;
          cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
          cv::drawContours(bgr, contours, -1, cv::Scalar(255, 0, 255), 2);
        }
        if (auto it = infos->find(inst.obj_id); it != infos->end()) viz::drawBox3d(bgr, im.camera, inst.pose, it->second.box);
      }
      cv::Mat thumb;
      cv::resize(bgr, thumb, cv::Size(kThumbW, std::max(1, bgr.rows * kThumbW / bgr.cols)), 0, 0, cv::INTER_AREA);
      cv::putText(thumb, fs::path(im.rgb_path).filename().string(), {6, 18}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {255, 255, 255}, 1, cv::LINE_AA);
      thumbs.push_back(thumb);
    }
  }
  if (thumbs.empty()) return makeError(split_dir, "no annotated images to draw");
  const int th = thumbs.front().rows, rows = (static_cast<int>(thumbs.size()) + kCols - 1) / kCols;
  cv::Mat sheet(rows * th, std::min<int>(kCols, static_cast<int>(thumbs.size())) * kThumbW, CV_8UC3, cv::Scalar(40, 40, 40));
  for (size_t k = 0; k < thumbs.size(); ++k) {
    const cv::Mat& t = thumbs[k];
    const cv::Rect dst(static_cast<int>(k % kCols) * kThumbW, static_cast<int>(k / kCols) * th, t.cols, std::min(t.rows, th));
    t(cv::Rect(0, 0, dst.width, dst.height)).copyTo(sheet(dst));
  }
  std::vector<unsigned char> jpg;
  cv::imencode(".jpg", sheet, jpg, {cv::IMWRITE_JPEG_QUALITY, 90});
  if (auto w = writeFileAtomic(out_jpg, jpg.data(), jpg.size()); !w) return Error{w.error()};
  return out_jpg;
}

}  // namespace yk6d::calib

namespace yk6d::calib {

namespace {

// The rotation nearest to M in the Frobenius norm (the chordal L2 mean's last step).
Eigen::Matrix3d nearestRotation(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

geometry::Pose meanPose(const std::vector<geometry::Pose>& poses) {
  Eigen::Matrix3d R = Eigen::Matrix3d::Zero();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  for (const auto& p : poses) {
    R += p.R_m2c;
    t += p.t_m2c;
  }
  return {nearestRotation(R), t / static_cast<double>(poses.size())};
}

double angleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) { return geometry::radToDeg(geometry::geodesicAngle(a, b)); }

}  // namespace

std::vector<geometry::Pose> estimatesInBoardFrame(const BoardViews& views, const std::vector<std::optional<geometry::Pose>>& T_m2c) {
  std::vector<geometry::Pose> out;
  for (size_t i = 0; i < views.photos.size() && i < T_m2c.size(); ++i)
    if (views.photos[i].used && T_m2c[i]) out.push_back(views.photos[i].board.T_b2c.inverse() * *T_m2c[i]);
  return out;
}

Result<PoseMean> robustMeanPose(const std::vector<geometry::Pose>& T_m2b, double max_deg, double max_m) {
  if (T_m2b.empty()) return makeError("annotate", "no object estimate in any photo (is the object in view, and the weights its own?)");
  // A first centre that outliers cannot drag: the estimate with the smallest median distance to the others.
  size_t best = 0;
  double best_score = 1e18;
  for (size_t i = 0; i < T_m2b.size(); ++i) {
    std::vector<double> d;
    for (const auto& q : T_m2b) d.push_back(angleDeg(T_m2b[i].R_m2c, q.R_m2c) / max_deg + (T_m2b[i].t_m2c - q.t_m2c).norm() / max_m);
    const double score = median(d);
    if (score < best_score) best_score = score, best = i;
  }
  const geometry::Pose centre = T_m2b[best];
  std::vector<geometry::Pose> kept;
  for (const auto& q : T_m2b)
    if (angleDeg(centre.R_m2c, q.R_m2c) <= max_deg && (centre.t_m2c - q.t_m2c).norm() <= max_m) kept.push_back(q);
  PoseMean m;
  m.total = static_cast<int>(T_m2b.size());
  m.kept = static_cast<int>(kept.size());
  if (2 * m.kept < m.total) {
    char why[200];
    std::snprintf(why, sizeof why,
                  "the object estimates disagree in the board frame: only %d of %d lie within %.0f deg and %.0f mm of each other (the object "
                  "moved on the board, or the weights are for another object)",
                  m.kept, m.total, max_deg, max_m * 1000);
    return makeError("annotate", why);
  }
  m.T_m2b = meanPose(kept);
  std::vector<double> dr, dt;
  for (const auto& q : kept) {
    dr.push_back(angleDeg(m.T_m2b.R_m2c, q.R_m2c));
    dt.push_back((m.T_m2b.t_m2c - q.t_m2c).norm());
  }
  m.spread_deg = median(dr);
  m.spread_m = median(dt);
  return m;
}

namespace {

// The chamfer cost of the object's outline against each photo's edges that the board's print does not explain.
class OutlineCost : public cv::MinProblemSolver::Function {
 public:
  OutlineCost(renderer::Renderer* r, renderer::MeshHandle object, std::vector<geometry::Pose> T_b2c, geometry::PinholeCamera cam_small,
              std::vector<cv::Mat> dist_maps, geometry::Pose T_m2b_0, double clip_small, double scale)
      : r_(r), object_(object), T_b2c_(std::move(T_b2c)), cam_(std::move(cam_small)), dt_(std::move(dist_maps)), T0_(T_m2b_0),
        clip_(clip_small), scale_(scale) {}

  int getDims() const override { return 6; }
  // x: a turn (radians, axis-angle) about the object's centre in the board frame, then a shift (metres).
  geometry::Pose poseAt(const double* x) const {
    const Eigen::Vector3d w(x[0], x[1], x[2]);
    const double angle = w.norm();
    const Eigen::Matrix3d dR = angle > 1e-12 ? geometry::rotationFromAxisAngle<double>(w / angle, angle) : Eigen::Matrix3d::Identity();
    return {dR * T0_.R_m2c, T0_.t_m2c + Eigen::Vector3d(x[3], x[4], x[5])};
  }
  double calc(const double* x) const override {
    ++evaluations_;
    return costOf(poseAt(x));
  }
  double costOf(const geometry::Pose& T_m2b) const {
    std::vector<renderer::Frame> frames;
    for (const auto& T : T_b2c_) {
      renderer::Frame f;
      f.camera = cam_;
      f.read_color = f.read_depth = false;
      renderer::Instance inst;
      inst.mesh = object_;
      inst.pose = T * T_m2b;
      f.instances.push_back(inst);
      frames.push_back(f);
    }
    auto res = r_->render(frames);
    if (!res) return 1e9;
    double total = 0;
    for (size_t v = 0; v < frames.size(); ++v) {
      const auto& fr = (*res)[v];
      const cv::Mat mask = cv::Mat(fr.height, fr.width, CV_16U, const_cast<std::uint16_t*>(fr.ids.data())) != 0;
      cv::Mat inner;
      cv::erode(mask, inner, cv::Mat());
      const cv::Mat outline = mask & ~inner;
      const int n = cv::countNonZero(outline);
      total += n == 0 ? clip_ : cv::mean(dt_[v], outline)[0];
    }
    return total / static_cast<double>(frames.size()) / scale_;  // full-size pixels
  }
  mutable int evaluations_ = 0;

 private:
  renderer::Renderer* r_;
  renderer::MeshHandle object_;
  std::vector<geometry::Pose> T_b2c_;
  geometry::PinholeCamera cam_;
  std::vector<cv::Mat> dt_;
  geometry::Pose T0_;
  double clip_, scale_;
};

}  // namespace

Result<RefineReport> refineObjectOnBoard(const model::Model& object, const BoardSpec& board, const geometry::PinholeCamera& camera,
                                         const std::vector<cv::Mat>& photos, const std::vector<geometry::Pose>& T_b2c,
                                         const geometry::Pose& T_m2b_init, const RefineOptions& opts) {
  if (photos.empty() || photos.size() != T_b2c.size()) return makeError("annotate", "refinement needs one board pose per photo");
  renderer::RendererBuilder rb;
  if (!opts.device.empty()) rb.device(opts.device);
  auto r = rb.build();
  if (!r) return Error{r.error()};
  auto object_mesh = r->addMesh(object.mesh);
  if (!object_mesh) return Error{object_mesh.error()};
  auto sheet = r->addMesh(sheetMesh(board));
  if (!sheet) return Error{sheet.error()};
  const int w = std::max(16, static_cast<int>(std::lround(camera.width * opts.scale)));
  const int h = std::max(16, static_cast<int>(std::lround(camera.height * opts.scale)));
  const geometry::PinholeCamera cam = camera.resized(w, h);
  const double clip = opts.edge_clip_px * opts.scale;
  // Per photo: its edges, less those of the board's print rendered where the board is, as a distance map.
  std::vector<renderer::Frame> board_frames;
  for (const auto& T : T_b2c) {
    renderer::Frame f;
    f.camera = cam;
    f.ambient = Eigen::Vector3f::Ones();
    f.clear_color = Eigen::Vector3f::Constant(0.5f);
    f.read_depth = false;
    renderer::Instance inst;
    inst.mesh = *sheet;
    inst.pose = T;
    f.instances.push_back(inst);
    board_frames.push_back(f);
  }
  auto boards = r->render(board_frames);
  if (!boards) return Error{boards.error()};
  std::vector<cv::Mat> dist_maps;
  for (size_t v = 0; v < photos.size(); ++v) {
    cv::Mat small, grey, edges, board_grey, board_edges;
    cv::resize(photos[v], small, cv::Size(w, h), 0, 0, cv::INTER_AREA);
    cv::cvtColor(small, grey, cv::COLOR_BGR2GRAY);
    cv::GaussianBlur(grey, grey, cv::Size(0, 0), 1.0);
    cv::Canny(grey, edges, opts.canny_low, opts.canny_high);
    const auto& br = (*boards)[v];
    cv::cvtColor(cv::Mat(br.height, br.width, CV_8UC4, const_cast<std::uint8_t*>(br.rgba.data())), board_grey, cv::COLOR_RGBA2GRAY);
    cv::GaussianBlur(board_grey, board_grey, cv::Size(0, 0), 1.0);
    cv::Canny(board_grey, board_edges, opts.canny_low, opts.canny_high);
    cv::dilate(board_edges, board_edges, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(opts.board_edge_dilate, opts.board_edge_dilate)));
    edges &= ~board_edges;
    cv::Mat dt;
    cv::distanceTransform(~edges, dt, cv::DIST_L2, cv::DIST_MASK_PRECISE);
    cv::min(dt, clip, dt);
    dist_maps.push_back(dt);
  }
  auto fn = cv::makePtr<OutlineCost>(&r.value(), *object_mesh, T_b2c, cam, std::move(dist_maps), T_m2b_init, clip, opts.scale);
  RefineReport rep;
  rep.cost_before = fn->costOf(T_m2b_init);
  const double rad = geometry::degToRad(opts.step_deg);
  cv::Mat x = cv::Mat::zeros(1, 6, CV_64F);
  double best = rep.cost_before;
  for (int round = 0; round <= opts.restarts && fn->evaluations_ < opts.max_evaluations; ++round) {
    // Each round starts a fresh simplex (half the size of the last) at the best point so far.
    const double shrink = std::pow(0.5, round);
    auto solver = cv::DownhillSolver::create();
    solver->setFunction(fn);
    solver->setInitStep(cv::Mat(std::vector<double>{rad * shrink, rad * shrink, rad * shrink, opts.step_m * shrink, opts.step_m * shrink, opts.step_m * shrink})
                            .reshape(1, 1));
    solver->setTermCriteria(cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, std::max(20, opts.max_evaluations - fn->evaluations_), 1e-6));
    cv::Mat xr = x.clone();
    const double cost = solver->minimize(xr);
    if (cost >= best * 0.999) break;  // no real gain: done
    best = cost;
    x = xr;
  }
  rep.T_m2b = fn->poseAt(x.ptr<double>());
  rep.cost_after = best;
  rep.evaluations = fn->evaluations_;
  if (!(rep.cost_after <= rep.cost_before)) {  // never worse than the start
    rep.T_m2b = T_m2b_init;
    rep.cost_after = rep.cost_before;
  }
  return rep;
}

}  // namespace yk6d::calib
