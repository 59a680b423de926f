// Decoding (poses, NMS) and running a trained network on BOP splits and image files.
#include "yk6d/trainer/infer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <numeric>
#include <sstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "yk6d/core/atomic_file.hpp"
#include "yk6d/core/progress.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/geometry/keypoints.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/trainer/loss.hpp"
#include "yk6d/viz/overlay.hpp"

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

bool poseFromKeypoints(const std::array<Eigen::Vector2d, 9>& uv, const std::array<bool, 9>& use, const geometry::Box3& box,
                       const geometry::PinholeCamera& cam, const geometry::Pose* init, geometry::Pose& out) {
  const auto kps_model = geometry::modelKeypoints(box);
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  for (size_t k = 0; k < 9; ++k) {
    if (!use[k] || !uv[k].allFinite()) continue;
    obj.emplace_back(kps_model[k].x(), kps_model[k].y(), kps_model[k].z());
    img.emplace_back(uv[k].x(), uv[k].y());
  }
  if (obj.size() < 6) return false;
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
    } else if (!cv::solvePnP(obj, img, K, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_EPNP)) {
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
  const auto boxes = (distToBox(dflExpectation(out.box, reg_max), out.anchors.unsqueeze(0)) * out.strides).cpu().to(torch::kDouble).contiguous();
  const auto scores = out.cls.sigmoid().cpu().to(torch::kDouble).contiguous();
  const auto rot = out.rot.cpu().to(torch::kDouble).contiguous();
  const auto sigma = out.depth.sigmoid().cpu().to(torch::kDouble).contiguous();
  torch::Tensor kp;
  if (out.kp.defined()) {
    kp = decodeKeypoints(out.kp, out.anchors).to(torch::kDouble);
    const auto xy = kp.index({"...", Slice(0, 2)}) * out.strides.to(torch::kDouble).view({1, -1, 1, 1});
    kp = torch::cat({xy, kp.index({"...", Slice(2, 3)}).sigmoid()}, -1).cpu().contiguous();
  }
  const auto A = out.box.size(1), nc = out.cls.size(2);
  std::vector<std::vector<Detection>> result(static_cast<size_t>(B));
  for (std::int64_t b = 0; b < B; ++b) {
    const auto& lb = letterbox[static_cast<size_t>(b)];
    const geometry::PinholeCamera cam_lb = lb.apply(cameras[static_cast<size_t>(b)]);
    const double* sc = scores[b].data_ptr<double>();
    // Candidates above the threshold, best class per anchor.
    std::vector<std::pair<double, std::int64_t>> cand;
    std::vector<int> cls_of(static_cast<size_t>(A), 0);
    for (std::int64_t a = 0; a < A; ++a) {
      int best = 0;
      for (int c = 1; c < nc; ++c)
        if (sc[a * nc + c] > sc[a * nc + best]) best = c;
      if (sc[a * nc + best] >= opts.conf) {
        cand.push_back({sc[a * nc + best], a});
        cls_of[static_cast<size_t>(a)] = best;
      }
    }
    std::sort(cand.begin(), cand.end(), [](const auto& x, const auto& y) { return x.first > y.first; });
    const double* bx = boxes[b].data_ptr<double>();
    std::vector<Detection> kept;
    std::vector<Eigen::Vector4d> kept_boxes;
    for (const auto& [score, a] : cand) {
      if (static_cast<int>(kept.size()) >= opts.max_det) break;
      const Eigen::Vector4d box_lb(bx[a * 4], bx[a * 4 + 1], bx[a * 4 + 2], bx[a * 4 + 3]);
      const int c = cls_of[static_cast<size_t>(a)];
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
      if (kp.defined()) {
        const double* k = kp[b][a].data_ptr<double>();
        for (int i = 0; i < 9; ++i) {
          const Eigen::Vector2d uv = lb.inverse({k[i * 3], k[i * 3 + 1]});
          d.keypoints[static_cast<size_t>(i)] = {uv.x(), uv.y(), k[i * 3 + 2]};
        }
        centre_lb = {k[geometry::kCentreKeypoint * 3], k[geometry::kCentreKeypoint * 3 + 1]};
      }
      Eigen::Matrix3d M;
      const double* r = rot[b][a].data_ptr<double>();
      for (int i = 0; i < 9; ++i) M(i / 3, i % 3) = r[i];
      d.sigma = sigma[b][a][0].item<double>();
      // Letterbox folded into K: t = t_z K_lb^-1 [o_lb, 1].
      d.pose = decodePose(M, d.sigma, centre_lb, cam_lb, opts.coding);
      if (opts.pose != PoseSource::Head && kp.defined()) {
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

namespace {

// Input size and decoding settings for a run; creates its overlay folder.
Result<std::pair<int, DecodeOptions>> prepareRun(const LoadedNet& net, const InferOptions& opts) {
  const int imgsz = opts.imgsz > 0 ? opts.imgsz : net.meta.imgsz;
  if (imgsz % kMaxStride != 0 || imgsz < 64) return makeError("--imgsz must be a multiple of 32, at least 64");
  DecodeOptions dopts = opts.decode;
  dopts.coding = net.meta.coding;
  if (!opts.overlay_dir.empty()) {
    std::error_code ec;
    fs::create_directories(opts.overlay_dir, ec);
    if (ec) return makeError(opts.overlay_dir, "cannot create folder: " + ec.message());
  }
  return std::pair<int, DecodeOptions>{imgsz, dopts};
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

// Forward + decode for a group of images.
std::vector<std::vector<Detection>> runGroup(LoadedNet& net, const std::vector<Pending>& group, int imgsz, const DecodeOptions& dopts, double& seconds) {
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<torch::Tensor> images;
  std::vector<geometry::Letterbox> lbs;
  std::vector<geometry::PinholeCamera> cams;
  for (const auto& p : group) {
    const auto lb = geometry::Letterbox::compute(p.bgr.cols, p.bgr.rows, imgsz, imgsz);
    lbs.push_back(lb);
    cams.push_back(p.cam);
    images.push_back(imageTensor(p.bgr, lb));
  }
  torch::NoGradGuard ng;
  const auto device = net.net->parameters().front().device();
  auto dets = decode(net.net->forward(torch::stack(images).to(device)), lbs, cams, net.meta.objects, dopts);
  seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return dets;
}

}  // namespace

Result<std::vector<PoseEstimate>> predictBop(LoadedNet& net, const std::string& dataset_dir, const std::string& split,
                                             const InferOptions& opts) {
  auto split_dir = findSplit(dataset_dir, split);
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
  std::vector<PoseEstimate> est;
  ProgressBar bar("predict", static_cast<std::int64_t>(all.size()), "img");
  int overlays = 0;
  for (size_t k = 0; k < all.size(); k += static_cast<size_t>(std::max(1, opts.batch))) {
    std::vector<Pending> group;
    for (size_t j = k; j < std::min(all.size(), k + static_cast<size_t>(std::max(1, opts.batch))); ++j) {
      Pending p;
      p.bgr = cv::imread(all[j].rgb_path, cv::IMREAD_COLOR);
      if (p.bgr.empty()) return makeError(all[j].rgb_path, "cannot read image");
      p.cam = all[j].camera;
      p.cam.width = p.bgr.cols;
      p.cam.height = p.bgr.rows;
      p.scene_id = all[j].scene_id;
      p.im_id = all[j].im_id;
      p.gt = all[j].instances;
      group.push_back(std::move(p));
    }
    double secs = 0;
    const auto dets = runGroup(net, group, imgsz, dopts, secs);
    for (size_t j = 0; j < group.size(); ++j) {
      for (const auto& d : dets[j]) {
        PoseEstimate e;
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
  }
  bar.finish();
  return est;
}

Result<std::vector<std::vector<Detection>>> predictImages(LoadedNet& net, const std::vector<std::string>& images,
                                                         const geometry::PinholeCamera& camera, const InferOptions& opts) {
  auto run = prepareRun(net, opts);
  if (!run) return Error{run.error()};
  const auto [imgsz, dopts] = run.value();
  std::vector<std::vector<Detection>> all;
  for (const auto& path : images) {
    Pending p;
    p.bgr = cv::imread(path, cv::IMREAD_COLOR);
    if (p.bgr.empty()) return makeError(path, "cannot read image");
    p.cam = (p.bgr.cols == camera.width && p.bgr.rows == camera.height) ? camera : camera.resized(p.bgr.cols, p.bgr.rows);
    double secs = 0;
    auto dets = runGroup(net, {p}, imgsz, dopts, secs);
    if (!opts.overlay_dir.empty()) {
      cv::Mat img = p.bgr.clone();
      drawDetections(img, p.cam, dets[0], net.meta.objects);
      const std::string out = (fs::path(opts.overlay_dir) / (fs::path(path).stem().string() + ".jpg")).string();
      if (!cv::imwrite(out, img)) return makeError(out, "cannot write overlay");
    }
    all.push_back(std::move(dets[0]));
  }
  return all;
}

Result<bool> writeBopResultsCsv(const std::string& path, const std::vector<PoseEstimate>& estimates) {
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
