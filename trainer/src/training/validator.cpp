#include "validator.hpp"

#include <algorithm>
#include <limits>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "yk6d/core/stats.hpp"
#include "yk6d/viz/overlay.hpp"

namespace yk6d::trainer {

std::vector<eval::GtPose> groundTruth(const generator::Sample& s, const ObjectTable& objects, double visib_min) {
  std::vector<eval::GtPose> out;
  for (const auto& gt : s.instances) {
    if (objects.classOf(gt.obj_id) < 0 || gt.visib_fract < visib_min) continue;
    eval::GtPose g;
    g.scene_id = s.scene_id;
    g.im_id = s.im_id;
    g.obj_id = gt.obj_id;
    g.pose = gt.pose;
    g.camera = s.camera;
    if (!gt.bbox_visib.empty()) g.box_visib = gt.bbox_visib.edges();
    out.push_back(g);
  }
  return out;
}

std::vector<eval::PoseEstimate> estimates(const generator::Sample& s, const std::vector<Detection>& dets) {
  std::vector<eval::PoseEstimate> out;
  for (const auto& d : dets) {
    eval::PoseEstimate e;
    e.scene_id = s.scene_id;
    e.im_id = s.im_id;
    e.obj_id = d.obj_id;
    e.score = d.score;
    e.pose = d.pose;
    e.box = d.box;
    out.push_back(e);
  }
  return out;
}

double fitness(const eval::EvalReport& r) {
  return r.mean.add_s_01d + 0.1 * r.mean.proj2d_5px + 0.01 * (1.0 - r.mean.rot_err_med_deg / 180.0);
}

Validator::Validator(ValData data, ObjectTable objects, std::map<int, eval::ScoringModel> models, ValOptions opts)
    : data_(std::move(data)), objects_(std::move(objects)), models_(std::move(models)), opts_(opts) {}

namespace {

cv::Mat overlayTile(const generator::Sample& s, const std::vector<Detection>& dets, const ObjectTable& objects, double conf) {
  cv::Mat img = s.rgb.clone();
  for (const auto& gt : s.instances) {
    const int c = objects.classOf(gt.obj_id);
    if (c >= 0) viz::drawBox3d(img, s.camera, gt.pose, objects.objects[static_cast<size_t>(c)].box, {0, 200, 0}, 1);
  }
  for (const auto& d : detectionsToDraw(dets, conf)) {
    viz::drawBox3d(img, s.camera, d.pose, objects.objects[static_cast<size_t>(d.cls)].box, {255, 0, 255}, 2);
    char buf[64];
    std::snprintf(buf, sizeof buf, "%s %.2f", objects.objects[static_cast<size_t>(d.cls)].name.c_str(), d.score);
    cv::putText(img, buf, cv::Point(static_cast<int>(d.box.x()), std::max(12, static_cast<int>(d.box.y()) - 4)), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                {255, 0, 255}, 1, cv::LINE_AA);
  }
  cv::resize(img, img, cv::Size(320, 320 * img.rows / std::max(1, img.cols)));
  return img;
}

cv::Mat mosaic(const std::vector<cv::Mat>& tiles) {
  if (tiles.empty()) return {};
  const int cols = std::min<int>(4, static_cast<int>(tiles.size()));
  const int rows = (static_cast<int>(tiles.size()) + cols - 1) / cols;
  cv::Mat m(rows * tiles[0].rows, cols * tiles[0].cols, CV_8UC3, cv::Scalar(114, 114, 114));
  for (size_t i = 0; i < tiles.size(); ++i) {
    const int r = static_cast<int>(i) / cols, c = static_cast<int>(i) % cols;
    const int h = std::min(tiles[i].rows, tiles[0].rows);
    tiles[i](cv::Rect(0, 0, std::min(tiles[i].cols, tiles[0].cols), h)).copyTo(m(cv::Rect(c * tiles[0].cols, r * tiles[0].rows, std::min(tiles[i].cols, tiles[0].cols), h)));
  }
  cv::putText(m, "green: ground truth   magenta: prediction", {8, m.rows - 8}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {255, 255, 255}, 1, cv::LINE_AA);
  return m;
}

}  // namespace

Result<eval::EvalReport> Validator::run(Yk6dNet& net, const torch::Device& device, const std::string& mosaic_path) {
  net->eval();
  torch::NoGradGuard ng;
  std::vector<eval::GtPose> gts, gts_calib, gts_any_visib;  // scored instances; to keep found; every instance (false positives)
  std::vector<std::pair<int, int>> images;
  std::vector<eval::PoseEstimate> ests;
  std::vector<cv::Mat> tiles;
  std::vector<double> kp_errors;
  BatchOptions bo;
  bo.imgsz = opts_.imgsz;
  bo.rect = opts_.rect;
  bo.visib_min = opts_.visib_min;
  bo.coding = opts_.decode.coding;
  const size_t n = data_.size();
  for (size_t k = 0; k < n; k += 8) {
    // Eight images at a time from one of the three sources: rendered now, read from the BOP split, or kept.
    const size_t end = std::min(n, k + 8);
    std::vector<generator::Sample> loaded;
    std::vector<const generator::Sample*> ptrs;
    if (data_.gen) {
      std::vector<std::int64_t> idx;
      for (size_t j = k; j < end; ++j) idx.push_back(static_cast<std::int64_t>(j));
      auto part = data_.gen->generate(idx);
      if (!part) {
        net->train();
        return Error{part.error()};
      }
      loaded = std::move(part).value();
    } else if (data_.bop) {
      for (size_t j = k; j < end; ++j) {
        auto s = data_.bop->load(j);
        if (!s) {
          net->train();
          return Error{s.error()};
        }
        loaded.push_back(std::move(s).value());
      }
    } else {
      for (size_t j = k; j < end; ++j) ptrs.push_back(&data_.samples[j]);
    }
    for (const auto& s : loaded) ptrs.push_back(&s);
    Batch b = makeBatch(ptrs, objects_, bo);
    auto dets = decode(net->forward(b.images.to(device)), b.letterbox, b.cameras, objects_, opts_.decode);
    for (size_t j = 0; j < ptrs.size(); ++j) {
      for (auto& g : groundTruth(*ptrs[j], objects_, opts_.visib_min)) gts.push_back(g);
      for (auto& g : groundTruth(*ptrs[j], objects_, std::max(opts_.visib_min, opts_.calib_visib))) gts_calib.push_back(g);
      for (auto& g : groundTruth(*ptrs[j], objects_, /*visib_min=*/0.0)) gts_any_visib.push_back(g);
      images.emplace_back(ptrs[j]->scene_id, ptrs[j]->im_id);
      // The keypoint head's own error against each instance's canonical keypoints, from the detection of its
      // object whose centre keypoint is nearest (an image may hold several instances of one object).
      for (const auto& inst : ptrs[j]->instances) {
        const int c = objects_.classOf(inst.obj_id);
        if (c < 0 || inst.visib_fract < opts_.visib_min) continue;
        BatchOptions canon = bo;
        canon.sym_canonical = true;
        const InstanceTarget t = instanceTarget(*ptrs[j], inst, objects_.objects[static_cast<size_t>(c)], canon);
        const Eigen::Vector2d centre = t.keypoints[geometry::kCentreKeypoint].uv;
        const Detection* det = nullptr;
        double nearest = std::numeric_limits<double>::infinity();
        for (const auto& d : dets[j]) {
          const double dist = (d.keypoints[geometry::kCentreKeypoint].head<2>() - centre).norm();
          if (d.cls == c && dist < nearest) {
            nearest = dist;
            det = &d;
          }
        }
        if (!det) continue;
        double sum = 0;
        int inside = 0;
        for (size_t q = 0; q < geometry::kNumKeypoints; ++q) {
          if (t.keypoints[q].visibility == generator::KeypointVisibility::Outside) continue;
          sum += (det->keypoints[q].head<2>() - t.keypoints[q].uv).norm();
          ++inside;
        }
        if (inside > 0) kp_errors.push_back(sum / inside);
      }
      for (auto& e : estimates(*ptrs[j], dets[j])) ests.push_back(e);
      if (static_cast<int>(tiles.size()) < opts_.overlays) tiles.push_back(overlayTile(*ptrs[j], dets[j], objects_, opts_.overlay_conf));
    }
  }
  net->train();
  if (!mosaic_path.empty() && !tiles.empty()) cv::imwrite(mosaic_path, mosaic(tiles));
  std::map<int, const eval::ScoringModel*> ptrs;
  for (const auto& [id, m] : models_) ptrs[id] = &m;
  if (gts.empty()) return makeError("validation: no ground-truth instance of the learnt objects is visible enough (visib_min) in " + data_.name);
  auto report = eval::scorePoses(gts, ests, ptrs);
  if (report && !kp_errors.empty()) report->kp_err_med_px = median(kp_errors);
  if (report) report->calibration = eval::calibrateScores(gts_calib, gts_any_visib, ests, images, ptrs, /*keep=*/0.99);
  return report;
}

}  // namespace yk6d::trainer
