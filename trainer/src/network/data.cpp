// The network's input and output coding: samples -> batches (letterbox, tensors, padded targets), and head
// outputs -> detections (poses from the heads or the keypoints, NMS): decode.hpp.
#include "yk6d/trainer/network/data.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "yk6d/geometry/box_depth.hpp"
#include "yk6d/geometry/keypoints.hpp"
#include "yk6d/geometry/pose.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/trainer/network/decode.hpp"
#include "yk6d/trainer/network/strides.hpp"

namespace yk6d::trainer {

using torch::indexing::Slice;

int ObjectTable::classOf(int obj_id) const {
  for (size_t i = 0; i < objects.size(); ++i)
    if (objects[i].obj_id == obj_id) return static_cast<int>(i);
  return -1;
}

void expandSymmetries(ObjectInfo& o, double step_deg) {
  o.sym_rotations.clear();
  const double step = 2.0 * std::sin(step_deg * M_PI / 360.0);  // chord at unit radius
  for (const auto& p : o.symmetries.transforms(/*max_radius=*/1.0, /*max_step=*/step)) {
    bool dup = false;
    for (const auto& R : o.sym_rotations) dup = dup || (R - p.R_m2c).norm() < 1e-9;
    if (!dup) o.sym_rotations.push_back(p.R_m2c);
  }
  if (o.sym_rotations.empty()) o.sym_rotations.push_back(Eigen::Matrix3d::Identity());
}

torch::Tensor imageTensor(const cv::Mat& bgr, const geometry::Letterbox& lb) {
  cv::Mat resized;
  if (bgr.cols == lb.resized_width && bgr.rows == lb.resized_height) resized = bgr;
  else cv::resize(bgr, resized, cv::Size(lb.resized_width, lb.resized_height), 0, 0, cv::INTER_LINEAR);
  cv::Mat padded;
  cv::copyMakeBorder(resized, padded, lb.pad_top, lb.dst_height - lb.resized_height - lb.pad_top, lb.pad_left,
                     lb.dst_width - lb.resized_width - lb.pad_left, cv::BORDER_CONSTANT, cv::Scalar(114, 114, 114));
  cv::Mat rgb;
  cv::cvtColor(padded, rgb, cv::COLOR_BGR2RGB);
  auto t = torch::from_blob(rgb.data, {rgb.rows, rgb.cols, 3}, torch::kUInt8).clone();
  return t.permute({2, 0, 1}).to(torch::kFloat32).div_(255.0);
}

std::vector<geometry::Letterbox> batchLetterboxes(const std::vector<cv::Size>& sizes, int imgsz, bool rect) {
  std::vector<geometry::Letterbox> lbs;
  int w = 0, h = 0;
  for (const auto& s : sizes) {
    lbs.push_back(rect ? geometry::Letterbox::computeRect(s.width, s.height, imgsz, kMaxStride)
                       : geometry::Letterbox::compute(s.width, s.height, imgsz, imgsz));
    w = std::max(w, lbs.back().dst_width);
    h = std::max(h, lbs.back().dst_height);
  }
  for (auto& lb : lbs) lb = lb.padded(w, h);  // a smaller image of a mixed batch: centred in the shared size
  return lbs;
}

InstanceTarget instanceTarget(const generator::Sample& s, const generator::InstanceLabel& inst, const ObjectInfo& object, const BatchOptions& opts) {
  InstanceTarget t{inst.pose, inst.keypoints};
  if (!opts.sym_canonical || object.symmetries.empty()) return t;
  t.pose = geometry::canonicalPose(inst.pose, object.symmetries);
  const auto kps_cam = geometry::keypointsInCamera(geometry::modelKeypoints(object.box), t.pose);
  for (int k = 0; k < geometry::kNumKeypoints; ++k) {
    auto& kp = t.keypoints[static_cast<size_t>(k)];
    kp.z = kps_cam[static_cast<size_t>(k)].z();
    kp.uv = kp.z > 0 ? s.camera.project(kps_cam[static_cast<size_t>(k)]) : Eigen::Vector2d(-1e6, -1e6);
    if (kp.z <= 0 || !s.camera.inImage(kp.uv)) kp.visibility = generator::KeypointVisibility::Outside;
    else if (s.depth.empty()) kp.visibility = generator::KeypointVisibility::Visible;
    else kp.visibility = generator::keypointVisibility(kp.uv, kp.z, s.depth, opts.visib_tolerance);
  }
  return t;
}

Batch makeBatch(const std::vector<const generator::Sample*>& samples, const ObjectTable& objects, const BatchOptions& opts) {
  auto twins = [&](const ObjectInfo& o) { return opts.coding.planar_twin && thinBoxAxis(o.box) >= 0; };
  Batch b;
  const auto B = static_cast<std::int64_t>(samples.size());
  std::vector<torch::Tensor> images;
  // Kept instances per image.
  std::vector<std::vector<const generator::InstanceLabel*>> kept(samples.size());
  std::int64_t M = 0;
  size_t S = 1;
  for (size_t i = 0; i < samples.size(); ++i) {
    for (const auto& inst : samples[i]->instances) {
      const int c = objects.classOf(inst.obj_id);
      if (c < 0 || inst.bbox_visib.empty() || inst.visib_fract < opts.visib_min) continue;
      kept[i].push_back(&inst);
      const auto& o = objects.objects[static_cast<size_t>(c)];
      S = std::max(S, o.sym_rotations.size() * (twins(o) ? 2 : 1));
    }
    M = std::max<std::int64_t>(M, static_cast<std::int64_t>(kept[i].size()));
  }
  Targets& t = b.targets;
  t.labels = torch::zeros({B, M, 1}, torch::kLong);
  t.boxes = torch::zeros({B, M, 4});
  t.mask = torch::zeros({B, M, 1});
  t.R = torch::eye(3).repeat({B, M, 1, 1});
  t.sigma = torch::zeros({B, M, 1});
  t.kp = torch::zeros({B, M, 9, 3});
  t.sym = torch::eye(3).repeat({B, M, static_cast<std::int64_t>(S), 1, 1});
  auto labels = t.labels.accessor<std::int64_t, 3>();
  auto boxes = t.boxes.accessor<float, 3>();
  auto mask = t.mask.accessor<float, 3>();
  auto R = t.R.accessor<float, 4>();
  auto sigma = t.sigma.accessor<float, 3>();
  auto kp = t.kp.accessor<float, 4>();
  auto sym = t.sym.accessor<float, 5>();
  std::vector<cv::Size> sizes;
  for (const auto* s : samples) sizes.push_back(s->rgb.size());
  const std::vector<geometry::Letterbox> lbs = batchLetterboxes(sizes, opts.imgsz, opts.rect);
  for (size_t i = 0; i < samples.size(); ++i) {
    const generator::Sample& s = *samples[i];
    const auto& lb = lbs[i];
    b.letterbox.push_back(lb);
    b.cameras.push_back(s.camera);
    images.push_back(imageTensor(s.rgb, lb));
    for (size_t m = 0; m < kept[i].size(); ++m) {
      const auto& inst = *kept[i][m];
      const int c = objects.classOf(inst.obj_id);
      labels[static_cast<long>(i)][static_cast<long>(m)][0] = c;
      mask[static_cast<long>(i)][static_cast<long>(m)][0] = 1;
      const Eigen::Vector4d edges = inst.bbox_visib.edges();  // pixel edges in the image, then letterboxed
      const Eigen::Vector2d p0 = lb.forward(edges.head<2>()), p1 = lb.forward(edges.tail<2>());
      boxes[static_cast<long>(i)][static_cast<long>(m)][0] = static_cast<float>(p0.x());
      boxes[static_cast<long>(i)][static_cast<long>(m)][1] = static_cast<float>(p0.y());
      boxes[static_cast<long>(i)][static_cast<long>(m)][2] = static_cast<float>(p1.x());
      boxes[static_cast<long>(i)][static_cast<long>(m)][3] = static_cast<float>(p1.y());
      const InstanceTarget target = instanceTarget(s, inst, objects.objects[static_cast<size_t>(c)], opts);
      const Eigen::Matrix3d R_head = opts.coding.rotationTarget(target.pose.R_m2c, target.pose.t_m2c);
      for (int r = 0; r < 3; ++r)
        for (int q = 0; q < 3; ++q) R[static_cast<long>(i)][static_cast<long>(m)][r][q] = static_cast<float>(R_head(r, q));
      sigma[static_cast<long>(i)][static_cast<long>(m)][0] =
          static_cast<float>(opts.coding.sigma(target.pose.t_m2c.z(), PoseCoding::focalOf(lb.apply(s.camera))));
      for (int k = 0; k < 9; ++k) {
        const auto& kpt = target.keypoints[static_cast<size_t>(k)];
        const Eigen::Vector2d uv = lb.forward(kpt.uv);
        kp[static_cast<long>(i)][static_cast<long>(m)][k][0] = static_cast<float>(uv.x());
        kp[static_cast<long>(i)][static_cast<long>(m)][k][1] = static_cast<float>(uv.y());
        kp[static_cast<long>(i)][static_cast<long>(m)][k][2] = static_cast<float>(static_cast<int>(kpt.visibility));
      }
      const ObjectInfo& obj = objects.objects[static_cast<size_t>(c)];
      const auto& rots = obj.sym_rotations;
      auto putSym = [&](size_t k, const Eigen::Matrix3d& X) {
        for (int r = 0; r < 3; ++r)
          for (int q = 0; q < 3; ++q) sym[static_cast<long>(i)][static_cast<long>(m)][static_cast<long>(k)][r][q] = static_cast<float>(X(r, q));
      };
      for (size_t k = 0; k < rots.size(); ++k) putSym(k, rots[k]);
      if (twins(obj)) {
        // Each symmetric pose's planar twin, as the right factor X with R_head X = the twin's head target (it
        // depends on the pose, so it is made here, per instance).
        const int axis = thinBoxAxis(obj.box);
        const Eigen::Vector3d& t_m2c = target.pose.t_m2c;
        for (size_t k = 0; k < rots.size(); ++k) {
          const Eigen::Matrix3d twin_m2c = geometry::planarTwin(target.pose.R_m2c * rots[k], t_m2c, axis);
          putSym(rots.size() + k, R_head.transpose() * opts.coding.rotationTarget(twin_m2c, t_m2c));
        }
      }
    }
  }
  b.images = torch::stack(images);
  return b;
}

// ------------------------------------------------------------------------------------------------ decoding (decode.hpp)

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

Result<DepthSource> parseDepthSource(const std::string& name) {
  if (name == "sigma") return DepthSource::Sigma;
  if (name == "box") return DepthSource::Box;
  if (name == "nearer") return DepthSource::Nearer;
  return makeError("depth '" + name + "': must be sigma, box or nearer");
}

geometry::Pose withBoxDepth(const geometry::Pose& pose, const Eigen::Vector4d& box_xyxy, const ObjectInfo& object,
                            const geometry::PinholeCamera& cam, DepthSource source) {
  const double z_head = pose.t_m2c.z();
  if (source == DepthSource::Sigma || !(z_head > 0)) return pose;
  std::vector<Eigen::Vector3d> corners;
  if (object.support.empty()) {
    const auto kps = geometry::modelKeypoints(object.box);
    corners.assign(kps.begin(), kps.begin() + geometry::kNumCorners);
  }
  const geometry::BoxDepth bd = geometry::depthFromBoxSize(pose.R_m2c, object.support.empty() ? corners : object.support, cam.project(pose.t_m2c),
                                                           box_xyxy[2] - box_xyxy[0], box_xyxy[3] - box_xyxy[1], cam, z_head);
  const double z_box = bd.bound();
  if (!(z_box > 0)) return pose;
  const double z = source == DepthSource::Box ? z_box : std::min(z_head, z_box);
  return {pose.R_m2c, pose.t_m2c * (z / z_head)};  // along the same ray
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
      if (opts.depth != DepthSource::Sigma && c < static_cast<int>(objects.objects.size()))
        d.pose = withBoxDepth(d.pose, d.box, objects.objects[static_cast<size_t>(c)], cameras[static_cast<size_t>(b)], opts.depth);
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

}  // namespace yk6d::trainer
