// Samples -> batches: letterbox, tensors, padded targets.
#include "yk6d/trainer/data.hpp"

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "yk6d/geometry/keypoints.hpp"
#include "yk6d/geometry/pose.hpp"
#include "yk6d/trainer/decode.hpp"
#include "yk6d/trainer/strides.hpp"

namespace yk6d::trainer {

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

}  // namespace yk6d::trainer
