// Decoding (poses, NMS) and running a trained network on BOP splits and image files.
#include "yk6d/trainer/infer.hpp"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <mutex>
#include <numeric>
#include <optional>
#include <sstream>
#include <thread>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <nlohmann/json.hpp>

#include "yk6d/core/atomic_file.hpp"
#include "yk6d/core/progress.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/geometry/keypoints.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/trainer/loss.hpp"
#include "yk6d/viz/overlay.hpp"
#include "yk6d/viz/video.hpp"

namespace fs = std::filesystem;

namespace yk6d::trainer {

using torch::indexing::Slice;

// ------------------------------------------------------------------------------------------------ decoding

geometry::Pose decodePose(const Eigen::Matrix3d& rot9, double sigma, const Eigen::Vector2d& centre_px,
                          const geometry::PinholeCamera& cam_lb, const PoseCoding& coding) {
  geometry::Pose p;
  p.t_m2c = geometry::translationFromCentre(cam_lb, centre_px, coding.depthOf(sigma, PoseCoding::focalOf(cam_lb)));
  p.R_m2c = coding.rotationFromHead(geometry::makeRotationMatrix(rot9), p.t_m2c);
  return p;
}


Result<PoseSource> parsePoseSource(const std::string& name) {
  if (name == "head") return PoseSource::Head;
  if (name == "pnp") return PoseSource::Pnp;
  if (name == "fused") return PoseSource::Fused;
  return makeError("pose '" + name + "': must be head, pnp or fused");
}

int thinBoxAxis(const geometry::Box3& box) {
  const Eigen::Vector3d extent = box.max - box.min;
  int axis = 0;
  const double smallest = extent.minCoeff(&axis);
  return smallest < kThinBoxRatio * extent.maxCoeff() ? axis : -1;
}

geometry::Pose nearerPlanarTwin(const Detection& d, const geometry::Box3& box, int normal_axis, const geometry::PinholeCamera& cam) {
  const geometry::Pose twin{geometry::planarTwin(d.pose.R_m2c, d.pose.t_m2c, normal_axis), d.pose.t_m2c};
  const geometry::Keypoints3 kps_model = geometry::modelKeypoints(box);
  const geometry::Keypoints2 a = geometry::projectKeypoints(kps_model, d.pose, cam), b = geometry::projectKeypoints(kps_model, twin, cam);
  double err_a = 0, err_b = 0;
  for (int k = 0; k < geometry::kNumCorners; ++k) {  // the centre projects to the same pixel for both
    const Eigen::Vector2d uv = d.keypoints[static_cast<size_t>(k)].head<2>();
    err_a += (a[k] - uv).squaredNorm();
    err_b += (b[k] - uv).squaredNorm();
  }
  return err_b < err_a ? twin : d.pose;
}

bool poseFromKeypoints(const std::array<Eigen::Vector2d, 9>& uv, const std::array<bool, 9>& use, const geometry::Box3& box,
                       const geometry::PinholeCamera& cam, const geometry::Pose* init, geometry::Pose& out) {
  const auto kps_model = geometry::modelKeypoints(box);
  auto usable = [&](size_t k) { return use[k] && uv[k].allFinite(); };
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  const int thin = thinBoxAxis(box);
  if (thin < 0) {
    for (size_t k = 0; k < 9; ++k) {
      if (!usable(k)) continue;
      obj.emplace_back(kps_model[k].x(), kps_model[k].y(), kps_model[k].z());
      img.emplace_back(uv[k].x(), uv[k].y());
    }
    if (obj.size() < 6) return false;
  } else {
    // A plane: each pair of corners across the thin side (corner index bit `thin`, conventions.hpp) is one
    // point on the mid-plane, seen at the mean of its usable image points; the centre moves onto it too.
    const double mid = 0.5 * (box.min[thin] + box.max[thin]);
    auto add = [&](Eigen::Vector3d p, const Eigen::Vector2d& q) {
      p[thin] = mid;
      obj.emplace_back(p.x(), p.y(), p.z());
      img.emplace_back(q.x(), q.y());
    };
    for (size_t i = 0; i < 8; ++i) {
      if ((i >> thin) & 1U) continue;
      const size_t j = i | (size_t{1} << thin);
      if (usable(i) && usable(j)) add(kps_model[i], 0.5 * (uv[i] + uv[j]));
      else if (usable(i) || usable(j)) add(kps_model[i], usable(i) ? uv[i] : uv[j]);
    }
    if (usable(8)) add(kps_model[8], uv[8]);
    if (obj.size() < 4) return false;
  }
  cv::Mat K(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) K.at<double>(r, c) = cam.K(r, c);
  cv::Mat rvec, tvec;
  try {
    if (init) {
      cv::Mat R0(3, 3, CV_64F);
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) R0.at<double>(r, c) = init->R_m2c(r, c);
      cv::Rodrigues(R0, rvec);
      tvec = (cv::Mat_<double>(3, 1) << init->t_m2c.x(), init->t_m2c.y(), init->t_m2c.z());
    } else if (!cv::solvePnP(obj, img, K, cv::noArray(), rvec, tvec, false, thin < 0 ? cv::SOLVEPNP_EPNP : cv::SOLVEPNP_IPPE)) {
      return false;
    }
    if (!cv::solvePnP(obj, img, K, cv::noArray(), rvec, tvec, /*useExtrinsicGuess=*/true, cv::SOLVEPNP_ITERATIVE)) return false;
  } catch (const cv::Exception&) {
    return false;
  }
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  geometry::Pose p;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) p.R_m2c(r, c) = R.at<double>(r, c);
  p.t_m2c = Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  if (!p.finite() || p.t_m2c.z() <= 0) return false;
  out = p;
  return true;
}

std::vector<std::vector<Detection>> decode(const HeadOutput& out, const std::vector<geometry::Letterbox>& letterbox,
                                           const std::vector<geometry::PinholeCamera>& cameras, const ObjectTable& objects,
                                           const DecodeOptions& opts) {
  torch::NoGradGuard ng;
  const auto B = out.box.size(0);
  const int reg_max = static_cast<int>(out.box.size(2) / 4);
  std::vector<std::vector<Detection>> result(static_cast<size_t>(B));
  for (std::int64_t b = 0; b < B; ++b) {
    const auto& lb = letterbox[static_cast<size_t>(b)];
    const geometry::PinholeCamera cam_lb = lb.apply(cameras[static_cast<size_t>(b)]);
    // Candidates: anchors whose best class scores at least conf, best first. Only they are decoded (DFL,
    // keypoints, double precision): most of the A anchors are background.
    const auto [best_logit, best_cls] = out.cls[b].max(-1);
    const torch::Tensor score_all = best_logit.sigmoid();
    torch::Tensor idx = torch::nonzero(score_all >= opts.conf).view(-1);
    idx = idx.index({torch::argsort(score_all.index({idx}), /*dim=*/0, /*descending=*/true)});
    const auto n_cand = idx.size(0);
    if (n_cand == 0) continue;
    const torch::Tensor anchors_c = out.anchors.index({idx}), strides_c = out.strides.index({idx});
    const auto boxes = (distToBox(dflExpectation(out.box[b].index({idx}).unsqueeze(0), reg_max), anchors_c.unsqueeze(0)) * strides_c)
                           .squeeze(0).cpu().to(torch::kDouble).contiguous();
    const auto scores = score_all.index({idx}).cpu().to(torch::kDouble).contiguous();
    const auto classes = best_cls.index({idx}).cpu().to(torch::kLong).contiguous();
    const auto rot = out.rot[b].index({idx}).cpu().to(torch::kDouble).contiguous();
    const auto sigma = out.depth[b].index({idx}).sigmoid().cpu().to(torch::kDouble).contiguous();
    torch::Tensor kp;
    if (out.kp.defined()) {
      kp = decodeKeypoints(out.kp[b].index({idx}).unsqueeze(0), anchors_c).squeeze(0).to(torch::kDouble);  // (n, 9, 3) grid units
      const auto xy = kp.index({"...", Slice(0, 2)}) * strides_c.to(torch::kDouble).view({-1, 1, 1});
      kp = torch::cat({xy, kp.index({"...", Slice(2, 3)}).sigmoid()}, -1).cpu().contiguous();
    }
    const double* bx = boxes.data_ptr<double>();
    const double* sc = scores.data_ptr<double>();
    const std::int64_t* cl = classes.data_ptr<std::int64_t>();
    const double* rt = rot.data_ptr<double>();
    const double* sg = sigma.data_ptr<double>();
    const double* kpp = kp.defined() ? kp.data_ptr<double>() : nullptr;
    std::vector<Detection> kept;
    std::vector<Eigen::Vector4d> kept_boxes;
    for (std::int64_t a = 0; a < n_cand; ++a) {  // a: candidate index, best first
      if (static_cast<int>(kept.size()) >= opts.max_det) break;
      const double score = sc[a];
      const Eigen::Vector4d box_lb(bx[a * 4], bx[a * 4 + 1], bx[a * 4 + 2], bx[a * 4 + 3]);
      const int c = static_cast<int>(cl[a]);
      bool suppressed = false;
      for (size_t k = 0; k < kept.size() && !suppressed; ++k)
        suppressed = kept[k].cls == c && boxIou(kept_boxes[k], box_lb) > opts.iou;
      if (suppressed) continue;
      Detection d;
      d.cls = c;
      d.obj_id = c < static_cast<int>(objects.objects.size()) ? objects.objects[static_cast<size_t>(c)].obj_id : c + 1;
      d.score = score;
      const Eigen::Vector2d p0 = lb.inverse(box_lb.head<2>()), p1 = lb.inverse(box_lb.tail<2>());
      d.box << p0.x(), p0.y(), p1.x(), p1.y();
      Eigen::Vector2d centre_lb = 0.5 * (box_lb.head<2>() + box_lb.tail<2>());  // no keypoint head: box centre
      if (kpp) {
        const double* k = kpp + a * 27;
        for (int i = 0; i < 9; ++i) {
          const Eigen::Vector2d uv = lb.inverse({k[i * 3], k[i * 3 + 1]});
          d.keypoints[static_cast<size_t>(i)] = {uv.x(), uv.y(), k[i * 3 + 2]};
        }
        centre_lb = {k[geometry::kCentreKeypoint * 3], k[geometry::kCentreKeypoint * 3 + 1]};
      }
      Eigen::Matrix3d M;
      const double* r = rt + a * 9;
      for (int i = 0; i < 9; ++i) M(i / 3, i % 3) = r[i];
      d.sigma = sg[a];
      // Letterbox folded into K: t = t_z K_lb^-1 [o_lb, 1].
      d.pose = decodePose(M, d.sigma, centre_lb, cam_lb, opts.coding);
      if (const int axis = opts.coding.planar_twin && kpp ? thinBoxAxis(objects.objects[static_cast<size_t>(c)].box) : -1; axis >= 0)
        d.pose = nearerPlanarTwin(d, objects.objects[static_cast<size_t>(c)].box, axis, cameras[static_cast<size_t>(b)]);
      if (opts.pose != PoseSource::Head && kpp) {
        // PnP on the keypoints that fall in the original image (the head predicts all of them, hidden or not).
        const geometry::PinholeCamera& cam = cameras[static_cast<size_t>(b)];
        std::array<Eigen::Vector2d, 9> uv;
        std::array<bool, 9> use{};
        for (size_t i = 0; i < 9; ++i) {
          uv[i] = d.keypoints[i].head<2>();
          use[i] = cam.inImage(uv[i]);
        }
        geometry::Pose p;
        if (poseFromKeypoints(uv, use, objects.objects[static_cast<size_t>(c)].box, cam, opts.pose == PoseSource::Fused ? &d.pose : nullptr, p))
          d.pose = p;  // else the head's pose stands
      }
      kept.push_back(d);
      kept_boxes.push_back(box_lb);
    }
    result[static_cast<size_t>(b)] = std::move(kept);
  }
  return result;
}

std::vector<Detection> detectionsToDraw(const std::vector<Detection>& dets, double conf) {
  std::vector<Detection> out;
  std::vector<int> seen;
  for (const auto& d : dets) {  // sorted by score
    const bool first = std::find(seen.begin(), seen.end(), d.cls) == seen.end();
    if (first) seen.push_back(d.cls);
    if (first || d.score >= conf) out.push_back(d);
  }
  return out;
}

// ------------------------------------------------------------------------------------------------ running

Result<int> runInputSize(const LoadedNet& net, int requested, std::optional<bool> rect) {
  const int imgsz = requested > 0 ? requested : net.meta.imgsz;
  if (imgsz % kMaxStride != 0 || imgsz < 64)
    return makeError("--imgsz " + std::to_string(imgsz) + ": must be a multiple of 32, at least 64");
  if (net.onnx && imgsz != net.meta.imgsz)
    return makeError("--imgsz " + std::to_string(imgsz) + ": this ONNX export has a static input of " + std::to_string(net.meta.imgsz) +
                     " (export again with --imgsz)");
  if (net.onnx && rect.value_or(false))
    return makeError("rect letterbox: an ONNX export has a static imgsz x imgsz input (run the .pt checkpoint for rect)");
  return imgsz;
}

namespace {

// Input size and decoding settings for a run; creates its overlay folder.
Result<std::pair<int, DecodeOptions>> prepareRun(const LoadedNet& net, const InferOptions& opts) {
  auto imgsz = runInputSize(net, opts.imgsz, opts.rect);
  if (!imgsz) return Error{imgsz.error()};
  DecodeOptions dopts = opts.decode;
  dopts.coding = net.meta.coding;
  if (!opts.overlay_dir.empty()) {
    std::error_code ec;
    fs::create_directories(opts.overlay_dir, ec);
    if (ec) return makeError(opts.overlay_dir, "cannot create folder: " + ec.message());
  }
  return std::pair<int, DecodeOptions>{imgsz.value(), dopts};
}

void drawDetections(cv::Mat& img, const geometry::PinholeCamera& cam, const std::vector<Detection>& dets, const ObjectTable& objects) {
  for (const auto& d : dets) {
    if (d.cls < 0 || d.cls >= static_cast<int>(objects.objects.size())) continue;
    const auto& o = objects.objects[static_cast<size_t>(d.cls)];
    viz::drawBox3d(img, cam, d.pose, o.box, {255, 0, 255}, 2);
    viz::drawAxes(img, cam, d.pose, 0.5 * o.box.size().minCoeff());
    char buf[96];
    std::snprintf(buf, sizeof buf, "%s %.2f  z %.3f m", o.name.c_str(), d.score, d.pose.t_m2c.z());
    cv::putText(img, buf, cv::Point(static_cast<int>(d.box.x()), std::max(14, static_cast<int>(d.box.y()) - 5)), cv::FONT_HERSHEY_SIMPLEX, 0.5,
                {255, 0, 255}, 1, cv::LINE_AA);
  }
}

struct Pending {
  cv::Mat bgr;
  geometry::PinholeCamera cam;
  int scene_id = 0, im_id = 0;
  std::string path;
  std::vector<generator::bop::GtInstance> gt;
};

// Forward + decode for a group of images; `stages` (may be null) gets the letterbox, network and heads' decode.
std::vector<std::vector<Detection>> runGroup(LoadedNet& net, const std::vector<Pending>& group, int imgsz, bool rect,
                                             const DecodeOptions& dopts, double& seconds, StageSeconds* stages = nullptr) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  std::vector<torch::Tensor> images;
  std::vector<cv::Size> sizes;
  for (const auto& p : group) sizes.push_back(p.bgr.size());
  const std::vector<geometry::Letterbox> lbs = batchLetterboxes(sizes, imgsz, rect && !net.onnx);  // ONNX: static square
  std::vector<geometry::PinholeCamera> cams;
  for (size_t i = 0; i < group.size(); ++i) {
    const auto& p = group[i];
    const auto& lb = lbs[i];
    cams.push_back(p.cam);
    images.push_back(imageTensor(p.bgr, lb));
  }
  torch::NoGradGuard ng;
  const torch::Tensor x = torch::stack(images);
  const auto t1 = Clock::now();
  const HeadOutput out = net.forward(x);
  const auto t2 = Clock::now();
  auto dets = decode(out, lbs, cams, net.meta.objects, dopts);
  const auto t3 = Clock::now();
  seconds = std::chrono::duration<double>(t3 - t0).count();
  if (stages) {
    stages->letterbox = std::chrono::duration<double>(t1 - t0).count();
    stages->network = std::chrono::duration<double>(t2 - t1).count();
    stages->heads = std::chrono::duration<double>(t3 - t2).count();
  }
  return dets;
}

}  // namespace

Result<std::vector<eval::PoseEstimate>> predictBop(LoadedNet& net, const std::string& dataset_dir, const std::string& split,
                                             const InferOptions& opts) {
  auto split_dir = eval::findSplit(dataset_dir, split);
  if (!split_dir) return Error{split_dir.error()};
  auto reader = generator::bop::Reader::open(split_dir.value());
  if (!reader) return Error{reader.error()};
  auto run = prepareRun(net, opts);
  if (!run) return Error{run.error()};
  const auto [imgsz, dopts] = run.value();
  std::vector<generator::bop::ImageGt> all;
  for (int sid : reader.value().sceneIds()) {
    auto s = reader.value().scene(sid);
    if (!s) return Error{s.error()};
    for (auto& im : s.value())
      if (opts.images.empty() || std::find(opts.images.begin(), opts.images.end(), std::make_pair(im.scene_id, im.im_id)) != opts.images.end())
        all.push_back(std::move(im));
  }
  if (all.empty()) return makeError(split_dir.value(), "none of the listed images is in this split");
  if (const std::string w = generator::bop::cameraFallbackWarning(split_dir.value(), all); !w.empty()) std::fprintf(stderr, "%s\n", w.c_str());
  std::vector<eval::PoseEstimate> est;
  ProgressBar bar("predict", static_cast<std::int64_t>(all.size()), "img");
  int overlays = 0;
  // Groups of up to opts.batch consecutive images of one size: a rect input then depends on its own image only
  // (batchLetterboxes pads a mixed group to its largest member).
  const size_t batch = static_cast<size_t>(std::max(1, opts.batch));
  std::vector<Pending> group;
  std::optional<Pending> carry;  // the image that did not fit the group before it: it starts the next one
  for (size_t n = 0; n <= all.size(); ++n) {
    if (n < all.size()) {
      Pending p;
      p.bgr = cv::imread(all[n].rgb_path, cv::IMREAD_COLOR);
      if (p.bgr.empty()) return makeError(all[n].rgb_path, "cannot read image");
      p.cam = all[n].camera;
      p.cam.width = p.bgr.cols;
      p.cam.height = p.bgr.rows;
      p.scene_id = all[n].scene_id;
      p.im_id = all[n].im_id;
      p.gt = all[n].instances;
      const bool fits = group.empty() || (group.size() < batch && group.front().bgr.size() == p.bgr.size());
      if (fits) {
        group.push_back(std::move(p));
        continue;
      }
      carry = std::move(p);
    }
    if (group.empty()) break;
    double secs = 0;
    const auto dets = runGroup(net, group, imgsz, opts.rect.value_or(net.meta.rect), dopts, secs);
    for (size_t j = 0; j < group.size(); ++j) {
      for (const auto& d : dets[j]) {
        eval::PoseEstimate e;
        e.scene_id = group[j].scene_id;
        e.im_id = group[j].im_id;
        e.obj_id = d.obj_id;
        e.score = d.score;
        e.pose = d.pose;
        e.time_s = secs / static_cast<double>(group.size());
        est.push_back(e);
      }
      if (!opts.overlay_dir.empty() && overlays < opts.max_overlays) {
        cv::Mat img = group[j].bgr.clone();
        for (const auto& g : group[j].gt) {
          const int c = net.meta.objects.classOf(g.obj_id);
          if (c >= 0) viz::drawBox3d(img, group[j].cam, g.pose, net.meta.objects.objects[static_cast<size_t>(c)].box, {0, 200, 0}, 1);
        }
        drawDetections(img, group[j].cam, detectionsToDraw(dets[j], 0.25), net.meta.objects);
        char name[64];
        std::snprintf(name, sizeof name, "%06d_%06d.jpg", group[j].scene_id, group[j].im_id);
        cv::imwrite((fs::path(opts.overlay_dir) / name).string(), img);
        ++overlays;
      }
    }
    bar.tick(static_cast<std::int64_t>(group.size()));
    group.clear();
    if (carry) {
      group.push_back(std::move(*carry));
      carry.reset();
    }
  }
  bar.finish();
  return est;
}

namespace {

// One image with a run's settings already checked (prepareRun): what predictImage, predictImages and
// predictStream share, so a video does not re-check its options on every frame.
Result<std::vector<Detection>> predictPrepared(LoadedNet& net, const cv::Mat& bgr, const geometry::PinholeCamera& camera, int imgsz, bool rect,
                                               const DecodeOptions& dopts, double* seconds, StageSeconds* stages = nullptr) {
  if (bgr.empty() || bgr.depth() != CV_8U || bgr.channels() != 3) return makeError("predict: need an 8-bit, 3-channel BGR image");
  Pending p;
  p.bgr = bgr;
  p.cam = (bgr.cols == camera.width && bgr.rows == camera.height) ? camera : camera.resized(bgr.cols, bgr.rows);
  double secs = 0;
  auto dets = runGroup(net, {p}, imgsz, rect, dopts, secs, stages);
  if (seconds) *seconds = secs;
  return std::move(dets[0]);
}

}  // namespace

Result<std::vector<Detection>> predictImage(LoadedNet& net, const cv::Mat& bgr, const geometry::PinholeCamera& camera,
                                            const InferOptions& opts, double* seconds) {
  auto run = prepareRun(net, opts);
  if (!run) return Error{run.error()};
  return predictPrepared(net, bgr, camera, run->first, opts.rect.value_or(net.meta.rect), run->second, seconds);
}

void drawPredictions(cv::Mat& bgr, const geometry::PinholeCamera& camera, const std::vector<Detection>& dets, const ObjectTable& objects) {
  const geometry::PinholeCamera cam = (bgr.cols == camera.width && bgr.rows == camera.height) ? camera : camera.resized(bgr.cols, bgr.rows);
  drawDetections(bgr, cam, dets, objects);
}

Result<std::vector<std::vector<Detection>>> predictImages(LoadedNet& net, const std::vector<std::string>& images,
                                                         const geometry::PinholeCamera& camera, const InferOptions& opts) {
  auto run = prepareRun(net, opts);  // checks the options and makes the overlay folder once
  if (!run) return Error{run.error()};
  std::vector<std::vector<Detection>> all;
  for (const auto& path : images) {
    const cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
    if (bgr.empty()) return makeError(path, "cannot read image");
    auto dets = predictPrepared(net, bgr, camera, run->first, opts.rect.value_or(net.meta.rect), run->second, nullptr);
    if (!dets) return makeError(path, dets.error());
    if (!opts.overlay_dir.empty()) {
      cv::Mat img = bgr.clone();
      drawPredictions(img, camera, dets.value(), net.meta.objects);
      const std::string out = (fs::path(opts.overlay_dir) / (fs::path(path).stem().string() + ".jpg")).string();
      if (!cv::imwrite(out, img)) return makeError(out, "cannot write overlay");
    }
    all.push_back(std::move(dets.value()));
  }
  return all;
}

bool isCameraIndex(const std::string& source) {
  return !source.empty() && source.size() <= 4 &&
         std::all_of(source.begin(), source.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
}

bool isVideoSource(const std::string& source) {
  if (isCameraIndex(source)) return true;
  std::string ext = fs::path(source).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  for (const char* e : {".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv"})
    if (ext == e) return true;
  return false;
}

namespace {

nlohmann::ordered_json detectionJson(const Detection& d, const ObjectTable& objects) {
  nlohmann::ordered_json R = nlohmann::ordered_json::array(), t = nlohmann::ordered_json::array();
  for (int k = 0; k < 9; ++k) R.push_back(d.pose.R_m2c(k / 3, k % 3));
  for (int k = 0; k < 3; ++k) t.push_back(d.pose.t_m2c[k]);
  nlohmann::ordered_json j;
  j["obj_id"] = d.obj_id;
  j["name"] = objects.objects.at(static_cast<size_t>(d.cls)).name;
  j["score"] = d.score;
  j["R_m2c"] = R;
  j["t_m2c"] = t;
  j["box_xyxy"] = {d.box[0], d.box[1], d.box[2], d.box[3]};
  return j;
}

}  // namespace

namespace {

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// The reader: frames from the source on their own thread (pipelined) or on the caller's. A file fills a bounded
// queue (nothing dropped; decoding overlaps the network). A live source keeps only its newest frame: one that
// the network has not taken by the time the next arrives is dropped, so a pose is never more than a frame old.
class FrameReader {
 public:
  FrameReader(FrameSource src, bool threaded) : src_(std::move(src)), threaded_(threaded) {
    if (threaded_) thread_ = std::thread([this] { run(); });
  }
  ~FrameReader() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    if (thread_.joinable()) thread_.join();
  }
  // The next frame, when it was read, and how many frames were dropped before it; false at the end.
  bool next(cv::Mat& frame, Clock::time_point& read_at, double& read_s, std::int64_t& dropped) {
    if (!threaded_) {  // sequential: read now
      const auto t = Clock::now();
      if (!src_.read(frame) || frame.empty()) return false;
      read_at = Clock::now();  // the frame is in
      read_s = std::chrono::duration<double>(read_at - t).count();
      dropped = 0;
      return true;
    }
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return !queue_.empty() || ended_; });
    if (queue_.empty()) return false;
    Item it = std::move(queue_.front());
    queue_.pop_front();
    frame = std::move(it.frame);
    read_at = it.read_at;
    read_s = it.read_s;
    dropped = dropped_ - reported_;
    reported_ = dropped_;
    lock.unlock();
    cv_.notify_all();
    return true;
  }
  std::int64_t dropped() {
    std::lock_guard<std::mutex> lock(mu_);
    return dropped_;
  }

 private:
  struct Item {
    cv::Mat frame;
    Clock::time_point read_at;
    double read_s = 0;
  };
  void run() {
    for (;;) {
      Item it;
      const auto t = Clock::now();
      const bool ok = src_.read(it.frame) && !it.frame.empty();
      it.read_at = Clock::now();  // the frame is in (a camera's read waits for it)
      it.read_s = std::chrono::duration<double>(it.read_at - t).count();
      std::unique_lock<std::mutex> lock(mu_);
      if (stop_) return;
      if (!ok) {
        ended_ = true;
        lock.unlock();
        cv_.notify_all();
        return;
      }
      if (src_.live) {
        dropped_ += static_cast<std::int64_t>(queue_.size());  // not taken in time: only the newest counts
        queue_.clear();
      } else {
        cv_.wait(lock, [&] { return queue_.size() < kDepth || stop_; });
        if (stop_) return;
      }
      queue_.push_back(std::move(it));
      lock.unlock();
      cv_.notify_all();
    }
  }
  static constexpr size_t kDepth = 4;  // frames decoded ahead of the network
  FrameSource src_;
  bool threaded_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Item> queue_;
  bool ended_ = false, stop_ = false;
  std::int64_t dropped_ = 0, reported_ = 0;
  std::thread thread_;
};

// The outputs of a stream, written under ".partial" names and renamed by finish(): the annotated video and
// the JSON lines, frame by frame in order.
class StreamOutputs {
 public:
  StreamOutputs(const StreamOptions& so, const geometry::PinholeCamera& camera, const ObjectTable& objects, double conf, double fps)
      : so_(so), camera_(camera), objects_(objects), conf_(conf), fps_(fps) {
    // The temporary video keeps its extension: OpenCV picks the container from it.
    const fs::path vpath(so.video_out);
    video_tmp_ = (vpath.parent_path() / (vpath.stem().string() + ".partial" + vpath.extension().string())).string();
    jsonl_tmp_ = so.jsonl_out + ".partial";
  }
  Result<bool> open() {
    if (!so_.jsonl_out.empty()) {
      jsonl_.open(jsonl_tmp_);
      if (!jsonl_) return makeError(jsonl_tmp_, "cannot write");
    }
    return true;
  }
  Result<bool> write(const cv::Mat& frame, StreamFrame& f) {
    if (!so_.video_out.empty()) {
      auto t = Clock::now();
      if (!writer_.isOpened()) {
        const bool mp4 = fs::path(so_.video_out).extension() == ".mp4";
        const int fourcc = mp4 ? cv::VideoWriter::fourcc('m', 'p', '4', 'v') : cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
        if (!writer_.open(video_tmp_, fourcc, fps_, frame.size()))
          return makeError(so_.video_out, mp4 ? "cannot write an mp4v video (try a .avi name: MJPG)" : "cannot write an MJPG video here");
      }
      cv::Mat img = frame;
      if (so_.draw) {
        img = frame.clone();
        drawPredictions(img, camera_, detectionsToDraw(f.dets, conf_), objects_);
      }
      f.stages.draw = secondsSince(t);
      t = Clock::now();
      writer_.write(img);
      f.stages.encode = secondsSince(t);
    }
    const auto t_json = Clock::now();
    if (jsonl_.is_open()) {
      nlohmann::ordered_json j;
      j["frame"] = f.index;
      j["time_s"] = f.seconds;
      j["poses"] = nlohmann::ordered_json::array();
      for (const auto& d : f.dets) j["poses"].push_back(detectionJson(d, objects_));
      jsonl_ << j.dump() << "\n";
      jsonl_.flush();
      if (!jsonl_) return makeError(jsonl_tmp_, "write failed");
    }
    f.stages.json = secondsSince(t_json);
    return true;
  }
  Result<bool> finish() {
    writer_.release();
    if (jsonl_.is_open()) {
      jsonl_.close();
      std::error_code ec;
      fs::rename(jsonl_tmp_, so_.jsonl_out, ec);
      if (ec) return makeError(so_.jsonl_out, "cannot rename from .partial: " + ec.message());
    }
    if (!so_.video_out.empty() && fs::exists(video_tmp_)) {
      std::error_code ec;
      fs::rename(video_tmp_, so_.video_out, ec);
      if (ec) return makeError(so_.video_out, "cannot rename from .partial: " + ec.message());
    }
    return true;
  }

 private:
  const StreamOptions& so_;
  geometry::PinholeCamera camera_;
  const ObjectTable& objects_;
  double conf_, fps_;
  std::string video_tmp_, jsonl_tmp_;
  std::ofstream jsonl_;
  cv::VideoWriter writer_;
};

}  // namespace

Result<std::int64_t> predictFrames(LoadedNet& net, const FrameSource& source, const std::string& name, const geometry::PinholeCamera& camera,
                                   const InferOptions& opts, const StreamOptions& stream,
                                   const std::function<void(const StreamFrame&)>& on_frame) {
  auto run = prepareRun(net, opts);
  if (!run) return Error{run.error()};
  StreamOutputs out(stream, camera, net.meta.objects, opts.decode.conf, source.fps > 0 && source.fps < 1000 ? source.fps : 30);
  if (auto r = out.open(); !r) return Error{r.error()};
  // The writer: drawing, encoding and the JSON line on their own thread, in frame order, beside the network.
  struct Done {
    cv::Mat frame;
    StreamFrame f;
  };
  std::mutex mu;
  std::condition_variable cv;
  std::deque<Done> done;
  bool closing = false;
  std::optional<Error> write_error;
  auto writeOne = [&](Done& d) -> bool {
    if (auto r = out.write(d.frame, d.f); !r) {
      write_error = Error{r.error()};
      return false;
    }
    if (on_frame) on_frame(d.f);
    return true;
  };
  std::thread writer;
  if (stream.pipeline)
    writer = std::thread([&] {
      for (;;) {
        std::unique_lock<std::mutex> lock(mu);
        cv.wait(lock, [&] { return !done.empty() || closing; });
        if (done.empty()) return;
        Done d = std::move(done.front());
        done.pop_front();
        lock.unlock();
        cv.notify_all();
        const bool ok = writeOne(d);
        if (!ok) {
          std::lock_guard<std::mutex> g(mu);
          closing = true;
          done.clear();
          cv.notify_all();
          return;
        }
      }
    });
  auto stopWriter = [&] {
    if (!writer.joinable()) return;
    {
      std::lock_guard<std::mutex> lock(mu);
      closing = true;
    }
    cv.notify_all();
    writer.join();
  };
  std::int64_t n = 0;
  std::optional<Error> error;
  {
    FrameReader reader(source, stream.pipeline);
    cv::Mat frame;
    while ((stream.max_frames <= 0 || n < stream.max_frames) && !(stream.stop && stream.stop())) {
      Clock::time_point read_at;
      StreamFrame f;
      if (!reader.next(frame, read_at, f.stages.read, f.dropped)) break;
      if (frame.channels() != 3) cv::cvtColor(frame, frame, frame.channels() == 4 ? cv::COLOR_BGRA2BGR : cv::COLOR_GRAY2BGR);
      f.index = n;
      auto dets = predictPrepared(net, frame, camera, run->first, opts.rect.value_or(net.meta.rect), run->second, &f.seconds, &f.stages);
      if (!dets) {
        error = makeError(name, "frame " + std::to_string(n) + ": " + dets.error());
        break;
      }
      f.dets = std::move(dets.value());
      f.latency = secondsSince(read_at);  // frame in (read returned) -> pose out
      ++n;
      Done d{stream.video_out.empty() ? cv::Mat() : frame.clone(), std::move(f)};
      if (!stream.pipeline) {
        if (!writeOne(d)) break;
        continue;
      }
      std::unique_lock<std::mutex> lock(mu);
      cv.wait(lock, [&] { return done.size() < 4 || closing; });  // the writer at most 4 frames behind
      if (closing) break;                                           // it failed
      done.push_back(std::move(d));
      lock.unlock();
      cv.notify_all();
    }
  }
  stopWriter();
  if (write_error) return *write_error;
  if (error) return *error;
  if (n == 0) return makeError(name, "no frame could be read");
  if (auto r = out.finish(); !r) return Error{r.error()};
  return n;
}

Result<std::int64_t> predictStream(LoadedNet& net, const std::string& source, const geometry::PinholeCamera& camera,
                                   const InferOptions& opts, const StreamOptions& stream,
                                   const std::function<void(const StreamFrame&)>& on_frame) {
  const bool is_camera = isCameraIndex(source);
  if (!is_camera && !fs::exists(source)) return makeError(source, "no such video file");
  auto cap = std::make_shared<cv::VideoCapture>();
  if (!viz::openVideoQuietly(*cap, source, is_camera)) return makeError(source, is_camera ? "cannot open this camera" : "cannot open as a video (OpenCV VideoCapture)");
  FrameSource src;
  src.read = [cap](cv::Mat& frame) { return cap->read(frame); };
  src.live = is_camera;
  src.fps = cap->get(cv::CAP_PROP_FPS);  // cameras often report 0: predictFrames takes 30
  return predictFrames(net, src, source, camera, opts, stream, on_frame);
}

Result<bool> writeBopResultsCsv(const std::string& path, const std::vector<eval::PoseEstimate>& estimates) {
  std::ostringstream out;
  out << "scene_id,im_id,obj_id,score,R,t,time\n" << std::setprecision(9);
  for (const auto& e : estimates) {
    out << e.scene_id << "," << e.im_id << "," << e.obj_id << "," << e.score << ",";
    for (int i = 0; i < 9; ++i) out << (i ? " " : "") << e.pose.R_m2c(i / 3, i % 3);
    out << ",";
    for (int i = 0; i < 3; ++i) out << (i ? " " : "") << e.pose.t_m2c[i] * 1000.0;
    out << "," << e.time_s << "\n";
  }
  return writeTextAtomic(path, out.str());
}

}  // namespace yk6d::trainer
