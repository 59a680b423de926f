#include "yk6d/calib/annotate.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>

#include "yk6d/core/atomic_file.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/viz/overlay.hpp"

namespace yk6d::calib {
namespace fs = std::filesystem;

namespace {

cv::Mat toCv(const Eigen::Matrix3d& K) {
  cv::Mat k(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) k.at<double>(r, c) = K(r, c);
  return k;
}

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
  std::set<int> rows, cols;
  for (int id : det.ids) {
    rows.insert(id / board.innerX());
    cols.insert(id % board.innerX());
  }
  if (rows.size() < 2 || cols.size() < 2) return makeError("board", "its corners lie on one line of the board");
  const std::vector<cv::Point3f> obj = det.objectPoints(board);
  const cv::Mat K = toCv(camera.K);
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

Result<AnnotateReport> annotate(const BoardSpec& board, const Calibration& cal, const std::vector<Frame>& frames, const std::string& model_path,
                                const geometry::Pose& T_m2b, const std::string& dataset_dir, const AnnotateOptions& opts) {
  if (frames.empty()) return makeError(dataset_dir, "no photos to annotate");
  const cv::Size size = frames.front().bgr.size();
  if (size.width != cal.camera.width || size.height != cal.camera.height)
    return makeError("camera.json", "is " + std::to_string(cal.camera.width) + "x" + std::to_string(cal.camera.height) + ", the photos " +
                                        std::to_string(size.width) + "x" + std::to_string(size.height) + " (calibrate at the photos' size)");
  if (board.type != BoardType::Charuco) return makeError("board", "a chessboard has no up, so it gives no board pose; annotate needs a charuco board");
  AnnotateReport rep;
  std::vector<cv::Mat> undistorted(frames.size());  // the photos written (used ones)
  for (size_t i = 0; i < frames.size(); ++i) {
    AnnotatedPhoto p;
    p.name = frames[i].name;
    if (frames[i].bgr.size() != size) {
      p.reason = "its size differs from the first photo's";
      rep.photos.push_back(p);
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
      p.T_m2c = bp->T_b2c * T_m2b;
      undistorted[i] = und;
    }
    rep.photos.push_back(p);
  }
  if (rep.written() == 0) return makeError(dataset_dir, "the board was not found in any of the " + std::to_string(frames.size()) + " photos");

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
