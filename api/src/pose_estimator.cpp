// yk6d::PoseEstimator over the trainer's inference (trainer/inference/infer.hpp): the public header hides LibTorch.
#include "yk6d/yk6d.hpp"

#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "yk6d/core/result.hpp"
#include "yk6d/geometry/camera.hpp"
#include "yk6d/trainer/weights/checkpoint.hpp"
#include "yk6d/trainer/weights/load_net.hpp"
#include "yk6d/trainer/inference/infer.hpp"
#include "yk6d/trainer/inference/threads.hpp"
#include "yk6d_version.hpp"

namespace yk6d {

std::string version() { return kYk6dVersion; }

struct PoseEstimator::Impl {
  trainer::LoadedNet net;
  trainer::InferOptions opts;
};

PoseEstimator::PoseEstimator(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
PoseEstimator::PoseEstimator(PoseEstimator&&) noexcept = default;
PoseEstimator& PoseEstimator::operator=(PoseEstimator&&) noexcept = default;
PoseEstimator::~PoseEstimator() = default;

PoseEstimator PoseEstimator::load(const std::string& checkpoint, const EstimatorOptions& options) {
  try {
    if (options.threads > 0)
      trainer::setTorchThreads(options.threads);
    else
      trainer::keepBlasOnCallingThread();  // the embedding app's thread count stands
    auto impl = std::make_unique<Impl>();
    impl->net = trainer::loadNet(checkpoint).take();
    impl->opts.decode.conf = trainer::runScoreThreshold(impl->net.meta, options.conf);
    impl->opts.decode.iou = options.iou;
    impl->opts.decode.max_det = options.max_det;
    impl->opts.decode.pose = trainer::parsePoseSource(options.pose).take();
    impl->opts.imgsz = options.imgsz;
    impl->opts.rect = options.rect;
    if (auto imgsz = trainer::runInputSize(impl->net, options.imgsz, options.rect); !imgsz) throw Failure(checkpoint + ": " + imgsz.error());
    return PoseEstimator(std::move(impl));
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(e.what());  // Failure is internal: callers see std::runtime_error
  }
}

std::vector<ObjectPose> PoseEstimator::estimate(const cv::Mat& bgr, const Eigen::Matrix3d& K) const {
  if (bgr.empty()) throw std::invalid_argument("yk6d::PoseEstimator::estimate: empty image");
  if (bgr.depth() != CV_8U || (bgr.channels() != 1 && bgr.channels() != 3 && bgr.channels() != 4))
    throw std::invalid_argument("yk6d::PoseEstimator::estimate: need an 8-bit image with 1, 3 or 4 channels");
  const auto cam = geometry::PinholeCamera::fromIntrinsics(K(0, 0), K(1, 1), K(0, 2), K(1, 2), bgr.cols, bgr.rows, K(0, 1));
  if (!cam.valid() || K(1, 0) != 0 || K(2, 0) != 0 || K(2, 1) != 0 || K(2, 2) != 1)
    throw std::invalid_argument("yk6d::PoseEstimator::estimate: K is not a pinhole matrix [fx s cx; 0 fy cy; 0 0 1] with fx, fy > 0");
  cv::Mat img = bgr;
  if (bgr.channels() == 1) cv::cvtColor(bgr, img, cv::COLOR_GRAY2BGR);
  if (bgr.channels() == 4) cv::cvtColor(bgr, img, cv::COLOR_BGRA2BGR);
  auto dets = trainer::predictImage(impl_->net, img, cam, impl_->opts);
  if (!dets) throw std::runtime_error(dets.error());
  std::vector<ObjectPose> out;
  for (const auto& d : dets.value()) {
    ObjectPose p;
    p.obj_id = d.obj_id;
    p.name = impl_->net.meta.objects.objects.at(static_cast<size_t>(d.cls)).name;
    p.score = d.score;
    p.R_m2c = d.pose.R_m2c;
    p.t_m2c = d.pose.t_m2c;
    p.box_xyxy = d.box;
    p.keypoints = d.keypoints;
    out.push_back(std::move(p));
  }
  return out;
}

std::vector<ObjectPose> PoseEstimator::estimate(const cv::Mat& bgr, const cv::Matx33d& K) const {
  Eigen::Matrix3d k;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) k(r, c) = K(r, c);
  return estimate(bgr, k);
}

double PoseEstimator::conf() const { return impl_->opts.decode.conf; }
int PoseEstimator::imgsz() const { return impl_->opts.imgsz > 0 ? impl_->opts.imgsz : impl_->net.meta.imgsz; }

std::vector<std::pair<int, std::string>> PoseEstimator::objects() const {
  std::vector<std::pair<int, std::string>> out;
  for (const auto& o : impl_->net.meta.objects.objects) out.emplace_back(o.obj_id, o.name);
  return out;
}

}  // namespace yk6d
