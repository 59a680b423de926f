// Trainer: SVD head gradients, geodesic loss, task-aligned assignment, decoding under letterbox, the network
// against Ultralytics' numbers, checkpoint/resume, overfitting a fixed set, and bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <map>
#include <numeric>
#include <fstream>
#include <random>
#include <set>
#include <sstream>
#include <thread>
#include <tuple>

#include <dlfcn.h>
#include <sched.h>
#include <unistd.h>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "yk6d/geometry/box_depth.hpp"
#include "yk6d/geometry/camera.hpp"
#include "yk6d/geometry/keypoints.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/core/file_lock.hpp"
#include "yk6d/trainer/inference/threads.hpp"
#include "yk6d/trainer/network/assigner.hpp"
#include "yk6d/trainer/weights/checkpoint.hpp"
#include "yk6d/trainer/weights/load_net.hpp"
#include "yk6d/trainer/network/decode.hpp"
#include "yk6d/eval/evaluate.hpp"
#include "yk6d/trainer/weights/export.hpp"
#include "yk6d/trainer/training/flat.hpp"
#include "yk6d/trainer/inference/infer.hpp"
#include "yk6d/trainer/network/loss.hpp"
#include "yk6d/trainer/network/model.hpp"
#include "yk6d/trainer/network/so3.hpp"
#include "yk6d/trainer/training/train.hpp"
#include "yk6d/generator/bop_source.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/trainer/network/data.hpp"
#include "yk6d/trainer/training/sources.hpp"
#include "temp_dir.hpp"

namespace fs = std::filesystem;
using namespace yk6d;
using namespace yk6d::trainer;
using namespace yk6d::eval;

namespace {

torch::Tensor toTensor(const Eigen::Matrix3d& M) {
  auto t = torch::zeros({3, 3}, torch::kDouble);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) t[r][c] = M(r, c);
  return t;
}

Eigen::Matrix3d toEigen(const torch::Tensor& t) {
  Eigen::Matrix3d M;
  auto a = t.to(torch::kDouble).contiguous();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) M(r, c) = a[r][c].item<double>();
  return M;
}

Eigen::Matrix3d randomRotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Matrix3d M;
  for (int i = 0; i < 9; ++i) M(i / 3, i % 3) = n(rng);
  return geometry::makeRotationMatrix(M);
}

fs::path tempDir(const std::string& name) {
  const fs::path p = yk6d::test::removeAtExit(fs::temp_directory_path() / ("yk6d_test_trainer_" + name + "_" + std::to_string(::getpid())));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

}  // namespace

// ------------------------------------------------------------------------------------------------ SO(3)

TEST(Svd, ProjectionMatchesEigenPath) {
  std::mt19937 rng(1);
  std::normal_distribution<double> n(0, 1);
  for (int k = 0; k < 50; ++k) {
    Eigen::Matrix3d M;
    for (int i = 0; i < 9; ++i) M(i / 3, i % 3) = n(rng);
    const Eigen::Matrix3d R = toEigen(svdToRotation(toTensor(M).unsqueeze(0))[0]);
    EXPECT_LT((R - geometry::makeRotationMatrix(M)).norm(), 1e-9);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-9);
    EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-9);
  }
}

TEST(Svd, GradientFiniteForNearDegenerateInputs) {
  std::vector<Eigen::Matrix3d> cases;
  cases.push_back(Eigen::Matrix3d::Identity());                         // all singular values equal
  cases.push_back(Eigen::Matrix3d::Identity() * 1e-7);                  // tiny
  cases.push_back(Eigen::Vector3d(1, 1, -1).asDiagonal());              // reflection with equal singular values
  cases.push_back(Eigen::Vector3d(2, 1, 0).asDiagonal());               // rank 2
  cases.push_back(Eigen::Vector3d(1, 0, 0).asDiagonal());               // rank 1
  cases.push_back(Eigen::Matrix3d::Zero());                             // nothing
  Eigen::Matrix3d near = Eigen::Matrix3d::Identity();
  near(0, 1) = 1e-12;
  cases.push_back(near);
  std::mt19937 rng(3);
  for (const auto& M : cases) {
    auto m = toTensor(M).unsqueeze(0).to(torch::kFloat32).requires_grad_(true);
    const auto R = svdToRotation(m);
    const auto target = toTensor(randomRotation(rng)).to(torch::kFloat32).unsqueeze(0);
    const auto loss = geodesicDistance(R, target).sum() + (R * torch::randn({1, 3, 3})).sum();
    loss.backward();
    ASSERT_TRUE(m.grad().defined());
    EXPECT_TRUE(m.grad().isfinite().all().item<bool>()) << M;
    EXPECT_TRUE(R.isfinite().all().item<bool>()) << M;
  }
}

TEST(Svd, GradientMatchesFiniteDifferences) {
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0, 1);
  for (int k = 0; k < 5; ++k) {
    auto m = torch::randn({1, 3, 3}, torch::kDouble).requires_grad_(true);
    const auto W = torch::randn({1, 3, 3}, torch::kDouble);
    (svdToRotation(m) * W).sum().backward();
    const auto g = m.grad().clone();
    const double h = 1e-6;
    for (int i = 0; i < 9; ++i) {
      auto mp = m.detach().clone();
      auto mm = m.detach().clone();
      mp.view({-1})[i] += h;
      mm.view({-1})[i] -= h;
      const double fd = ((svdToRotation(mp) * W).sum().item<double>() - (svdToRotation(mm) * W).sum().item<double>()) / (2 * h);
      EXPECT_NEAR(g.view({-1})[i].item<double>(), fd, 1e-5);
    }
  }
}

TEST(Geodesic, MatchesClosedFormAndStaysFinite) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0, M_PI);
  for (int k = 0; k < 40; ++k) {
    const Eigen::Matrix3d Ra = randomRotation(rng);
    const Eigen::Vector3d axis = Eigen::Vector3d::Random().normalized();
    const double theta = k == 0 ? 0.0 : (k == 1 ? M_PI : u(rng));
    const Eigen::Matrix3d Rb = Ra * geometry::rotationFromAxisAngle(axis, theta);
    const double d = geodesicDistance(toTensor(Ra), toTensor(Rb)).item<double>();
    EXPECT_NEAR(d, theta, 1e-6) << theta;
    const double acos_form = std::acos(std::clamp(((Ra.transpose() * Rb).trace() - 1) / 2, -1.0, 1.0));
    EXPECT_NEAR(d, acos_form, 1e-6);
  }
  // Finite gradients where arccos has none (0 and pi).
  for (double theta : {0.0, M_PI, 1e-9, M_PI - 1e-9}) {
    auto Ra = toTensor(Eigen::Matrix3d::Identity()).requires_grad_(true);
    const auto Rb = toTensor(geometry::rotationFromAxisAngle(Eigen::Vector3d(Eigen::Vector3d::UnitZ()), theta));
    geodesicDistance(Ra, Rb).backward();
    EXPECT_TRUE(Ra.grad().isfinite().all().item<bool>()) << theta;
  }
}

TEST(Geodesic, SymmetricMinimumPicksTheNearestSymmetry) {
  // 180-degree symmetry about z: R_gt Rz(pi) is as good as R_gt.
  std::mt19937 rng(9);
  const Eigen::Matrix3d Rgt = randomRotation(rng);
  const Eigen::Matrix3d Rz = geometry::rotationFromAxisAngle(Eigen::Vector3d(Eigen::Vector3d::UnitZ()), M_PI);
  const Eigen::Matrix3d Rpred = Rgt * Rz * geometry::rotationFromAxisAngle(Eigen::Vector3d(Eigen::Vector3d::UnitX()), 0.1);
  auto sym = torch::stack({toTensor(Eigen::Matrix3d::Identity()), toTensor(Rz)}).unsqueeze(0);
  const double with = rotationLoss(toTensor(Rpred).unsqueeze(0), toTensor(Rgt).unsqueeze(0), sym).item<double>();
  const double without = rotationLoss(toTensor(Rpred).unsqueeze(0), toTensor(Rgt).unsqueeze(0), sym.index({torch::indexing::Slice(), torch::indexing::Slice(0, 1)})).item<double>();
  EXPECT_NEAR(with, 0.1, 1e-6);
  EXPECT_GT(without, 2.5);
}


TEST(Geodesic, RawLossTargetsTheNearestSymmetryAndHoldsTheScale) {
  // rot_raw's target is the symmetric pose the geodesic minimum picked, and its value is the hand-computed
  // || m - R ||_F^2: a raw matrix 2 R_target is 3 off (|| R ||_F^2 = 3), whatever R_target is.
  std::mt19937 rng(10);
  const Eigen::Matrix3d Rgt = randomRotation(rng);
  const Eigen::Matrix3d Rz = geometry::rotationFromAxisAngle(Eigen::Vector3d(Eigen::Vector3d::UnitZ()), M_PI);
  const Eigen::Matrix3d Rpred = Rgt * Rz * geometry::rotationFromAxisAngle(Eigen::Vector3d(Eigen::Vector3d::UnitX()), 0.1);
  auto sym = torch::stack({toTensor(Eigen::Matrix3d::Identity()), toTensor(Rz)}).unsqueeze(0);
  torch::Tensor R_near;
  rotationLoss(toTensor(Rpred).unsqueeze(0), toTensor(Rgt).unsqueeze(0), sym, &R_near);
  ASSERT_EQ(R_near.sizes(), (std::vector<std::int64_t>{1, 3, 3}));
  const Eigen::Matrix3d want = Rgt * Rz;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(R_near[0][r][c].item<double>(), want(r, c), 1e-6);
  const auto m = (2.0 * toTensor(want)).reshape({1, 9});
  EXPECT_NEAR(rawRotationLoss(m, R_near).item<double>(), 3.0, 1e-6);
  // Its gradient pulls the raw matrix back towards the rotation: d/dm = 2 (m - R) = 2 R.
  auto m_var = m.clone().requires_grad_(true);
  rawRotationLoss(m_var, R_near).sum().backward();
  EXPECT_NEAR((m_var.grad().reshape({3, 3}) - 2.0 * toTensor(want)).abs().max().item<double>(), 0.0, 1e-6);
}
// ------------------------------------------------------------------------------------------------ assigner

namespace {

// Anchors on a 10 x 10 grid of pixel centres 0.5 .. 9.5 (stride 1).
torch::Tensor gridAnchors() {
  std::vector<float> v;
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 10; ++x) {
      v.push_back(x + 0.5f);
      v.push_back(y + 0.5f);
    }
  return torch::tensor(v).view({100, 2});
}

int anchorAt(int x, int y) { return y * 10 + x; }

}  // namespace

TEST(Assigner, PositivesAreInsideTheBoxAndTheBestAlignedGetsItsIoU) {
  const auto anchors = gridAnchors();
  const auto gt = torch::tensor({2.0f, 2.0f, 6.0f, 6.0f}).view({1, 1, 4});  // 16 anchor centres inside
  // Every anchor predicts a box overlapping the GT a little, except (3, 3), which predicts it exactly.
  auto pd_boxes = torch::tensor({3.0f, 3.0f, 7.0f, 7.0f}).repeat({1, 100, 1});
  pd_boxes[0][anchorAt(3, 3)] = torch::tensor({2.0f, 2.0f, 6.0f, 6.0f});
  pd_boxes[0][anchorAt(4, 3)] = torch::tensor({2.5f, 2.0f, 6.0f, 6.0f});
  const auto scores = torch::full({1, 100, 1}, 0.5f);
  AssignerOptions o;
  o.topk = 10;
  const Assignment a = taskAlignedAssign(scores, pd_boxes, anchors, torch::zeros({1, 1, 1}, torch::kLong), gt, torch::ones({1, 1, 1}), o);
  const auto fg = a.fg_mask[0];
  EXPECT_EQ(fg.sum().item<int>(), 10);  // top-k of the 16 inside
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 10; ++x) {
      const bool inside = x >= 2 && x < 6 && y >= 2 && y < 6;
      if (!inside) {
        EXPECT_FALSE(fg[anchorAt(x, y)].item<bool>()) << x << "," << y;
      }
    }
  EXPECT_TRUE(fg[anchorAt(3, 3)].item<bool>());
  EXPECT_TRUE(fg[anchorAt(4, 3)].item<bool>());
  // Target score = alignment normalised so the best anchor gets its IoU (1 here); the second gets less.
  EXPECT_NEAR(a.target_scores[0][anchorAt(3, 3)][0].item<float>(), 1.0f, 1e-4);
  const float second = a.target_scores[0][anchorAt(4, 3)][0].item<float>();
  EXPECT_GT(second, 0.0f);
  EXPECT_LT(second, 1.0f);
  // Hand value: align = s^0.5 IoU^6; normalised by max align (IoU 1), times max IoU (1) -> IoU^6 (CIoU here: the
  // boxes share the centre row, so the CIoU terms are small but not zero).
  const float ciou_val = ciou(torch::tensor({2.5f, 2.0f, 6.0f, 6.0f}), torch::tensor({2.0f, 2.0f, 6.0f, 6.0f})).item<float>();
  EXPECT_NEAR(second, std::pow(ciou_val, 6.0f), 1e-4);
  EXPECT_TRUE(torch::allclose(a.target_boxes[0][anchorAt(3, 3)], gt[0][0]));
}

TEST(Assigner, PresenceTargetsGiveTheBestAnchorOneAndKeepTheRatios) {
  const auto anchors = gridAnchors();
  const auto gt = torch::tensor({2.0f, 2.0f, 6.0f, 6.0f}).view({1, 1, 4});
  // No anchor predicts the GT exactly: the best, (3, 3), is off by half a cell, so its IoU is below 1.
  auto pd_boxes = torch::tensor({3.0f, 3.0f, 7.0f, 7.0f}).repeat({1, 100, 1});
  const auto best_box = torch::tensor({2.5f, 2.0f, 6.0f, 6.0f}), second_box = torch::tensor({2.0f, 2.0f, 5.2f, 6.0f});
  pd_boxes[0][anchorAt(3, 3)] = best_box;
  pd_boxes[0][anchorAt(4, 3)] = second_box;
  const auto scores = torch::full({1, 100, 1}, 0.5f);
  AssignerOptions o;
  const auto labels = torch::zeros({1, 1, 1}, torch::kLong);
  const Assignment iou = taskAlignedAssign(scores, pd_boxes, anchors, labels, gt, torch::ones({1, 1, 1}), o);
  o.presence_targets = true;
  const Assignment one = taskAlignedAssign(scores, pd_boxes, anchors, labels, gt, torch::ones({1, 1, 1}), o);
  const float ciou_best = ciou(best_box, gt[0][0]).item<float>(), ciou_second = ciou(second_box, gt[0][0]).item<float>();
  ASSERT_GT(ciou_best, ciou_second);
  ASSERT_LT(ciou_best, 0.95f);
  // Same positives either way; only the scale of the class targets differs.
  EXPECT_TRUE(torch::equal(iou.fg_mask, one.fg_mask));
  EXPECT_NEAR(iou.target_scores[0][anchorAt(3, 3)][0].item<float>(), ciou_best, 1e-4);
  EXPECT_NEAR(one.target_scores[0][anchorAt(3, 3)][0].item<float>(), 1.0f, 1e-5);
  // Equal class scores, so the alignment ratio is (CIoU_second / CIoU_best)^6 in both.
  const float ratio = std::pow(ciou_second / ciou_best, 6.0f);
  EXPECT_NEAR(one.target_scores[0][anchorAt(4, 3)][0].item<float>(), ratio, 1e-4);
  EXPECT_NEAR(iou.target_scores[0][anchorAt(4, 3)][0].item<float>(), ratio * ciou_best, 1e-4);
}

TEST(Assigner, TopKLimitsPositives) {
  const auto anchors = gridAnchors();
  const auto gt = torch::tensor({0.0f, 0.0f, 10.0f, 10.0f}).view({1, 1, 4});
  const auto pd = torch::tensor({0.0f, 0.0f, 10.0f, 10.0f}).repeat({1, 100, 1});
  auto scores = torch::full({1, 100, 1}, 0.1f);
  scores[0][7][0] = 0.9f;
  scores[0][42][0] = 0.8f;
  AssignerOptions o;
  o.topk = 2;
  const Assignment a = taskAlignedAssign(scores, pd, anchors, torch::zeros({1, 1, 1}, torch::kLong), gt, torch::ones({1, 1, 1}), o);
  EXPECT_EQ(a.fg_mask.sum().item<int>(), 2);
  EXPECT_TRUE(a.fg_mask[0][7].item<bool>());
  EXPECT_TRUE(a.fg_mask[0][42].item<bool>());
}

TEST(Assigner, SharedAnchorGoesToTheHigherIoU) {
  const auto anchors = gridAnchors();
  // Two overlapping GTs; anchor (4, 4) is inside both and predicts a box close to GT 1.
  const auto gt = torch::tensor({0.0f, 0.0f, 6.0f, 6.0f, 3.0f, 3.0f, 9.0f, 9.0f}).view({1, 2, 4});
  auto pd = torch::tensor({3.0f, 3.0f, 9.0f, 9.0f}).repeat({1, 100, 1});
  pd[0][anchorAt(4, 4)] = torch::tensor({2.8f, 2.8f, 9.0f, 9.0f});
  const auto scores = torch::full({1, 100, 1}, 0.5f);
  AssignerOptions o;
  o.topk = 100;
  const Assignment a = taskAlignedAssign(scores, pd, anchors, torch::zeros({1, 2, 1}, torch::kLong), gt, torch::ones({1, 2, 1}), o);
  ASSERT_TRUE(a.fg_mask[0][anchorAt(4, 4)].item<bool>());
  EXPECT_EQ(a.target_gt_idx[0][anchorAt(4, 4)].item<std::int64_t>(), 1);
  // Anchor (1, 1) is only inside GT 0.
  if (a.fg_mask[0][anchorAt(1, 1)].item<bool>()) {
    EXPECT_EQ(a.target_gt_idx[0][anchorAt(1, 1)].item<std::int64_t>(), 0);
  }
}

TEST(Assigner, PaddingAndEmptyImagesHaveNoPositives) {
  const auto anchors = gridAnchors();
  const auto scores = torch::full({2, 100, 1}, 0.5f);
  const auto pd = torch::tensor({2.0f, 2.0f, 6.0f, 6.0f}).repeat({2, 100, 1});
  const auto gt = torch::tensor({2.0f, 2.0f, 6.0f, 6.0f}).repeat({2, 1, 1});
  auto mask = torch::ones({2, 1, 1});
  mask[1][0][0] = 0;  // image 1: the GT row is padding
  const Assignment a = taskAlignedAssign(scores, pd, anchors, torch::zeros({2, 1, 1}, torch::kLong), gt, mask);
  EXPECT_GT(a.fg_mask[0].sum().item<int>(), 0);
  EXPECT_EQ(a.fg_mask[1].sum().item<int>(), 0);
  const Assignment e = taskAlignedAssign(scores, pd, anchors, torch::zeros({2, 0, 1}, torch::kLong), torch::zeros({2, 0, 4}), torch::zeros({2, 0, 1}));
  EXPECT_EQ(e.fg_mask.sum().item<int>(), 0);
}

namespace {
// One object, obj_id 1: a 10 cm cube without symmetries.
ObjectTable oneBoxObject() {
  ObjectTable objects;
  ObjectInfo info;
  info.obj_id = 1;
  info.box.min = Eigen::Vector3d::Constant(-0.05);
  info.box.max = Eigen::Vector3d::Constant(0.05);
  info.diameter = 0.17;
  expandSymmetries(info);
  objects.objects.push_back(info);
  return objects;
}
}  // namespace

// A batch made only of object-free images (issue 15): a finite loss whose only non-zero part is the class
// term, which pushes every score down; gradients finite. Then one such image beside one with a target.
TEST(Loss, NegativesOnlyBatchTrainsOnlyTheClassTerm) {
  torch::manual_seed(0);
  Yk6dNet net(loadModelSpec("yk6d11n", 1).take());
  net->train();
  const ObjectTable objects = oneBoxObject();
  std::vector<generator::Sample> samples(2);
  for (auto& s : samples) {
    s.camera = geometry::PinholeCamera::fromIntrinsics(100, 100, 31.5, 23.5, 64, 48);
    s.rgb = cv::Mat(48, 64, CV_8UC3, cv::Scalar(30, 90, 160));
  }
  const std::vector<const generator::Sample*> ptrs = {&samples[0], &samples[1]};
  BatchOptions bo;
  bo.imgsz = 64;
  const Batch batch = makeBatch(ptrs, objects, bo);
  EXPECT_EQ(batch.targets.boxes.size(1), 0);  // no instance in any image
  const LossResult loss = computeLoss(net->forward(batch.images), batch.targets, LossOptions{});
  ASSERT_TRUE(std::isfinite(loss.total.item<double>()));
  EXPECT_EQ(loss.positives, 0);
  for (size_t i = 0; i < kLossNames.size(); ++i) {
    if (std::string(kLossNames[i]) == "cls") EXPECT_GT(loss.parts[i], 0.0);
    else EXPECT_EQ(loss.parts[i], 0.0) << kLossNames[i];
  }
  loss.total.backward();
  double grad_norm = 0;
  for (const auto& p : net->parameters())
    if (p.grad().defined()) {
      ASSERT_TRUE(torch::isfinite(p.grad()).all().item<bool>());
      grad_norm += p.grad().norm().item<double>();
    }
  EXPECT_GT(grad_norm, 0.0);

  // Beside an image with a target: the same negative image adds only background anchors (mask 0 padding).
  generator::InstanceLabel inst;
  inst.obj_id = 1;
  inst.pose.t_m2c = {0, 0, 0.5};
  inst.bbox_visib = {20, 14, 24, 20};
  inst.bbox_obj = inst.bbox_visib;
  inst.visib_fract = 1.0;
  samples[0].instances.push_back(inst);
  const Batch mixed = makeBatch(ptrs, objects, bo);
  ASSERT_EQ(mixed.targets.mask.size(1), 1);
  EXPECT_EQ(mixed.targets.mask[1][0][0].item<float>(), 0.0f);
  net->zero_grad();
  const LossResult both = computeLoss(net->forward(mixed.images), mixed.targets, LossOptions{});
  ASSERT_TRUE(std::isfinite(both.total.item<double>()));
  EXPECT_GT(both.positives, 0);
}

// cls_loss: qfl on background only: every target is 0, so the class term is the sum over anchors of
// softplus(x) sigmoid(x)^2 (BCE against 0 times |0 - score|^2), over the target-score sum's floor of 1; plain BCE
// is the sum of softplus(x). Both by hand from the logits, in double.
TEST(Loss, QualityFocalLossOnBackgroundIsTheHandSum) {
  torch::manual_seed(0);
  Yk6dNet net(loadModelSpec("yk6d11n", 1).take());
  net->train();
  generator::Sample s;
  s.camera = geometry::PinholeCamera::fromIntrinsics(100, 100, 31.5, 23.5, 64, 48);
  s.rgb = cv::Mat(48, 64, CV_8UC3, cv::Scalar(30, 90, 160));
  BatchOptions bo;
  bo.imgsz = 64;
  const Batch batch = makeBatch({&s}, oneBoxObject(), bo);
  const HeadOutput out = net->forward(batch.images);
  const auto logits = out.cls.to(torch::kDouble).flatten();
  double bce = 0, qfl = 0;
  for (std::int64_t k = 0; k < logits.numel(); ++k) {
    const double x = logits[k].item<double>(), sp = std::log1p(std::exp(x)), p = 1 / (1 + std::exp(-x));
    bce += sp;
    qfl += sp * p * p;
  }
  const size_t cls = static_cast<size_t>(std::find(kLossNames.begin(), kLossNames.end(), std::string("cls")) - kLossNames.begin());
  LossOptions plain, focal;
  focal.qfl_beta = 2.0;
  EXPECT_NEAR(computeLoss(out, batch.targets, plain).parts[cls], bce, 1e-4 * bce);
  EXPECT_NEAR(computeLoss(out, batch.targets, focal).parts[cls], qfl, 1e-4 * qfl);
  EXPECT_LT(qfl, 0.5 * bce);  // the scores of a fresh head are far from 1, so the modulation is not a no-op here
}

TEST(Batch, HandMadeSamplesGiveTheirTargets) {
  // Two objects: 1 plain, 2 with a 180 degree turn about z (two symmetry rotations).
  ObjectTable objects;
  for (int id : {1, 2}) {
    ObjectInfo info;
    info.obj_id = id;
    info.box.min = Eigen::Vector3d::Constant(-0.05);
    info.box.max = Eigen::Vector3d::Constant(0.05);
    info.diameter = 0.17;
    if (id == 2) info.symmetries.discrete.push_back(geometry::Pose{geometry::rotZ<double>(M_PI), Eigen::Vector3d::Zero()});
    expandSymmetries(info);
    objects.objects.push_back(info);
  }
  ASSERT_EQ(objects.objects[1].sym_rotations.size(), 2u);

  // Image 0 (200 x 100, BGR 10 20 30): one target, and three instances that are not (unknown object, too
  // little visible, no visible box). Image 1: one instance of object 2. Image 2: none (a negative).
  std::vector<generator::Sample> samples(3);
  for (auto& s : samples) {
    s.camera = geometry::PinholeCamera::fromIntrinsics(100, 100, 99.5, 49.5, 200, 100);
    s.rgb = cv::Mat(100, 200, CV_8UC3, cv::Scalar(10, 20, 30));
  }
  generator::InstanceLabel a;
  a.obj_id = 1;
  a.pose.R_m2c = geometry::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitX(), 0.4);
  a.pose.t_m2c = {0.01, -0.02, 0.8};
  a.bbox_visib = {10, 20, 29, 9};  // pixels 10..39 x 20..29
  a.visib_fract = 0.8;
  for (int k = 0; k < geometry::kNumKeypoints; ++k) {
    a.keypoints[static_cast<size_t>(k)].uv = {50.0 + k, 40.0};
    a.keypoints[static_cast<size_t>(k)].visibility = static_cast<generator::KeypointVisibility>(k % 3);
  }
  generator::InstanceLabel unknown = a, hidden = a, boxless = a;
  unknown.obj_id = 7;
  hidden.visib_fract = 0.05;
  boxless.obj_id = 2;
  boxless.bbox_visib = {};
  samples[0].instances = {unknown, a, hidden, boxless};
  generator::InstanceLabel b = a;
  b.obj_id = 2;
  b.pose.t_m2c = {0, 0, 1.2};
  samples[1].instances = {b};

  BatchOptions bo;
  bo.imgsz = 64;
  bo.rect = false;  // imgsz x imgsz (the rect input: Batch.RectInputDropsThePaddingBandsAndShiftsTheTargets)
  bo.visib_min = 0.1;
  bo.sym_canonical = false;  // raw poses: R targets are the labels' own
  bo.coding.depth = {0.4, 1.2};
  const Batch batch = makeBatch({&samples[0], &samples[1], &samples[2]}, objects, bo);
  const Targets& t = batch.targets;
  ASSERT_EQ(t.boxes.sizes(), (std::vector<int64_t>{3, 1, 4}));
  ASSERT_EQ(t.sym.sizes(), (std::vector<int64_t>{3, 1, 2, 3, 3}));
  EXPECT_EQ(batch.images.sizes(), (std::vector<int64_t>{3, 3, 64, 64}));

  // Letterbox 200 x 100 -> 64: scale 0.32, 64 x 32, 16 rows of padding on top. A pixel edge e (continuous
  // coordinate e) maps to (e + 0.5) 0.32 - 0.5 (+ 16 in y): box edges 9.5, 19.5, 39.5, 29.5 by hand.
  const std::vector<float> box_px = {10 * 0.32f - 0.5f, 20 * 0.32f - 0.5f + 16, 40 * 0.32f - 0.5f, 30 * 0.32f - 0.5f + 16};
  for (int j = 0; j < 4; ++j) EXPECT_NEAR(t.boxes[0][0][j].item<float>(), box_px[static_cast<size_t>(j)], 1e-5) << "side " << j;
  EXPECT_EQ(t.labels[0][0][0].item<int64_t>(), 0);
  EXPECT_EQ(t.labels[1][0][0].item<int64_t>(), 1);
  EXPECT_EQ(t.mask[0][0][0].item<float>(), 1.0f);
  EXPECT_EQ(t.mask[1][0][0].item<float>(), 1.0f);
  EXPECT_EQ(t.mask[2][0][0].item<float>(), 0.0f);  // the negative: padding only
  for (int k = 0; k < geometry::kNumKeypoints; ++k) {
    EXPECT_NEAR(t.kp[0][0][k][0].item<float>(), (50.5 + k) * 0.32 - 0.5, 1e-4);
    EXPECT_NEAR(t.kp[0][0][k][1].item<float>(), 40.5 * 0.32 - 0.5 + 16, 1e-4);
    EXPECT_EQ(t.kp[0][0][k][2].item<float>(), static_cast<float>(k % 3));
  }
  EXPECT_LT((toEigen(t.R[0][0]) - a.pose.R_m2c).norm(), 1e-6);
  EXPECT_NEAR(t.sigma[0][0][0].item<float>(), 0.5, 1e-6);  // (0.8 - 0.4) / (1.2 - 0.4)
  EXPECT_NEAR(t.sigma[1][0][0].item<float>(), 1.0, 1e-6);
  // Symmetry rotations: object 2's two; object 1's one, padded with the identity.
  EXPECT_LT((toEigen(t.sym[1][0][1]) - geometry::rotZ<double>(M_PI)).norm(), 1e-6);
  EXPECT_LT((toEigen(t.sym[0][0][0]) - Eigen::Matrix3d::Identity()).norm(), 1e-6);
  EXPECT_LT((toEigen(t.sym[0][0][1]) - Eigen::Matrix3d::Identity()).norm(), 1e-6);
  // The image: RGB in [0, 1] inside, grey 114 in the padding.
  EXPECT_NEAR(batch.images[0][0][32][32].item<float>(), 30 / 255.0, 1e-6);
  EXPECT_NEAR(batch.images[0][2][32][32].item<float>(), 10 / 255.0, 1e-6);
  EXPECT_NEAR(batch.images[0][1][2][32].item<float>(), 114 / 255.0, 1e-6);
  EXPECT_EQ(batch.letterbox[0].pad_top, 16);
}

// rect (the default): the 200 x 100 images at 64 are 64 x 32, the square input without its 16-row bands; every
// target moves up by those 16 rows and nothing else changes. An image of another shape in the same batch makes
// the batch as large as both need, each image centred in it.
TEST(Batch, RectInputDropsThePaddingBandsAndShiftsTheTargets) {
  const ObjectTable objects = oneBoxObject();
  generator::Sample wide;
  wide.camera = geometry::PinholeCamera::fromIntrinsics(100, 100, 99.5, 49.5, 200, 100);
  wide.rgb = cv::Mat(100, 200, CV_8UC3, cv::Scalar(10, 20, 30));
  generator::InstanceLabel a;
  a.obj_id = 1;
  a.pose.t_m2c = {0.01, -0.02, 0.8};
  a.bbox_visib = {10, 20, 29, 9};
  a.visib_fract = 0.8;
  for (int k = 0; k < geometry::kNumKeypoints; ++k) a.keypoints[static_cast<size_t>(k)].uv = {50.0 + k, 40.0};
  wide.instances = {a};
  BatchOptions bo;
  bo.imgsz = 64;
  bo.coding.depth = {0.4, 1.2};
  ASSERT_TRUE(bo.rect);
  const Batch rect = makeBatch({&wide, &wide}, objects, bo);
  bo.rect = false;
  const Batch square = makeBatch({&wide, &wide}, objects, bo);
  EXPECT_EQ(rect.images.sizes(), (std::vector<int64_t>{2, 3, 32, 64}));
  EXPECT_EQ(rect.letterbox[0].pad_top, 0);
  EXPECT_TRUE(torch::equal(rect.images, square.images.slice(/*dim=*/2, /*start=*/16, /*end=*/48)));
  const auto shift = torch::tensor({0.0f, 16.0f, 0.0f, 16.0f});
  EXPECT_TRUE(torch::allclose(rect.targets.boxes + shift, square.targets.boxes, 0, 1e-5));
  EXPECT_TRUE(torch::allclose(rect.targets.kp.select(-1, 1) + 16, square.targets.kp.select(-1, 1), 0, 1e-4));
  EXPECT_TRUE(torch::equal(rect.targets.sigma, square.targets.sigma));  // the same scale, so the same focal length
  // With a 100 x 200 (portrait) image: 64 x 64, the wide one centred as in the square letterbox.
  generator::Sample tall = wide;
  tall.camera = geometry::PinholeCamera::fromIntrinsics(100, 100, 49.5, 99.5, 100, 200);
  tall.rgb = cv::Mat(200, 100, CV_8UC3, cv::Scalar(10, 20, 30));
  bo.rect = true;
  const Batch mixed = makeBatch({&wide, &tall}, objects, bo);
  EXPECT_EQ(mixed.images.sizes(), (std::vector<int64_t>{2, 3, 64, 64}));
  EXPECT_EQ(mixed.letterbox[0].pad_top, 16);
  EXPECT_EQ(mixed.letterbox[1].pad_left, 16);
  EXPECT_TRUE(torch::equal(mixed.images[0], square.images[0]));
}

// The network's input: letterboxed RGB in [0, 1], against a second path (a separate resize, cv::copyMakeBorder and
// a per-pixel read), for a resized and an unresized image; the memory is HWC (channels-last).
TEST(Batch, ImageTensorIsTheLetterboxedRgbImage) {
  cv::Mat bgr(90, 160, CV_8UC3);
  cv::theRNG().state = 7;
  cv::randu(bgr, cv::Scalar::all(0), cv::Scalar::all(256));
  for (const int side : {96, 160}) {
    const auto lb = geometry::Letterbox::compute(bgr.cols, bgr.rows, side, side);
    cv::Mat resized = bgr;
    if (lb.resized_width != bgr.cols) cv::resize(bgr, resized, cv::Size(lb.resized_width, lb.resized_height), 0, 0, cv::INTER_LINEAR);
    cv::Mat ref;
    cv::copyMakeBorder(resized, ref, lb.pad_top, side - lb.resized_height - lb.pad_top, lb.pad_left, side - lb.resized_width - lb.pad_left,
                       cv::BORDER_CONSTANT, cv::Scalar(114, 114, 114));
    const torch::Tensor t = imageTensor(bgr, lb);
    ASSERT_EQ(t.sizes(), (std::vector<std::int64_t>{3, side, side}));
    EXPECT_TRUE(t.unsqueeze(0).is_contiguous(torch::MemoryFormat::ChannelsLast));
    const auto a = t.accessor<float, 3>();
    int wrong = 0;
    for (int y = 0; y < side; ++y)
      for (int x = 0; x < side; ++x)
        for (int c = 0; c < 3; ++c)
          wrong += a[c][y][x] != static_cast<float>(ref.at<cv::Vec3b>(y, x)[2 - c]) / 255.0f ? 1 : 0;
    EXPECT_EQ(wrong, 0) << "side " << side;
    EXPECT_GT(lb.pad_top, 0);  // the padding is really there
  }
}

TEST(Loss, OneAnchorOneGtMatchesHandComputedTerms) {
  // One anchor (cell centre 2.5, 2.5 on stride 8) and one GT box [0.5, 0.5, 4.5, 6.5] in grid units. The head
  // says: box sides 2 grid units each (DFL logits one-hot at bin 2), class logit 1, rotation Rz(0.3), sigma
  // logit 0, keypoints at the cell's corner (2, 2) with visibility logits 2 (first) and 0.
  const int reg_max = 16;
  const double stride = 8, big = 30;
  auto f64 = torch::TensorOptions().dtype(torch::kDouble);
  HeadOutput out;
  out.anchors = torch::tensor({2.5, 2.5}, f64).view({1, 2});
  out.strides = torch::full({1, 1}, stride, f64);
  out.box = torch::zeros({1, 1, 4 * reg_max}, f64);
  for (int side = 0; side < 4; ++side) out.box[0][0][side * reg_max + 2] = big;
  out.cls = torch::ones({1, 1, 1}, f64);
  out.rot = toTensor(geometry::rotZ<double>(0.3)).reshape({1, 1, 9});
  out.depth = torch::zeros({1, 1, 1}, f64);
  out.kp = torch::zeros({1, 1, 27}, f64);
  out.kp[0][0][2] = 2.0;

  Targets t;
  t.labels = torch::zeros({1, 1, 1}, torch::kLong);
  t.boxes = torch::tensor({0.5, 0.5, 4.5, 6.5}, f64).view({1, 1, 4}) * stride;
  t.mask = torch::ones({1, 1, 1}, f64);
  t.R = torch::eye(3, f64).view({1, 1, 3, 3});
  t.sigma = torch::full({1, 1, 1}, 0.8, f64);
  t.sym = torch::eye(3, f64).view({1, 1, 1, 3, 3});
  t.kp = torch::zeros({1, 1, 9, 3}, f64);
  // Keypoint 0 at grid (5, 6), visible: 5 grid units from the prediction (3, 4, 5). Keypoint 1 at (2.6, 2.8),
  // occluded: 1 unit away. The rest outside the image (anywhere: they do not count).
  t.kp[0][0][0][0] = 5 * stride;
  t.kp[0][0][0][1] = 6 * stride;
  t.kp[0][0][0][2] = 2;
  t.kp[0][0][1][0] = 2.6 * stride;
  t.kp[0][0][1][1] = 2.8 * stride;
  t.kp[0][0][1][2] = 1;
  for (int k = 2; k < 9; ++k) t.kp[0][0][k][0] = 1000;

  LossOptions lo;
  const LossResult r = computeLoss(out, t, lo);
  ASSERT_EQ(r.positives, 1);

  // CIoU of the predicted box [0.5, 0.5, 4.5, 4.5] (4 x 4) and the GT (4 x 6), from the CIoU paper's formula.
  const double iou = 16.0 / (16 + 24 - 16);
  const double rho2 = 1.0, c2 = 4 * 4 + 6 * 6;                     // centres 1 apart; enclosing box 4 x 6
  const double v = 4 / (M_PI * M_PI) * std::pow(std::atan(4.0 / 6.0) - std::atan(1.0), 2);
  const double ciou_hand = iou - (rho2 / c2 + v * v / (v - iou + 1));
  // The anchor's class target is its IoU (the best anchor of its GT); the target scores sum to < 1, so the
  // normaliser is 1.
  const double score = ciou_hand;
  const double lse = std::log(std::exp(big) + (reg_max - 1));     // log-sum-exp of one side's DFL logits
  const double ce_bin2 = lse - big, ce_bin4 = lse;                 // sides l, t, r aim at 2; side b at 4
  const std::array<double, 7> want = {
      /*box=*/(1 - ciou_hand) * score,
      /*cls=*/std::log1p(std::exp(1.0)) - score * 1.0,            // BCE with logits at x = 1, target = score
      /*dfl=*/(3 * ce_bin2 + ce_bin4) / 4 * score,
      /*rot=*/0.3,                                                  // geodesic angle of Rz(0.3) from I
      /*depth=*/0.5 * 0.3 * 0.3,                                    // SmoothL1, beta 1: sigmoid(0) = 0.5 vs 0.8
      /*kp=*/9.0 / 2 * (5.0 + 1.0) / std::sqrt(4.0 * 6.0),          // (N_kp / sum v) sum v |d| / sqrt(area)
      /*kobj=*/(std::log1p(std::exp(-2.0)) + 8 * std::log(2.0)) / 9};  // BCE: only keypoint 0 is visible
  double total = 0;
  const std::array<double, 7> w = {lo.box, lo.cls, lo.dfl, lo.rot, lo.depth, lo.kp, lo.kobj};
  for (size_t i = 0; i < want.size(); ++i) {
    EXPECT_NEAR(r.parts[i], want[i], 1e-6 * std::max(1.0, want[i])) << kLossNames[i];
    total += w[i] * want[i];
  }
  EXPECT_NEAR(r.total.item<double>(), total, 1e-6 * total);  // times the batch size, 1

  // The paper's v (visible only): keypoint 1 drops out, N_kp / sum v = 9.
  lo.kp_inside = false;
  EXPECT_NEAR(computeLoss(out, t, lo).parts[5], 9.0 * 5.0 / std::sqrt(24.0), 1e-6);

  // depth_loss bce: BCE(logit 0, 0.8) less the target's entropy, by hand: log 2 + 0.8 ln 0.8 + 0.2 ln 0.2.
  lo.depth_bce = true;
  EXPECT_NEAR(computeLoss(out, t, lo).parts[4], std::log(2.0) + 0.8 * std::log(0.8) + 0.2 * std::log(0.2), 1e-9);
}

// The BCE depth loss is 0 at a perfect fit and its gradient on the logit is sigma_pred - sigma_gt at every depth,
// while SmoothL1 on sigma scales it by sigma (1 - sigma): near d_min (sigma_gt 0.02, predicted 0.1) SmoothL1's
// gradient is 11x smaller. Second path: autograd against the closed forms.
TEST(Loss, DepthBceGradientIsTheSigmaErrorAtEveryDepth) {
  auto f64 = torch::TensorOptions().dtype(torch::kDouble);
  const int reg_max = 16;
  auto make = [&](double logit) {
    HeadOutput out;
    out.anchors = torch::tensor({2.5, 2.5}, f64).view({1, 2});
    out.strides = torch::full({1, 1}, 8.0, f64);
    out.box = torch::zeros({1, 1, 4 * reg_max}, f64);
    for (int side = 0; side < 4; ++side) out.box[0][0][side * reg_max + 2] = 30;
    out.cls = torch::ones({1, 1, 1}, f64);
    out.rot = torch::eye(3, f64).reshape({1, 1, 9});
    out.depth = torch::full({1, 1, 1}, logit, f64).requires_grad_(true);
    return out;
  };
  Targets t;
  t.labels = torch::zeros({1, 1, 1}, torch::kLong);
  t.boxes = torch::tensor({0.5, 0.5, 4.5, 4.5}, f64).view({1, 1, 4}) * 8.0;
  t.mask = torch::ones({1, 1, 1}, f64);
  t.R = torch::eye(3, f64).view({1, 1, 3, 3});
  t.sym = torch::eye(3, f64).view({1, 1, 1, 3, 3});
  t.kp = torch::zeros({1, 1, 9, 3}, f64);
  for (double y : {0.02, 0.5, 0.97}) {
    t.sigma = torch::full({1, 1, 1}, y, f64);
    LossOptions lo;
    lo.depth_bce = true;
    const double exact_logit = std::log(y / (1 - y));
    EXPECT_NEAR(computeLoss(make(exact_logit), t, lo).parts[4], 0.0, 1e-12) << y;
    for (double p : {0.1, 0.6, 0.9}) {
      const double logit = std::log(p / (1 - p));
      HeadOutput out = make(logit);
      LossResult r = computeLoss(out, t, lo);
      r.total.backward();
      EXPECT_NEAR(out.depth.grad().item<double>(), lo.depth * (p - y), 1e-9) << y << " " << p;
      LossOptions l1;
      HeadOutput out1 = make(logit);
      computeLoss(out1, t, l1).total.backward();
      EXPECT_NEAR(out1.depth.grad().item<double>(), l1.depth * (p - y) * p * (1 - p), 1e-9) << y << " " << p;
    }
  }
}

// ------------------------------------------------------------------------------------------------ decoding

TEST(Decode, PoseIsInvariantUnderLetterboxAndResize) {
  std::mt19937 rng(11);
  const auto cam = geometry::PinholeCamera::fromIntrinsics(572.4, 573.6, 325.3, 242.0, 640, 480);
  geometry::Pose pose;
  pose.R_m2c = randomRotation(rng);
  pose.t_m2c = {0.05, -0.03, 0.8};
  ObjectTable objects;
  objects.objects.push_back({});
  objects.objects[0].obj_id = 3;
  for (int variant = 0; variant < 4; ++variant) {
  PoseCoding coding;  // every rotation frame and depth normalisation
  coding.rot_frame = variant % 2 ? RotFrame::Ray : RotFrame::Camera;
  coding.depth_norm = variant / 2 ? DepthNorm::Focal : DepthNorm::None;
  coding.depth = {0.4, 1.2};
  if (coding.depth_norm == DepthNorm::Focal) coding.depth = {0.2, 2.0};  // normalised t_z 0.44..1.75 from side 1024 to 256
  coding.f_ref = 500.0;
  for (int side : {640, 320, 256, 416, 1024}) {
    const auto lb = geometry::Letterbox::compute(cam.width, cam.height, side, side);
    const geometry::PinholeCamera cam_lb = lb.apply(cam);
    const Eigen::Vector2d centre_lb = lb.forward(cam.project(pose.t_m2c));
    // What the heads are trained to output for this pose at this input size.
    const double sigma = coding.sigma(pose.t_m2c.z(), PoseCoding::focalOf(cam_lb));
    const Eigen::Matrix3d R_head = coding.rotationTarget(pose.R_m2c, pose.t_m2c);
    // Direct: K folded with the letterbox.
    const geometry::Pose p = decodePose(R_head * 1.7, sigma, centre_lb, cam_lb, coding);
    EXPECT_LT((p.t_m2c - pose.t_m2c).norm(), 1e-9) << side;
    EXPECT_LT((p.R_m2c - pose.R_m2c).norm(), 1e-9);
    // Through decode(): one anchor whose raw outputs encode this pose at stride 8.
    HeadOutput out;
    const float stride = 8.0f;
    const Eigen::Vector2d a(std::floor(centre_lb.x() / stride) + 0.5, std::floor(centre_lb.y() / stride) + 0.5);
    out.anchors = torch::tensor({static_cast<float>(a.x()), static_cast<float>(a.y())}).view({1, 2});
    out.strides = torch::full({1, 1}, stride);
    out.box = torch::zeros({1, 1, 64});
    out.cls = torch::full({1, 1, 1}, 5.0f);
    std::vector<float> r9;
    for (int i = 0; i < 9; ++i) r9.push_back(static_cast<float>(R_head(i / 3, i % 3)));
    out.rot = torch::tensor(r9).view({1, 1, 9});
    out.depth = torch::full({1, 1, 1}, static_cast<float>(std::log(sigma / (1 - sigma))));
    auto kp = torch::zeros({1, 1, 27});
    kp[0][0][8 * 3 + 0] = static_cast<float>((centre_lb.x() / stride - (a.x() - 0.5)) / 2);
    kp[0][0][8 * 3 + 1] = static_cast<float>((centre_lb.y() / stride - (a.y() - 0.5)) / 2);
    out.kp = kp;
    DecodeOptions o;
    o.coding = coding;
    const auto dets = decode(out, {lb}, {cam}, objects, o);
    ASSERT_EQ(dets.size(), 1u);
    ASSERT_EQ(dets[0].size(), 1u);
    EXPECT_EQ(dets[0][0].obj_id, 3);
    EXPECT_LT((dets[0][0].pose.t_m2c - pose.t_m2c).norm(), 2e-5) << side;  // float outputs
    EXPECT_LT((dets[0][0].pose.R_m2c - pose.R_m2c).norm(), 1e-5);
    const Eigen::Vector2d c = dets[0][0].keypoints[8].head<2>();
    EXPECT_LT((c - cam.project(pose.t_m2c)).norm(), 1e-3) << side;  // keypoints come back in original pixels
  }
  }
}

// The box depth (decode's DepthSource): the head pose moved along its ray to the depth at which the model,
// turned by the head's rotation, fills the detection box; a box cut by an occluder only bounds it (nearer).
TEST(Decode, TheBoxDepthMovesTheHeadPoseAlongItsRayToTheBoxsDepth) {
  std::mt19937 rng(5);
  const auto cam = geometry::PinholeCamera::fromIntrinsics(286.2, 286.8, 162.6, 121.0, 320, 240);
  ObjectInfo obj;
  obj.box = {{-0.06, -0.03, -0.02}, {0.06, 0.03, 0.02}};
  std::vector<Eigen::Vector3d> pts_model;  // a box's corners and points inside it
  for (const auto& k : geometry::modelKeypoints(obj.box)) pts_model.push_back(k);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 200; ++i) pts_model.emplace_back(0.05 * u(rng), 0.025 * u(rng), 0.015 * u(rng));
  obj.support = geometry::supportPoints(pts_model);
  for (int k = 0; k < 10; ++k) {
    geometry::Pose gt{randomRotation(rng), Eigen::Vector3d(0.05 * u(rng), 0.04 * u(rng), 0.5 + 0.2 * u(rng))};
    Eigen::Vector4d box(1e9, 1e9, -1e9, -1e9);  // the posed model's projected box, by cam.project
    for (const auto& p : pts_model) {
      const Eigen::Vector2d q = cam.project(gt.R_m2c * p + gt.t_m2c);
      box << std::min(box[0], q.x()), std::min(box[1], q.y()), std::max(box[2], q.x()), std::max(box[3], q.y());
    }
    const geometry::Pose head{gt.R_m2c, gt.t_m2c * 1.25};  // the head 25% too far on the right ray
    const geometry::Pose by_box = withBoxDepth(head, box, obj, cam, DepthSource::Box);
    EXPECT_LT((by_box.t_m2c - gt.t_m2c).norm(), 0.005 * gt.t_m2c.norm()) << k;
    EXPECT_LT((by_box.R_m2c - gt.R_m2c).norm(), 1e-12);
    EXPECT_LT((withBoxDepth(head, box, obj, cam, DepthSource::Nearer).t_m2c - gt.t_m2c).norm(), 0.005 * gt.t_m2c.norm()) << k;
    EXPECT_EQ(withBoxDepth(head, box, obj, cam, DepthSource::Sigma).t_m2c, head.t_m2c);
    // The head 20% too near: nearer keeps it, box does not.
    const geometry::Pose near_head{gt.R_m2c, gt.t_m2c * 0.8};
    EXPECT_EQ(withBoxDepth(near_head, box, obj, cam, DepthSource::Nearer).t_m2c, near_head.t_m2c);
    EXPECT_LT((withBoxDepth(near_head, box, obj, cam, DepthSource::Box).t_m2c - gt.t_m2c).norm(), 0.005 * gt.t_m2c.norm()) << k;
    // Without support points (a checkpoint from before them) the 3D box's corners stand in: exact here, where
    // the corners are model points.
    ObjectInfo old = obj;
    old.support.clear();
    EXPECT_LT((withBoxDepth(head, box, old, cam, DepthSource::Box).t_m2c - gt.t_m2c).norm(), 0.005 * gt.t_m2c.norm()) << k;
  }
  EXPECT_TRUE(parseDepthSource("nearer").ok());
  EXPECT_FALSE(parseDepthSource("mean").ok());
  // Checkpoints carry the support points; an old one without the key reads none.
  CheckpointMeta meta;
  meta.objects.objects.push_back(obj);
  meta.objects.objects[0].sym_rotations = {Eigen::Matrix3d::Identity()};
  meta.nc = 1;
  std::string text = checkpointMetaYaml(meta);
  const CheckpointMeta back = parseCheckpointMeta(text, "x.pt").take();
  ASSERT_EQ(back.objects.objects[0].support.size(), obj.support.size());
  for (size_t i = 0; i < obj.support.size(); ++i) EXPECT_LT((back.objects.objects[0].support[i] - obj.support[i]).norm(), 1e-12);
  const auto at = text.find("support:");
  ASSERT_NE(at, std::string::npos);
  text.erase(at, text.find('\n', at) - at + 1);
  EXPECT_TRUE(parseCheckpointMeta(text, "old.pt").take().objects.objects[0].support.empty());
}

TEST(Decode, FocalDepthNormDependsOnTheLookNotTheCamera) {
  // The same head outputs mean the same apparent size. Doubling the effective focal length (a longer lens, or
  // a letterbox that scales the image up) puts that look at twice the depth with depth_norm focal; with none
  // t_z stays, as the paper's sigma does.
  const auto cam = geometry::PinholeCamera::fromIntrinsics(572.4, 573.6, 325.3, 242.0, 640, 480);
  const auto cam2 = geometry::PinholeCamera::fromIntrinsics(2 * 572.4, 2 * 573.6, 325.3, 242.0, 640, 480);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  for (int side : {256, 320, 640}) {
    const auto lb = geometry::Letterbox::compute(640, 480, side, side);
    const Eigen::Vector2d centre_lb(0.5 * side + 7.0, 0.5 * side - 3.0);
    PoseCoding focal;
    focal.depth = {0.4, 1.2};
    focal.depth_norm = DepthNorm::Focal;
    focal.f_ref = 286.0;
    PoseCoding none = focal;
    none.depth_norm = DepthNorm::None;
    for (double sigma : {0.1, 0.5, 0.9}) {
      const double z1 = decodePose(R, sigma, centre_lb, lb.apply(cam), focal).t_m2c.z();
      const double z2 = decodePose(R, sigma, centre_lb, lb.apply(cam2), focal).t_m2c.z();
      EXPECT_NEAR(z2 / z1, 2.0, 1e-9) << side;
      // Hand-computed: t_z = depth(sigma) x f_eff / f_ref.
      const double f_eff = std::sqrt(cam.fx() * cam.fy()) * lb.resized_width / 640.0;
      EXPECT_NEAR(z1, focal.depth.depth(sigma) * f_eff / 286.0, 1e-9);
      EXPECT_NEAR(decodePose(R, sigma, centre_lb, lb.apply(cam2), none).t_m2c.z(), none.depth.depth(sigma), 1e-12);
    }
    // The target round-trips: sigma(t_z) decodes back to t_z at any input size.
    const double f_eff = PoseCoding::focalOf(lb.apply(cam));
    EXPECT_NEAR(focal.depthOf(focal.sigma(0.77, f_eff), f_eff), 0.77, 1e-12);
  }
}

TEST(Decode, RayFrameRotationIsTheSameWhereverTheObjectSits) {
  // An object turned the same way relative to its viewing ray (allocentric R_allo) looks the same anywhere in
  // the image; its camera-frame rotation R_ray(t) R_allo differs. The ray frame's target is R_allo throughout.
  std::mt19937 rng(5);
  const Eigen::Matrix3d R_allo = randomRotation(rng);
  PoseCoding ray;
  ray.rot_frame = RotFrame::Ray;
  for (const Eigen::Vector3d& t : {Eigen::Vector3d(0, 0, 0.5), Eigen::Vector3d(0.2, -0.1, 0.5), Eigen::Vector3d(-0.3, 0.25, 0.6)}) {
    // R_ray by hand: axis z x t, angle between z and t.
    const Eigen::Vector3d axis = Eigen::Vector3d::UnitZ().cross(t);
    const double angle = std::acos(t.normalized().z());
    const Eigen::Matrix3d R_ray = axis.norm() > 0 ? Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix() : Eigen::Matrix3d::Identity();
    const Eigen::Matrix3d R_m2c = R_ray * R_allo;
    EXPECT_LT((ray.rotationTarget(R_m2c, t) - R_allo).norm(), 1e-12);
    EXPECT_LT((ray.rotationFromHead(R_allo, t) - R_m2c).norm(), 1e-12);
    EXPECT_LT((R_ray * Eigen::Vector3d::UnitZ() - t.normalized()).norm(), 1e-12);  // the optical axis onto the ray
  }
}

// ------------------------------------------------------------------------------------------------ network

TEST(Network, MatchesUltralyticsYolo11Counts) {
  // Ultralytics' YOLO11n backbone+neck layer parameter counts (its model summary), then our 6D head.
  const ModelSpec spec = loadModelSpec("yk6d11n", 1).take();
  Yk6dNet net(spec);
  const std::string d = net->describe();
  for (const char* p : {" 464 ", " 4672 ", " 6640 ", " 36992 ", " 26080 ", " 147712 ", " 87040 ", " 295424 ", " 346112 ", " 164608 ",
                        " 249728 ", " 111296 ", " 32096 ", " 86720 ", " 378880 "})
    EXPECT_NE(d.find(p), std::string::npos) << p << "\n" << d;
  const ModelSummary s = summarize(net, 640);
  EXPECT_NEAR(static_cast<double>(s.parameters), 2.85e6, 0.03e6);  // the paper: 2.85 M
  EXPECT_NEAR(s.gflops, 7.3, 0.15);                                   // the paper: 7.3 GFLOPs
  // Output shapes at 256: 32x32 + 16x16 + 8x8 anchors.
  const HeadOutput o = net->forward(torch::zeros({2, 3, 256, 256}));
  EXPECT_EQ(o.box.sizes(), (std::vector<std::int64_t>{2, 1344, 64}));
  EXPECT_EQ(o.rot.sizes(), (std::vector<std::int64_t>{2, 1344, 9}));
  EXPECT_EQ(o.kp.sizes(), (std::vector<std::int64_t>{2, 1344, 27}));
  EXPECT_EQ(o.depth.sizes(), (std::vector<std::int64_t>{2, 1344, 1}));
  // The no-keypoint ablation has no keypoint output and fewer parameters.
  Yk6dNet nokp(loadModelSpec("yk6d11n", 1, "", /*keypoints=*/0).take());
  EXPECT_FALSE(nokp->forward(torch::zeros({1, 3, 64, 64})).kp.defined());
  EXPECT_LT(summarize(nokp, 64).parameters, s.parameters);
}

// The ONNX export against LibTorch: the graph (BatchNorm folded, attention, upsampling, the head) run by OpenCV
// DNN gives the same raw outputs and the same decoded poses, and carries the meta decoding needs.
namespace {

// Objects with boxes of half-extent `half` x obj_id (m), centred, without symmetries: what a checkpoint lists.
ObjectTable boxObjects(const std::vector<int>& ids, const Eigen::Vector3d& half) {
  ObjectTable t;
  for (int id : ids) {
    ObjectInfo o;
    o.obj_id = id;
    o.name = "obj" + std::to_string(id);
    o.box.max = half * id;
    o.box.min = -o.box.max;
    o.diameter = 2 * o.box.max.norm();
    expandSymmetries(o);
    t.objects.push_back(o);
  }
  return t;
}

}  // namespace

TEST(Export, OnnxInOpenCvDnnMatchesLibTorch) {
  torch::manual_seed(3);
  LoadedNet ln;
  const ModelSpec spec = loadModelSpec("yk6d11n", /*nc=*/2).take();
  ln.net = Yk6dNet(spec);
  {
    torch::NoGradGuard ng;  // BatchNorm statistics far from (0, 1), so folding them matters
    for (auto& b : ln.net->named_buffers()) {
      if (b.key().find("running_mean") != std::string::npos) b.value().copy_(torch::randn_like(b.value()) * 0.2);
      if (b.key().find("running_var") != std::string::npos) b.value().copy_(torch::rand_like(b.value()) + 0.5);
    }
    for (auto& p : ln.net->named_parameters())
      if (p.key().find("bn.") != std::string::npos) p.value().add_(torch::randn_like(p.value()) * 0.1);
  }
  ln.net->eval();
  describeNetwork(ln.meta, spec);
  ln.meta.imgsz = 128;
  ln.meta.coding.depth = {0.3, 1.2};
  ln.meta.coding.rot_frame = RotFrame::Ray;
  ln.meta.objects = boxObjects({4, 9}, Eigen::Vector3d(0.04, 0.03, 0.02));
  const fs::path path = fs::temp_directory_path() / ("yk6d_test_export_" + std::to_string(::getpid()) + ".onnx");
  ASSERT_TRUE(exportOnnx(ln, path.string()).ok());
  auto back = loadNet(path.string());
  ASSERT_TRUE(back.ok()) << back.error();
  fs::remove(path);
  EXPECT_TRUE(back.value().onnx != nullptr);
  EXPECT_EQ(back.value().meta.imgsz, 128);
  ASSERT_EQ(back.value().meta.objects.objects.size(), 2u);
  EXPECT_EQ(back.value().meta.objects.objects[1].obj_id, 9);
  EXPECT_EQ(back.value().meta.objects.objects[1].box.max, ln.meta.objects.objects[1].box.max);
  EXPECT_EQ(back.value().meta.coding.rot_frame, RotFrame::Ray);
  EXPECT_EQ(back.value().meta.coding.depth.d_max, 1.2);

  torch::NoGradGuard ng;
  const torch::Tensor x = torch::rand({2, 3, 128, 128});
  const HeadOutput a = ln.forward(x), b = back.value().forward(x);
  const std::vector<std::pair<torch::Tensor, torch::Tensor>> pairs{{a.box, b.box}, {a.cls, b.cls}, {a.rot, b.rot}, {a.depth, b.depth}, {a.kp, b.kp}};
  for (const auto& [ta, tb] : pairs) {
    ASSERT_EQ(ta.sizes(), tb.sizes());
    EXPECT_LT((ta - tb).abs().max().item<double>(), 1e-4 * std::max(1.0, ta.abs().max().item<double>()));
  }
  EXPECT_TRUE(torch::equal(a.anchors, b.anchors));
  EXPECT_TRUE(torch::equal(a.strides, b.strides));
  // The poses decoded from either: the best detection of each image is the same one.
  const auto cam = geometry::PinholeCamera::fromIntrinsics(150, 150, 63.5, 63.5, 128, 128);
  const std::vector<geometry::Letterbox> lbs(2, geometry::Letterbox::compute(128, 128, 128, 128));
  DecodeOptions dopts;
  dopts.conf = 0;
  dopts.coding = ln.meta.coding;
  const auto da = decode(a, lbs, {cam, cam}, ln.meta.objects, dopts), db = decode(b, lbs, {cam, cam}, ln.meta.objects, dopts);
  for (size_t i = 0; i < 2; ++i) {
    ASSERT_FALSE(da[i].empty());
    ASSERT_FALSE(db[i].empty());
    EXPECT_EQ(da[i][0].obj_id, db[i][0].obj_id);
    EXPECT_NEAR(da[i][0].score, db[i][0].score, 1e-5);
    EXPECT_LT((da[i][0].pose.R_m2c - db[i][0].pose.R_m2c).norm(), 1e-4);
    EXPECT_LT((da[i][0].pose.t_m2c - db[i][0].pose.t_m2c).norm(), 1e-4);
  }

  // Exporting an ONNX file again, or at a size that is not a multiple of 32, is an error.
  EXPECT_FALSE(exportOnnx(back.value(), path.string()).ok());
  EXPECT_FALSE(exportOnnx(ln, path.string(), 100).ok());
  EXPECT_FALSE(fs::exists(path));
}

// ------------------------------------------------------------------------------------------------ export matrix
//
// Every head and layout option, alone and together, exported and run in OpenCV DNN: the raw outputs equal
// LibTorch's (the checkpoint loaded as predict loads it: channels-last, BatchNorm folded, head stems fused) to
// 1e-4 of each output's largest value, and the best detection decodes to the same pose. The weights look
// trained: every convolution drawn at a He-like scale and BatchNorm far from (1, 0) and (0, 1), so the heads'
// outputs are spread, not a fresh init's near-constants (the demo's weights once failed where a fresh
// network passed).
namespace {

struct ExportCase {
  std::string name, model = "yk6d11n";
  int rot_ch = -1, depth_ch = -1;
  bool ray = false, focal = false, kpt = true, rect = false;
  int imgsz = 128;
};

void makeTrainedLooking(Yk6dNet& net) {
  torch::NoGradGuard ng;
  for (auto& p : net->named_parameters()) {
    torch::Tensor& v = p.value();
    if (v.dim() == 4) {
      const double fan_in = static_cast<double>(v.size(1) * v.size(2) * v.size(3));
      v.copy_(torch::randn_like(v) * std::sqrt(2.0 / fan_in));
    } else if (p.key().find("bn.weight") != std::string::npos) {
      v.copy_(torch::rand_like(v) * 0.6 + 0.7);
    } else {
      v.copy_(torch::randn_like(v) * 0.5);  // BatchNorm shifts and the last layers' biases
    }
  }
  for (auto& b : net->named_buffers()) {
    if (b.key().find("running_mean") != std::string::npos) b.value().copy_(torch::randn_like(b.value()) * 0.5);
    if (b.key().find("running_var") != std::string::npos) b.value().copy_(torch::rand_like(b.value()) + 0.5);
  }
}

}  // namespace

class ExportMatrix : public ::testing::TestWithParam<ExportCase> {};
TEST_P(ExportMatrix, OnnxInOpenCvDnnMatchesLibTorch) {
  const ExportCase& c = GetParam();
  torch::manual_seed(11);
  ModelSpec spec = loadModelSpec(c.model, /*nc=*/2, "", c.kpt ? 1 : 0).take();
  if (c.rot_ch >= 0) spec = withHeadWidth(spec, "rot_ch", c.rot_ch).take();
  if (c.depth_ch >= 0) spec = withHeadWidth(spec, "depth_ch", c.depth_ch).take();
  Yk6dNet net(spec);
  makeTrainedLooking(net);
  CheckpointMeta meta;
  describeNetwork(meta, spec);
  meta.imgsz = c.imgsz;
  meta.rect = c.rect;
  meta.coding.depth = {0.25, 1.5};
  meta.coding.rot_frame = c.ray ? RotFrame::Ray : RotFrame::Camera;
  meta.coding.depth_norm = c.focal ? DepthNorm::Focal : DepthNorm::None;
  meta.coding.f_ref = c.focal ? 180.0 : 0.0;
  meta.objects = boxObjects({3, 8}, Eigen::Vector3d(0.03, 0.02, 0.015));
  const fs::path dir = tempDir("export_" + c.name);
  const std::string pt = (dir / "best.pt").string(), onnx = (dir / "best.onnx").string();
  ASSERT_TRUE(saveCheckpoint(pt, meta, net, nullptr, nullptr).ok());
  LoadedNet lt = loadNet(pt).take();  // as export and predict load it
  EXPECT_EQ(lt.net->headWidth("rot"), spec.rot_ch > 0 ? spec.rot_ch : net->headWidth("rot"));
  auto exported = exportOnnx(lt, onnx);
  ASSERT_TRUE(exported.ok()) << exported.error();
  auto back = loadNet(onnx);
  ASSERT_TRUE(back.ok()) << back.error();
  ASSERT_TRUE(back.value().onnx != nullptr);
  EXPECT_EQ(back.value().meta.imgsz, c.imgsz);
  EXPECT_EQ(back.value().meta.coding.rot_frame, meta.coding.rot_frame);
  EXPECT_EQ(back.value().meta.coding.depth_norm, meta.coding.depth_norm);
  EXPECT_EQ(back.value().meta.coding.f_ref, meta.coding.f_ref);
  EXPECT_FALSE(back.value().meta.rect) << "the ONNX input is square whatever the training letterbox";

  torch::NoGradGuard ng;
  const torch::Tensor x = torch::rand({2, 3, c.imgsz, c.imgsz});
  const HeadOutput a = lt.forward(x), b = back.value().forward(x);
  const std::vector<std::tuple<const char*, torch::Tensor, torch::Tensor>> outs{
      {"box", a.box, b.box}, {"cls", a.cls, b.cls}, {"rot", a.rot, b.rot}, {"depth", a.depth, b.depth}, {"kp", a.kp, b.kp}};
  for (const auto& [name, ta, tb] : outs) {
    ASSERT_EQ(ta.defined(), tb.defined()) << name;
    if (!ta.defined()) continue;
    ASSERT_EQ(ta.sizes(), tb.sizes()) << name;
    const double largest = ta.abs().max().item<double>();
    EXPECT_GT(ta.std().item<double>(), 0.05) << name << ": outputs too uniform to test anything";
    EXPECT_LT((ta - tb).abs().max().item<double>(), 1e-4 * largest) << name << " (largest " << largest << ")";
  }
  EXPECT_EQ(a.kp.defined(), c.kpt);
  const auto cam = geometry::PinholeCamera::fromIntrinsics(170, 171, 0.5 * c.imgsz - 0.5, 0.5 * c.imgsz - 0.5, c.imgsz, c.imgsz);
  const std::vector<geometry::Letterbox> lbs(2, geometry::Letterbox::compute(c.imgsz, c.imgsz, c.imgsz, c.imgsz));
  DecodeOptions dopts;
  dopts.conf = 0;
  dopts.coding = meta.coding;
  const auto da = decode(a, lbs, {cam, cam}, meta.objects, dopts), db = decode(b, lbs, {cam, cam}, meta.objects, dopts);
  for (size_t i = 0; i < 2; ++i) {
    ASSERT_FALSE(da[i].empty());
    ASSERT_FALSE(db[i].empty());
    EXPECT_EQ(da[i][0].obj_id, db[i][0].obj_id);
    EXPECT_NEAR(da[i][0].score, db[i][0].score, 1e-4);
    EXPECT_LT((da[i][0].pose.R_m2c - db[i][0].pose.R_m2c).norm(), 1e-3);
    EXPECT_LT((da[i][0].pose.t_m2c - db[i][0].pose.t_m2c).norm(), 1e-3 * std::max(1.0, da[i][0].pose.t_m2c.norm()));
  }
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(
    Export, ExportMatrix,
    ::testing::Values(ExportCase{"defaults"}, ExportCase{"rot_ch64", "yk6d11n", 64}, ExportCase{"depth_ch64", "yk6d11n", -1, 64},
                      ExportCase{"ray", "yk6d11n", -1, -1, /*ray=*/true}, ExportCase{"focal", "yk6d11n", -1, -1, false, /*focal=*/true},
                      ExportCase{"no_kpt", "yk6d11n", -1, -1, false, false, /*kpt=*/false}, ExportCase{"yk6d11s", "yk6d11s"},
                      ExportCase{"rect", "yk6d11n", -1, -1, false, false, true, /*rect=*/true},
                      ExportCase{"demo_at_256", "yk6d11n", 64, -1, true, false, true, true, /*imgsz=*/256},
                      ExportCase{"all_n", "yk6d11n", 64, 64, true, true, true, true},
                      ExportCase{"all_s_no_kpt", "yk6d11s", 64, 64, true, true, false, true}),
    [](const auto& param_info) { return param_info.param.name; });

// fuse() folds every BatchNorm into its convolution and stacks the head branches' first convolutions into one
// per level: the same outputs as the unfolded network in eval mode, with and without the keypoint branch.
class FoldedNetwork : public ::testing::TestWithParam<int> {};
TEST_P(FoldedNetwork, EqualsUnfolded) {
  torch::manual_seed(5);
  Yk6dNet net(loadModelSpec("yk6d11n", /*nc=*/3, "", /*keypoints=*/GetParam()).take());
  {
    torch::NoGradGuard ng;
    for (auto& b : net->named_buffers()) {
      if (b.key().find("running_mean") != std::string::npos) b.value().copy_(torch::randn_like(b.value()) * 0.2);
      if (b.key().find("running_var") != std::string::npos) b.value().copy_(torch::rand_like(b.value()) + 0.5);
    }
  }
  net->eval();
  torch::NoGradGuard ng;
  const torch::Tensor x = torch::rand({1, 3, 96, 96});
  const HeadOutput plain = net->forward(x);
  net->fuse();
  const HeadOutput fused = net->forward(x);
  const std::vector<std::pair<torch::Tensor, torch::Tensor>> pairs{
      {plain.box, fused.box}, {plain.cls, fused.cls}, {plain.rot, fused.rot}, {plain.depth, fused.depth}, {plain.kp, fused.kp}};
  for (const auto& [p, f] : pairs) {
    ASSERT_EQ(p.defined(), f.defined());
    if (!p.defined()) continue;
    ASSERT_EQ(p.sizes(), f.sizes());
    EXPECT_LT((p - f).abs().max().item<double>(), 1e-5 * std::max(1.0, p.abs().max().item<double>()));
  }
  EXPECT_EQ(fused.kp.defined(), GetParam() == 1);
  // Not the same object: the folding really replaced the BatchNorm path.
  EXPECT_GT((plain.box - fused.box).abs().max().item<double>(), 0.0);
}
INSTANTIATE_TEST_SUITE_P(Network, FoldedNetwork, ::testing::Values(1, 0), [](const auto& param_info) { return param_info.param ? "WithKeypoints" : "WithoutKeypoints"; });

// Inference on the CPU runs channels-last (LoadedNet::setMemoryFormat): the same outputs as the contiguous layout,
// from weights that really are laid out NHWC.
TEST(Network, ChannelsLastInferenceEqualsContiguous) {
  torch::manual_seed(6);
  LoadedNet ln;
  ln.net = Yk6dNet(loadModelSpec("yk6d11n", /*nc=*/2).take());
  ln.setMemoryFormat(torch::MemoryFormat::Contiguous);
  torch::InferenceMode im;
  const torch::Tensor x = torch::rand({2, 3, 128, 96});
  const HeadOutput contiguous = ln.forward(x);
  ln.setMemoryFormat(torch::MemoryFormat::ChannelsLast);
  int nhwc = 0;
  for (const auto& p : ln.net->parameters())
    if (p.dim() == 4 && p.size(2) > 1) nhwc += p.is_contiguous(torch::MemoryFormat::ChannelsLast) && !p.is_contiguous() ? 1 : 0;
  EXPECT_GT(nhwc, 10);
  const HeadOutput last = ln.forward(x);
  const std::vector<std::pair<torch::Tensor, torch::Tensor>> pairs{
      {contiguous.box, last.box}, {contiguous.cls, last.cls}, {contiguous.rot, last.rot}, {contiguous.depth, last.depth}, {contiguous.kp, last.kp}};
  for (const auto& [c, l] : pairs) {
    ASSERT_EQ(c.sizes(), l.sizes());
    EXPECT_LT((c - l).abs().max().item<double>(), 1e-5 * std::max(1.0, c.abs().max().item<double>()));
  }
}

// Training runs channels-last on the CPU too (memory_format auto): one step's loss, gradients and BatchNorm
// statistics equal the contiguous layout's, and the gradients come out NHWC, so AdamW's moments keep the layout.
TEST(Network, ChannelsLastTrainingStepEqualsContiguous) {
  const ModelSpec spec = loadModelSpec("yk6d11n", /*nc=*/2).take();
  torch::manual_seed(7);
  Yk6dNet contiguous(spec), last(spec);
  {
    torch::NoGradGuard ng;
    auto src = contiguous->parameters(), dst = last->parameters();
    for (size_t i = 0; i < src.size(); ++i) dst[i].copy_(src[i]);
  }
  last->setMemoryFormat(torch::MemoryFormat::ChannelsLast);
  EXPECT_EQ(last->memoryFormat(), torch::MemoryFormat::ChannelsLast);
  const torch::Tensor x = torch::rand({2, 3, 128, 96});
  std::vector<double> losses;
  for (Yk6dNet* net : {&contiguous, &last}) {
    (*net)->train();
    const HeadOutput out = (*net)->forward(x);  // a contiguous input: forward lays it out as the weights
    torch::manual_seed(8);                       // the same random weighting of every output, for both
    torch::Tensor loss = torch::zeros({});
    for (const torch::Tensor& t : {out.box, out.cls, out.rot, out.depth, out.kp}) loss = loss + (t * torch::randn(t.sizes())).sum();
    loss.backward();
    losses.push_back(loss.item<double>());
  }
  // Tolerances: a sum over random weights of every output, through training-mode BatchNorm, cancels a lot.
  EXPECT_NEAR(losses[1], losses[0], 1e-4 * std::max(1.0, std::abs(losses[0])));
  const auto pc = contiguous->named_parameters(), pl = last->named_parameters();
  int nhwc_grads = 0;
  for (size_t i = 0; i < pc.size(); ++i) {
    const torch::Tensor gc = pc[i].value().grad(), gl = pl[i].value().grad();
    ASSERT_TRUE(gc.defined() && gl.defined()) << pc[i].key();
    EXPECT_LT((gc - gl).abs().max().item<double>(), 1e-3 * std::max(1.0, gc.abs().max().item<double>())) << pc[i].key();
    if (gl.dim() == 4 && gl.size(2) > 1) nhwc_grads += gl.is_contiguous(torch::MemoryFormat::ChannelsLast) && !gl.is_contiguous() ? 1 : 0;
  }
  EXPECT_GT(nhwc_grads, 10);
  const auto bc = contiguous->buffers(), bl = last->buffers();
  for (size_t i = 0; i < bc.size(); ++i)
    if (bc[i].is_floating_point()) {
      EXPECT_LT((bc[i] - bl[i]).abs().max().item<double>(), 1e-5 * std::max(1.0, bc[i].abs().max().item<double>()));
    }
}

TEST(Network, BadConfigsAreErrors) {
  const fs::path dir = tempDir("cfg");
  EXPECT_FALSE(loadModelSpec((dir / "none.yaml").string()).ok());
  std::ofstream(dir / "bad.yaml") << "nc: 1\nbackbone: [[-1, 1, Conv, [16, 3, 2]]]\nhead: [[-1, 1, Frobnicate, [1]]]\n";
  auto spec = loadModelSpec((dir / "bad.yaml").string());
  ASSERT_TRUE(spec.ok()) << spec.error();
  try {
    Yk6dNet net(spec.value());
    FAIL() << "an unknown module must throw";
  } catch (const Failure& f) {
    EXPECT_NE(std::string(f.what()).find("Frobnicate"), std::string::npos);
  }
  auto noscale = loadModelSpec("yk6d11", 1, "q");
  ASSERT_FALSE(noscale.ok());
  EXPECT_NE(noscale.error().find("scale 'q'"), std::string::npos);
}

// ------------------------------------------------------------------------------------------------ training

namespace {

// A small, fast training config: 128 px images of woodToy near the camera, no distractors.
TrainConfig smallConfig(const fs::path& project, std::vector<std::string> extra) {
  std::vector<std::string> o = {"imgsz=128", "batch=4", "val_images=4", "threads=1", "workers=1", "project=" + project.string(),
                                "warmup_epochs=0", "gen.width=160", "gen.height=120", "gen.fx=143.1", "gen.fy=143.4", "gen.cx=80.1",
                                "gen.cy=60.0", "gen.d_min=0.3", "gen.d_max=0.5", "gen.distractors_per_image=0", "gen.renderers=1",
                                "calib_images=8"};
  o.insert(o.end(), extra.begin(), extra.end());
  return loadTrainConfig("", o).take();
}

}  // namespace

// Resumes a stopped run's last.pt with a killed run's temporaries (NAME.tmp.PID.TID, left between an atomic
// write's open and its rename) planted in it: first while another trainer holds the run's lock (refused, naming
// the lock, folder untouched), then for real (temporaries removed, lock released when training ends).
namespace {

TrainResult resumeCleaningUp(const std::string& run_dir) {
  const std::string last = (fs::path(run_dir) / "weights" / "last.pt").string();
  const fs::path stale_pt = fs::path(run_dir) / "weights" / "last.pt.tmp.4242.4243";
  const fs::path stale_csv = fs::path(run_dir) / "results.csv.tmp.4242.4244";
  std::ofstream(stale_pt) << "half";
  std::ofstream(stale_csv) << "half";
  const fs::path lock_path = fs::path(run_dir) / ".yk6d_train.lock";
  {
    const auto held = FileLock::acquire(lock_path, FileLock::Mode::kExclusive, "another yk6d train");
    EXPECT_TRUE(held.ok()) << held.error();
    const auto refused = resumeTraining(last, {"time=0"});
    EXPECT_FALSE(refused.ok());
    if (!refused.ok()) {
      EXPECT_NE(refused.error().find(lock_path.string()), std::string::npos) << refused.error();
    }
    EXPECT_TRUE(fs::exists(stale_pt)) << "a refused run must not touch the folder";
  }
  TrainResult resumed = resumeTraining(last, {"time=0"}).take();
  EXPECT_FALSE(fs::exists(stale_pt));
  EXPECT_FALSE(fs::exists(stale_csv));
  EXPECT_FALSE(fs::exists(lock_path)) << "released (and removed) when training ends";
  return resumed;
}

}  // namespace

TEST(Train, ResumeReproducesTheUninterruptedRun) {
  const fs::path dir = tempDir("resume");
  const auto full = train(smallConfig(dir, {"epochs=3", "epoch_images=8", "name=full"})).take();
  ASSERT_EQ(full.epoch_losses.size(), 3u);
  const auto part = train(smallConfig(dir, {"epochs=3", "epoch_images=8", "name=part", "time=0.0001"})).take();
  ASSERT_EQ(part.epoch_losses.size(), 1u);  // stopped by the time limit after epoch 1, checkpoint kept
  EXPECT_DOUBLE_EQ(part.epoch_losses[0], full.epoch_losses[0]);
  const TrainResult resumed = resumeCleaningUp(part.run_dir);
  ASSERT_EQ(resumed.epoch_losses.size(), 2u);
  EXPECT_NEAR(resumed.epoch_losses[0], full.epoch_losses[1], 1e-6 * std::abs(full.epoch_losses[1]));
  EXPECT_NEAR(resumed.epoch_losses[1], full.epoch_losses[2], 1e-6 * std::abs(full.epoch_losses[2]));
  EXPECT_EQ(resumed.run_dir, part.run_dir);
  for (const char* f : {"args.yaml", "results.csv", "results.png", "weights/last.pt", "weights/best.pt", "val_pred.jpg"})
    EXPECT_TRUE(fs::exists(fs::path(full.run_dir) / f)) << f;
}

// memory_format only changes the layout: a channels-last run (its weights really NHWC) has the contiguous run's
// loss at its first step, and its checkpoints hold contiguous weights, as the contiguous run's do. Later steps
// drift apart by more than float rounding (the assigner's top-k over near-equal scores of a fresh network flips
// on it), so they are only checked to stay close. Also: first_loss and the timed steps are the call's, not an
// epoch's (a one-epoch run has the same first loss; every step but the first is timed). Resuming with the other
// layout goes on from the saved optimiser state.
TEST(Train, ChannelsLastRunMatchesTheContiguousOne) {
  const fs::path dir = tempDir("memfmt");
  const auto c = train(smallConfig(dir, {"epochs=2", "epoch_images=8", "name=contiguous", "memory_format=contiguous", "calib_images=0"})).take();
  const auto l = train(smallConfig(dir, {"epochs=2", "epoch_images=8", "name=last", "memory_format=channels-last", "calib_images=0"})).take();
  ASSERT_EQ(c.epoch_losses.size(), 2u);
  ASSERT_EQ(l.epoch_losses.size(), 2u);
  EXPECT_EQ(c.memory_format, "contiguous");
  EXPECT_EQ(l.memory_format, "channels-last");
  EXPECT_NEAR(l.first_loss, c.first_loss, 1e-4 * std::abs(c.first_loss));
  const auto one = train(smallConfig(dir, {"epochs=1", "epoch_images=8", "name=one", "memory_format=contiguous", "calib_images=0"})).take();
  EXPECT_EQ(one.first_loss, c.first_loss);
  EXPECT_EQ(c.times.steps, 3);  // 2 epochs x 2 steps, less the first (it waits for the loaders)
  EXPECT_EQ(c.times.images, 12);
  for (size_t e = 0; e < 2; ++e) EXPECT_NEAR(l.epoch_losses[e], c.epoch_losses[e], 0.05 * std::abs(c.epoch_losses[e])) << "epoch " << e + 1;
  torch::serialize::InputArchive ac, al;
  ac.load_from((fs::path(c.run_dir) / "weights" / "last.pt").string());
  al.load_from((fs::path(l.run_dir) / "weights" / "last.pt").string());
  Yk6dNet probe(loadModelSpec("yk6d11n", /*nc=*/1).take());
  int convs = 0;
  for (const auto& p : probe->named_parameters()) {
    torch::Tensor wc, wl;
    ASSERT_TRUE(ac.try_read("model/" + p.key(), wc) && al.try_read("model/" + p.key(), wl)) << p.key();
    EXPECT_TRUE(wl.is_contiguous()) << p.key();
    EXPECT_LT((wc - wl).abs().max().item<double>(), 0.05 * std::max(1.0, wc.abs().max().item<double>())) << p.key();
    convs += wc.dim() == 4;
  }
  EXPECT_GT(convs, 50);
  const TrainResult resumed = resumeTraining((fs::path(c.run_dir) / "weights" / "last.pt").string(), {"epochs=3", "memory_format=channels-last"}).take();
  EXPECT_EQ(resumed.memory_format, "channels-last");
  ASSERT_EQ(resumed.epoch_losses.size(), 1u);
  EXPECT_TRUE(std::isfinite(resumed.epoch_losses[0]));
}

TEST(Train, OverfitsAFixedSet) {
  const fs::path dir = tempDir("overfit");
  const auto r = train(smallConfig(dir, {"epochs=25", "epoch_images=48", "train_images=4", "val_set=train", "ema=false", "lr0=0.002",
                                         "gen.hsv_h=0", "gen.hsv_s=0", "gen.hsv_v=0", "gen.noise_std=0", "gen.blur_prob=0", "name=fit",
                                         "calib_images=0"}))
                     .take();
  ASSERT_EQ(r.epoch_losses.size(), 25u);
  EXPECT_LT(r.epoch_losses.back(), r.epoch_losses.front() / 10.0) << r.epoch_losses.front() << " -> " << r.epoch_losses.back();
  EXPECT_GE(r.add_s_01d, 0.75);          // 3 of the 4 poses within 0.1 d
  EXPECT_LT(r.rot_err_med_deg, 10.0);
  // best.pt records the calibrated score of its epoch's validation (results.csv's conf99 of that row).
  const CheckpointMeta best = readCheckpointMeta((fs::path(r.run_dir) / "weights" / "best.pt").string()).take();
  ASSERT_GT(best.score_threshold, 0.0);
  EXPECT_LE(best.score_threshold, 1.0);
  std::ifstream csv(fs::path(r.run_dir) / "results.csv");
  std::string line;
  std::getline(csv, line);
  ASSERT_NE(line.find("metrics/conf99"), std::string::npos) << line;
  const auto col = std::count(line.begin(), line.begin() + static_cast<std::ptrdiff_t>(line.find("metrics/conf99")), ',');
  bool found = false;
  while (std::getline(csv, line)) {
    std::stringstream ss(line);
    std::string cell;
    for (int c = 0; c <= col; ++c) std::getline(ss, cell, ',');
    found = found || std::abs(std::stod(cell) - best.score_threshold) < 1e-5;
  }
  EXPECT_TRUE(found) << "best.pt's score_threshold " << best.score_threshold << " is no epoch's conf99";
  EXPECT_EQ(best.score_calibration, "validation (4 training images)");
}

// On the stream, best.pt's threshold is recalibrated at the end on held-out images with one target each. The
// documented images (the stream's config without augmentation, one target, seed + 8888), written as a BOP split
// and run through the eval path (predictBop, then evaluate's calibration), give the same threshold.
TEST(Train, RecalibratesBestOnHeldOutImagesWithOneTargetEach) {
  const fs::path dir = tempDir("calib");
  const TrainConfig cfg = smallConfig(dir, {"epochs=4", "epoch_images=32", "name=calib", "calib_images=12", "gen.targets_per_image=2", "seed=3"});
  const auto r = train(cfg).take();
  const std::string best_pt = (fs::path(r.run_dir) / "weights" / "best.pt").string();
  const CheckpointMeta meta = readCheckpointMeta(best_pt).take();

  generator::GeneratorConfig gc = generator::loadConfig(cfg.generate, cfg.gen_overrides).take();
  gc.hsv_h = gc.hsv_s = gc.hsv_v = 0;
  gc.blur_prob = gc.noise_std = gc.inplane_rotation = gc.zoom = 0;
  gc.targets_per_image = 1;
  gc.negatives = 0;
  gc.jpeg_quality = 0;  // PNG: the network sees the same pixels as in memory
  auto g = generator::Generator::create(gc, static_cast<std::uint64_t>(cfg.seed) + 8888).take();
  const fs::path ds = dir / "calib_bop";
  auto w = g.createWriter(ds.string()).take();
  std::vector<std::int64_t> idx;
  for (int i = 0; i < 12; ++i) idx.push_back(i);
  for (const auto& s : g.generate(idx).take()) {
    ASSERT_EQ(s.instances.size(), 1u);
    ASSERT_TRUE(w.write(s).ok());
  }
  ASSERT_TRUE(w.closeScene(0, 12).ok());
  LoadedNet net = loadNet(best_pt).take();
  InferOptions io;
  io.decode.conf = 0;
  io.decode.iou = cfg.iou;
  io.decode.max_det = cfg.max_det;
  const auto ests = predictBop(net, ds.string(), gc.split, io).take();
  EvalOptions eo;
  eo.split = gc.split;
  eo.visib_min = cfg.visib_min;
  eo.calib_visib = cfg.calib_visib;
  eo.fp_conf = 0;
  const EvalReport ref = evaluate(ds.string(), ests, eo).take();
  ASSERT_TRUE(ref.calibration.has_value());
  ASSERT_GT(ref.calibration->true_detections, 0) << "the 4-epoch model detects nothing: the test needs a longer run";
  EXPECT_EQ(meta.score_calibration, "calibration (12 held-out stream images with one target each, seed 8891)");
  EXPECT_NEAR(meta.score_threshold, ref.calibration->threshold, 1e-6);
  // The finished run resumed with another calib_images: only the recalibration runs, on that many images.
  const auto again = resumeTraining((fs::path(r.run_dir) / "weights" / "last.pt").string(), {"calib_images=6"}).take();
  EXPECT_TRUE(again.epoch_losses.empty());
  EXPECT_EQ(again.epochs_done, r.epochs_done);      // what the CLI reports: the run's, not this call's 0
  EXPECT_DOUBLE_EQ(again.best_fitness, r.best_fitness);
  EXPECT_EQ(readCheckpointMeta(best_pt).take().score_calibration, "calibration (6 held-out stream images with one target each, seed 8891)");
}

// The checkpoint records the letterbox it was trained on, and predict uses it unless told otherwise: the default
// equals the explicit choice, and the other one (128 x 96 against 128 x 128 for these 160 x 120 images) differs.
TEST(Train, CheckpointRecordsItsLetterboxAndPredictFollowsIt) {
  const fs::path dir = tempDir("rect");
  cv::Mat bgr(120, 160, CV_8UC3);
  cv::theRNG().state = 3;
  cv::randu(bgr, cv::Scalar::all(0), cv::Scalar::all(256));
  const auto cam = geometry::PinholeCamera::fromIntrinsics(143.1, 143.4, 80.1, 60.0, 160, 120);
  for (const bool rect : {true, false}) {
    SCOPED_TRACE(rect ? "rect" : "square");
    const std::string name = rect ? "rect" : "square";
    const auto r = train(smallConfig(dir, {"epochs=1", "epoch_images=4", "val_images=0", "calib_images=0", "name=" + name,
                                           std::string("rect=") + (rect ? "true" : "false")})).take();
    const std::string last = (fs::path(r.run_dir) / "weights" / "last.pt").string();
    EXPECT_EQ(readCheckpointMeta(last).take().rect, rect);
    LoadedNet net = loadNet(last).take();
    InferOptions io;
    io.decode.conf = 0;  // every candidate up to max_det
    const auto dflt = predictImage(net, bgr, cam, io).take();
    io.rect = rect;
    const auto same = predictImage(net, bgr, cam, io).take();
    io.rect = !rect;
    const auto other = predictImage(net, bgr, cam, io).take();
    ASSERT_FALSE(dflt.empty());
    ASSERT_EQ(dflt.size(), same.size());
    for (size_t i = 0; i < dflt.size(); ++i) EXPECT_EQ(dflt[i].score, same[i].score);
    ASSERT_FALSE(other.empty());
    EXPECT_NE(other[0].score, dflt[0].score);
  }
  // A run's args from before the key trained square, so a --resume of one goes on square; new args carry it.
  EXPECT_FALSE(trainConfigFromArgs("epochs: 1\n", "old args.yaml", {}).take().rect);
  EXPECT_TRUE(trainConfigFromArgs("epochs: 1\nrect: true\n", "args.yaml", {}).take().rect);
  EXPECT_TRUE(loadTrainConfig("", {}).take().rect);  // a new run: rect
}

// A BOP split of mixed image sizes, run rect: each image's best estimate is the one it gets alone (batch 1),
// whatever its neighbours' sizes in a batch of 8 (batchLetterboxes would pad a mixed batch to its largest member).
TEST(Train, RectPredictionOfAMixedSizeSplitDoesNotDependOnTheBatch) {
  const fs::path dir = tempDir("mixed");
  const TrainConfig cfg = smallConfig(dir, {"epochs=1", "epoch_images=4", "val_images=0", "calib_images=0", "name=m", "rect=true"});
  const auto r = train(cfg).take();
  generator::GeneratorConfig gc = generator::loadConfig(cfg.generate, cfg.gen_overrides).take();
  gc.jpeg_quality = 0;
  auto g = generator::Generator::create(gc, 5).take();
  const fs::path ds = dir / "mixed_bop";
  auto w = g.createWriter(ds.string()).take();
  for (const auto& s : g.generate({0, 1, 2, 3, 4}).take()) ASSERT_TRUE(w.write(s).ok());
  ASSERT_TRUE(w.closeScene(0, 5).ok());
  int resized = 0;
  for (const auto& e : fs::directory_iterator(ds / gc.split / "000000" / "rgb")) {
    const std::string stem = e.path().stem().string();
    if (stem != "000003" && stem != "000004") continue;  // groups of one size: {0, 1, 2} and {3, 4}
    cv::Mat img = cv::imread(e.path().string(), cv::IMREAD_COLOR), wide;
    cv::resize(img, wide, {img.cols + 40, img.rows - 20});  // 200 x 100: 128 x 64 rect at 128, not 128 x 96
    ASSERT_TRUE(cv::imwrite(e.path().string(), wide));
    ++resized;
  }
  ASSERT_EQ(resized, 2);
  LoadedNet net = loadNet((fs::path(r.run_dir) / "weights" / "last.pt").string()).take();
  InferOptions io;
  io.decode.conf = 0;  // every candidate up to max_det
  io.batch = 8;
  const auto batched = predictBop(net, ds.string(), gc.split, io).take();
  io.batch = 1;
  const auto alone = predictBop(net, ds.string(), gc.split, io).take();
  // Estimates come per image, best first: compare each image's first (a batch of 3 may round differently from
  // a batch of 1, hence the tolerances; a 128 x 96 input for a 128 x 64 image moves them far more).
  std::map<int, const PoseEstimate*> best_batched, best_alone;
  for (const auto& e : batched) best_batched.emplace(e.im_id, &e);
  for (const auto& e : alone) best_alone.emplace(e.im_id, &e);
  ASSERT_EQ(best_batched.size(), 5u);
  for (const auto& [im_id, b] : best_batched) {
    const PoseEstimate& a = *best_alone.at(im_id);
    EXPECT_NEAR(b->score, a.score, 1e-5) << "image " << im_id;
    EXPECT_LT((b->pose.t_m2c - a.pose.t_m2c).norm(), 1e-4) << "image " << im_id;
  }
}

TEST(Train, NonFiniteLossStopsWithACheckpoint) {
  const fs::path dir = tempDir("nan");
  TrainHooks hooks;
  hooks.nan_loss_at = 3;
  auto r = train(smallConfig(dir, {"epochs=2", "epoch_images=8", "name=nan"}), hooks);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().find("non-finite loss at iteration 3"), std::string::npos) << r.error();
  const fs::path last = dir / "nan" / "weights" / "last.pt";
  ASSERT_TRUE(fs::exists(last));
  EXPECT_NE(r.error().find(last.string()), std::string::npos);
  auto meta = readCheckpointMeta(last.string());
  ASSERT_TRUE(meta.ok()) << meta.error();
  EXPECT_EQ(meta.value().iteration, 3);  // the weights before the bad step
  auto net = loadNet(last.string());
  ASSERT_TRUE(net.ok()) << net.error();
  for (const auto& p : net.value().net->parameters()) ASSERT_TRUE(p.isfinite().all().item<bool>());
}

TEST(Train, CheckpointsRecordThePoseCoding) {
  const fs::path dir = tempDir("coding");
  const auto r = train(smallConfig(dir, {"epochs=1", "epoch_images=4", "rot_frame=ray", "depth_norm=focal", "name=c"})).take();
  for (const char* f : {"weights/last.pt", "weights/best.pt", "weights/init.pt"}) {
    const CheckpointMeta meta = readCheckpointMeta((fs::path(r.run_dir) / f).string()).take();
    EXPECT_EQ(meta.coding.rot_frame, RotFrame::Ray) << f;
    EXPECT_EQ(meta.coding.depth_norm, DepthNorm::Focal) << f;
    // f_ref 0: the stream's focal length at imgsz, by hand: 160 x 120 letterboxed to 128 scales by 0.8.
    EXPECT_NEAR(meta.coding.f_ref, std::sqrt(143.1 * 143.4) * 0.8, 1e-9) << f;
    EXPECT_NEAR(meta.coding.depth.d_min, 0.3, 1e-12);
  }
  // The paper's coding is the default.
  const auto p = train(smallConfig(dir, {"epochs=1", "epoch_images=4", "name=p"})).take();
  const CheckpointMeta mp = readCheckpointMeta((fs::path(p.run_dir) / "weights/last.pt").string()).take();
  EXPECT_EQ(mp.coding.rot_frame, RotFrame::Camera);
  EXPECT_EQ(mp.coding.depth_norm, DepthNorm::None);
  EXPECT_FALSE(loadTrainConfig("", {"rot_frame=allocentric"}).ok());
  EXPECT_FALSE(loadTrainConfig("", {"depth_norm=yes"}).ok());
}

TEST(Train, CheckpointsFromANewerYk6dAreRefused) {
  const fs::path dir = tempDir("format");
  const auto r = train(smallConfig(dir, {"epochs=1", "epoch_images=4", "name=f"})).take();
  const std::string last = (fs::path(r.run_dir) / "weights" / "last.pt").string();
  const CheckpointMeta meta = readCheckpointMeta(last).take();
  EXPECT_EQ(meta.format, kCheckpointFormat);
  EXPECT_FALSE(meta.yk6d_version.empty());
  // The same metadata from a later yk6d whose layout this one cannot read, in a real archive.
  std::string text = checkpointMetaYaml(meta);
  const std::string ours = "format: " + std::to_string(kCheckpointFormat);
  ASSERT_NE(text.find(ours), std::string::npos) << text.substr(0, 200);
  text.replace(text.find(ours), ours.size(), "format: " + std::to_string(kCheckpointFormat + 1));
  text.replace(text.find("yk6d_version: " + meta.yk6d_version), 14 + meta.yk6d_version.size(), "yk6d_version: 9.9.9");
  const std::string future = (dir / "future.pt").string();
  {
    torch::serialize::OutputArchive ar;
    ar.write("yk6d_meta", c10::IValue(text));
    ar.save_to(future);
  }
  for (const auto& err : {readCheckpointMeta(future).ok() ? std::string() : readCheckpointMeta(future).error(),
                          loadNet(future).ok() ? std::string() : loadNet(future).error()}) {
    EXPECT_NE(err.find(future + ": written by yk6d 9.9.9 in checkpoint format " + std::to_string(kCheckpointFormat + 1)), std::string::npos) << err;
    EXPECT_NE(err.find("reads format " + std::to_string(kCheckpointFormat)), std::string::npos) << err;
  }
  // Checkpoints from before the field read as format 1.
  std::string old_text = checkpointMetaYaml(meta);
  old_text.erase(old_text.find(ours), ours.size() + 1);
  EXPECT_EQ(parseCheckpointMeta(old_text, "old.pt").take().format, 1);
}

namespace {
// The bundled model YAML (configs/models/yk6d11.yaml) as text.
std::string bundledModelYaml() {
  std::ifstream in(std::string(YK6D_ASSETS_DIR) + "/../configs/models/yk6d11.yaml");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
}  // namespace

TEST(Network, ModelYamlOutOfBoundsIsAnError) {
  const std::string yaml = bundledModelYaml();
  ASSERT_TRUE(parseModelSpec(yaml, "yk6d11", "n").ok());
  auto replaced = [&](const std::string& from, const std::string& to) {
    std::string t = yaml;
    const size_t at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return at == std::string::npos ? t : t.replace(at, from.size(), to);
  };
  const std::string n_scale = yaml.substr(yaml.find("  n: "), yaml.find('\n', yaml.find("  n: ")) - yaml.find("  n: "));
  for (const auto& [text, what] : std::vector<std::pair<std::string, std::string>>{
           {replaced(n_scale, "  n: [0.50, 0.25, 1.0e12]"), "max_channels must be in 8..4096"},
           {replaced(n_scale, "  n: [-1, 0.25, 1024]"), "multiples must be in (0, 4]"},
           {replaced(n_scale, "  n: [0.5, .nan, 1024]"), "multiples must be in (0, 4]"},
           {"nc: 100000\n" + yaml, "nc must be in 1..1000"}}) {
    auto r = parseModelSpec(text, "yk6d11", "n");
    ASSERT_FALSE(r.ok()) << what;
    EXPECT_NE(r.error().find(what), std::string::npos) << r.error();
  }
  // Layer arguments are checked before anything is allocated: one line naming the layer.
  auto spec = parseModelSpec(yaml, "yk6d11", "n").take();
  spec.yaml_text = replaced("[-1, 1, Conv, [64, 3, 2]]", "[-1, 1, Conv, [64, 3000000, 2]]");
  try {
    Yk6dNet net(spec);
    ADD_FAILURE() << "a 3000000-wide kernel was built";
  } catch (const Failure& e) {
    EXPECT_NE(std::string(e.what()).find("layer 0: kernel must be in 1..15"), std::string::npos) << e.what();
  }
}

// rot_ch widens only the rotation branch: its three convolutions per level (3x3 + BN, 3x3 + BN, 1x1 + bias),
// counted by hand for scale n's levels of 64, 128 and 256 channels.
TEST(Network, RotationBranchWidthFromTheModelYaml) {
  const std::string yaml = bundledModelYaml();
  const size_t at = yaml.find("rot_ch: 0");
  ASSERT_NE(at, std::string::npos);
  auto with = [&](int c) { return std::string(yaml).replace(at, 9, "rot_ch: " + std::to_string(c)); };
  const ModelSpec auto_spec = parseModelSpec(yaml, "yk6d11", "n", 1).take();
  const ModelSpec wide_spec = parseModelSpec(with(64), "yk6d11", "n", 1).take();
  EXPECT_EQ(auto_spec.rot_ch, 0);
  EXPECT_EQ(wide_spec.rot_ch, 64);
  auto branch = [](std::int64_t x, std::int64_t c) { return x * c * 9 + 2 * c + c * c * 9 + 2 * c + c * 9 + 9; };
  std::int64_t expected = 0;
  for (std::int64_t x : {64, 128, 256}) expected += branch(x, 64) - branch(x, 16);  // auto: max(64 / 4, 9) = 16
  Yk6dNet narrow(auto_spec), wide(wide_spec);
  EXPECT_EQ(summarize(wide, 64).parameters - summarize(narrow, 64).parameters, expected);
  EXPECT_EQ(wide->forward(torch::zeros({1, 3, 64, 64})).rot.size(2), 9);
  for (int bad : {-1, 1025}) {
    auto r = parseModelSpec(with(bad), "yk6d11", "n", 1);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_NE(r.error().find("rot_ch must be in 0..1024"), std::string::npos) << r.error();
  }
}

// The train key rot_ch rewrites the YAML text a checkpoint carries: a second path (editing the file by hand, above)
// gives the same network, the comments survive, and a YAML without a rot_ch line gets one.
TEST(Network, TrainKeyRotChRewritesTheCarriedYaml) {
  const std::string yaml = bundledModelYaml();
  const ModelSpec auto_spec = parseModelSpec(yaml, "yk6d11", "n", 1).take();
  const ModelSpec by_key = withRotationWidth(auto_spec, 64).take();
  std::string by_hand_yaml = yaml;
  by_hand_yaml.replace(yaml.find("rot_ch: 0"), 9, "rot_ch: 64");
  const ModelSpec by_hand = parseModelSpec(by_hand_yaml, "yk6d11", "n", 1).take();
  EXPECT_EQ(by_key.rot_ch, 64);
  EXPECT_NE(by_key.yaml_text.find("# [from, repeats, module, args]"), std::string::npos);
  EXPECT_EQ(parseModelSpec(by_key.yaml_text, "yk6d11", "n", 1).take().rot_ch, 64);
  Yk6dNet a(by_key), b(by_hand);
  EXPECT_EQ(summarize(a, 64).parameters, summarize(b, 64).parameters);
  std::string no_line = yaml;
  no_line.erase(yaml.find("rot_ch: 0"), yaml.find('\n', yaml.find("rot_ch: 0")) - yaml.find("rot_ch: 0") + 1);
  const ModelSpec no_line_spec = parseModelSpec(no_line, "yk6d11", "n", 1).take();
  EXPECT_EQ(withRotationWidth(no_line_spec, 32).take().rot_ch, 32);
  EXPECT_FALSE(withRotationWidth(auto_spec, 2000).ok());
  EXPECT_TRUE(loadTrainConfig("", {"rot_ch=64"}).ok());
  EXPECT_FALSE(loadTrainConfig("", {"rot_ch=-2"}).ok());
  EXPECT_FALSE(loadTrainConfig("", {"rot_ch=1025"}).ok());
}

// depth_ch widens only the depth branch (the same three convolutions per level, 1 output), by key and by hand.
TEST(Network, DepthBranchWidthByKeyAndByHand) {
  const std::string yaml = bundledModelYaml();
  const size_t at = yaml.find("depth_ch: 0");
  ASSERT_NE(at, std::string::npos);
  const ModelSpec auto_spec = parseModelSpec(yaml, "yk6d11", "n", 1).take();
  const ModelSpec by_hand = parseModelSpec(std::string(yaml).replace(at, 11, "depth_ch: 48"), "yk6d11", "n", 1).take();
  const ModelSpec by_key = withHeadWidth(auto_spec, "depth_ch", 48).take();
  EXPECT_EQ(auto_spec.depth_ch, 0);
  EXPECT_EQ(by_hand.depth_ch, 48);
  EXPECT_EQ(by_key.depth_ch, 48);
  EXPECT_EQ(by_key.rot_ch, auto_spec.rot_ch);
  auto branch = [](std::int64_t x, std::int64_t c) { return x * c * 9 + 2 * c + c * c * 9 + 2 * c + c * 1 + 1; };
  std::int64_t expected = 0;
  for (std::int64_t x : {64, 128, 256}) expected += branch(x, 48) - branch(x, 16);  // auto: max(64 / 4, 1) = 16
  Yk6dNet narrow(auto_spec), a(by_key), b(by_hand);
  EXPECT_EQ(summarize(a, 64).parameters - summarize(narrow, 64).parameters, expected);
  EXPECT_EQ(summarize(a, 64).parameters, summarize(b, 64).parameters);
  EXPECT_EQ(a->forward(torch::zeros({1, 3, 64, 64})).depth.size(2), 1);
  EXPECT_FALSE(withHeadWidth(auto_spec, "depth_ch", 2000).ok());
  EXPECT_FALSE(withHeadWidth(auto_spec, "box_ch", 8).ok());
  EXPECT_TRUE(loadTrainConfig("", {"depth_ch=64"}).ok());
  EXPECT_FALSE(loadTrainConfig("", {"depth_ch=-2"}).ok());
  EXPECT_TRUE(loadTrainConfig("", {"depth_loss=bce"}).ok());
  EXPECT_TRUE(loadTrainConfig("", {"cls_target=one"}).ok());
  EXPECT_TRUE(loadTrainConfig("", {"cls_loss=qfl"}).ok());
  auto bad_loss = loadTrainConfig("", {"cls_loss=focal"});
  ASSERT_FALSE(bad_loss.ok());
  EXPECT_NE(bad_loss.error().find("cls_loss must be bce or qfl"), std::string::npos) << bad_loss.error();
  auto bad_target = loadTrainConfig("", {"cls_target=1"});
  ASSERT_FALSE(bad_target.ok());
  EXPECT_NE(bad_target.error().find("cls_target must be iou or one"), std::string::npos) << bad_target.error();
  auto bad = loadTrainConfig("", {"depth_loss=l2"});
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().find("depth_loss must be smooth_l1 or bce"), std::string::npos) << bad.error();
}

// A run with rot_ch=32 saves a checkpoint that rebuilds the wider branch (from its carried YAML), not the default.
TEST(Train, RotChKeyReachesTheCheckpoint) {
  const fs::path dir = tempDir("rotch");
  const auto r = train(smallConfig(dir, {"epochs=1", "epoch_images=4", "name=w", "rot_ch=32"})).take();
  LoadedNet ln = loadNet((fs::path(r.run_dir) / "weights" / "best.pt").string()).take();
  Yk6dNet wide(withRotationWidth(loadModelSpec("yk6d11n", ln.meta.nc).take(), 32).take());
  Yk6dNet automatic(loadModelSpec("yk6d11n", ln.meta.nc).take());
  EXPECT_EQ(summarize(ln.net, 64).parameters, summarize(wide, 64).parameters);
  EXPECT_NE(summarize(ln.net, 64).parameters, summarize(automatic, 64).parameters);
}

TEST(Train, WeightsThatDoNotMatchTheConfigAreAnError) {
  const fs::path dir = tempDir("mismatch");
  const auto r = train(smallConfig(dir, {"epochs=1", "epoch_images=4", "name=m"})).take();
  const std::string best = (fs::path(r.run_dir) / "weights" / "best.pt").string();
  ASSERT_TRUE(loadNet(best).ok());
  auto bad = loadNet(best, "yk6d11s");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().find("do not match"), std::string::npos) << bad.error();
  EXPECT_NE(bad.error().find(best), std::string::npos);
  std::ofstream(dir / "junk.pt") << "not a checkpoint";
  auto junk = loadNet((dir / "junk.pt").string());
  ASSERT_FALSE(junk.ok());
  EXPECT_NE(junk.error().find("junk.pt"), std::string::npos);
  EXPECT_FALSE(loadTrainConfig("", {"imgsz=100"}).ok());
  EXPECT_FALSE(loadTrainConfig("", {"nonsense=1"}).ok());
  EXPECT_FALSE(loadTrainConfig("", {"optimizer=Lion"}).ok());
}

// ------------------------------------------------------------------------------------------------ data sources

TEST(Sources, MixingWeightsHoldAndTheOrderIsTheSeeds) {
  const std::vector<double> shares = normaliseWeights({0.5, 0.3, 0.2});
  EXPECT_NEAR(shares[0] + shares[1] + shares[2], 1.0, 1e-12);
  std::vector<int> a, b, c;
  std::array<int, 3> count{};
  for (int i = 0; i < 3000; ++i) {
    a.push_back(sourceOfDraw(shares, /*seed=*/3, i));
    b.push_back(sourceOfDraw(shares, /*seed=*/3, i));
    c.push_back(sourceOfDraw(shares, /*seed=*/4, i));
    ++count[static_cast<size_t>(a.back())];
  }
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  EXPECT_NEAR(count[0] / 3000.0, 0.5, 0.03);
  EXPECT_NEAR(count[1] / 3000.0, 0.3, 0.03);
  EXPECT_NEAR(count[2] / 3000.0, 0.2, 0.03);
  // Unweighted sources share what is left; none weighted: equal shares.
  const auto left = normaliseWeights({0.5, 0, 0});
  EXPECT_NEAR(left[1], 0.25, 1e-12);
  EXPECT_NEAR(left[2], 0.25, 1e-12);
  const auto equal = normaliseWeights({0, 0});
  EXPECT_NEAR(equal[0], 0.5, 1e-12);
  const auto over = normaliseWeights({2, 2, 0});
  EXPECT_NEAR(over[0], 0.5, 1e-12);
  EXPECT_EQ(over[2], 0.0);
}

// Held-out images (validation, calibration) are the stream's images without the training-only randomisation:
// with procedural backgrounds, procedural distractors, decoys and a distractor pack on, the same pixels as with them off (second path: the config
// without them), and without the augmentations (against the stream's own image, which has them).
TEST(Sources, HeldOutImagesAreTheStreamsWithoutAugmentationOrProceduralParts) {
  const std::vector<std::string> base = {"width=160", "height=120", "fx=143.1", "fy=143.4", "cx=80.1", "cy=60.0", "renderers=1"};
  auto with_args = base;
  with_args.insert(with_args.end(), {"background_procedural=0.5", "distractor_primitives=3", "decoys=2",
                                     "distractor_assets=" + std::string(YK6D_ASSETS_DIR)});
  const auto with = generator::loadConfig("", with_args).take(), without = generator::loadConfig("", base).take();
  auto held_with = generator::Generator::create(heldOutConfig(with), /*seed=*/7777).take();
  auto held_without = generator::Generator::create(heldOutConfig(without), /*seed=*/7777).take();
  auto stream = generator::Generator::create(without, /*seed=*/7777).take();
  const std::vector<std::int64_t> idx = {0, 1, 2, 3, 4, 5};
  const auto a = held_with.generate(idx).take(), b = held_without.generate(idx).take(), c = stream.generate(idx).take();
  for (size_t i = 0; i < idx.size(); ++i) {
    EXPECT_EQ(cv::norm(a[i].rgb, b[i].rgb, cv::NORM_INF), 0.0) << "image " << i;
    EXPECT_GT(cv::norm(b[i].rgb, c[i].rgb, cv::NORM_L1) / static_cast<double>(b[i].rgb.total()), 1.0) << "image " << i << ": augmented alike";
  }
  const auto h = heldOutConfig(with);
  EXPECT_EQ(h.distractor_primitives, 0);
  EXPECT_EQ(h.decoys, 0);
  EXPECT_TRUE(h.distractor_assets.empty());
  // A pack as the only clutter: held-out images have none, and their config is valid.
  auto only_pack = generator::loadConfig("", {"distractors=[]", "distractor_assets=" + std::string(YK6D_ASSETS_DIR)}).take();
  const auto h_pack = heldOutConfig(only_pack);
  EXPECT_EQ(h_pack.distractors_per_image, 0);
  EXPECT_TRUE(h_pack.validate().ok()) << h_pack.validate().error();
  EXPECT_EQ(h.background_procedural, 0.0);
  EXPECT_EQ(h.targets_per_image, with.targets_per_image);
  EXPECT_EQ(h.negatives, with.negatives);  // validation keeps the stream's negatives (calibration drops them)
}

// stream_reuse = 2: a block of 2 x kReusePool draws shows its kReusePool renders in order, then again shuffled;
// each draw is freshly augmented, labels follow a reused copy's zoom, and a resumed mix continues exactly.
TEST(Sources, StreamReuseTrainsEachRenderTwiceUnderFreshAugmentation) {
  auto gc = generator::loadConfig("", {"width=96", "height=72", "fx=90", "fy=90", "cx=48", "cy=36", "d_min=0.3", "d_max=0.5",
                                       "distractors_per_image=0", "renderers=1", "zoom=0.3"})
                .take();
  auto mixOf = [&](const generator::GeneratorConfig& augment, std::int64_t first) {
    MixPart part;
    part.stream = std::make_shared<generator::Generator>(generator::Generator::create(withoutPhotometric(gc), 5).take());
    part.name = "stream";
    MixOptions mo;
    mo.seed = 5;
    mo.reuse = 2;
    mo.augment = augment;
    return std::make_unique<SampleMix>(std::vector<MixPart>{part}, first, mo);
  };
  const int n = 2 * kReusePool;
  auto mix = mixOf(gc, 0);
  std::vector<generator::Sample> draws;
  for (int i = 0; i < n + 8; ++i) draws.push_back(mix->next());
  // Second path: the renders themselves, from a generator of the same config and seed.
  auto clean = generator::Generator::create(withoutPhotometric(gc), 5).take();
  std::vector<std::int64_t> idx(kReusePool);
  std::iota(idx.begin(), idx.end(), 0);
  const auto renders = clean.generate(idx).take();
  std::vector<int> uses(kReusePool, 0);
  bool shuffled = false;
  int rezoomed = 0;
  for (int i = 0; i < n; ++i) {
    const generator::Sample& d = draws[static_cast<size_t>(i)];
    ASSERT_GE(d.index, 0);
    ASSERT_LT(d.index, kReusePool);
    ++uses[static_cast<size_t>(d.index)];
    if (i < kReusePool) {
      EXPECT_EQ(d.index, i) << "the first pass is the renders in order";
    } else {
      shuffled = shuffled || d.index != i - kReusePool;
    }
    const generator::Sample& r = renders[static_cast<size_t>(d.index)];
    ASSERT_EQ(d.instances.size(), r.instances.size());
    EXPECT_GT(cv::norm(d.rgb, r.rgb, cv::NORM_L1), 0.0) << "draw " << i << " was not augmented";
    for (size_t k = 0; k < d.instances.size(); ++k) {
      // A pose is the render's whatever the zoom (it changes K), and the keypoints are its projection by K.
      EXPECT_LT((d.instances[k].pose.R_m2c - r.instances[k].pose.R_m2c).norm(), 1e-12);
      const auto kps = geometry::keypointsInCamera(geometry::modelKeypoints(clean.targets()[0].box), d.instances[k].pose);
      for (int q = 0; q < geometry::kNumKeypoints; ++q)
        EXPECT_LT((d.instances[k].keypoints[q].uv - d.camera.project(kps[q])).norm(), 1e-6) << "draw " << i << " keypoint " << q;
    }
    if (i < kReusePool) {
      EXPECT_LT((d.camera.K - r.camera.K).norm(), 1e-12) << "the first use keeps the render's own zoom";
    } else {
      rezoomed += (d.camera.K - r.camera.K).norm() > 1e-3;
    }
  }
  EXPECT_TRUE(shuffled);
  EXPECT_GT(rezoomed, kReusePool / 2) << "later uses draw a zoom of their own";
  for (int r = 0; r < kReusePool; ++r) EXPECT_EQ(uses[static_cast<size_t>(r)], 2) << "render " << r;
  EXPECT_EQ(draws[static_cast<size_t>(n)].index, kReusePool) << "the next block starts at the next render";
  // The two uses of a render differ (fresh draws), and the pooled render was not changed by either.
  const auto second = std::find_if(draws.begin() + kReusePool, draws.begin() + n, [](const generator::Sample& d) { return d.index == 3; });
  EXPECT_GT(cv::norm(second->rgb, draws[3].rgb, cv::NORM_L1), 0.0);
  // Without augmentation in the mix, every draw is its render, pixel for pixel.
  generator::GeneratorConfig none = withoutPhotometric(gc);
  none.zoom = 0;
  auto plain = mixOf(none, 0);
  for (int i = 0; i < n; ++i) {
    const generator::Sample d = plain->next();
    EXPECT_EQ(cv::norm(d.rgb, renders[static_cast<size_t>(d.index)].rgb, cv::NORM_INF), 0.0) << "draw " << i;
  }
  // Noise alone (std 2): every use, the second included, carries one layer of it, so the pooled render was not
  // changed by the first use's augmentation (two layers would give a std of 2.8).
  generator::GeneratorConfig noise = none;
  noise.noise_std = 2;
  auto noisy = mixOf(noise, 0);
  for (int i = 0; i < n; ++i) {
    const generator::Sample d = noisy->next();
    cv::Mat diff;
    cv::subtract(d.rgb, renders[static_cast<size_t>(d.index)].rgb, diff, cv::noArray(), CV_32F);
    cv::Scalar mean, stddev;
    cv::meanStdDev(diff.reshape(1), mean, stddev);
    EXPECT_NEAR(stddev[0], 2.0, 0.4) << "draw " << i;
  }
  // Resumed in the second pass and in the next block's first: the same draws.
  for (std::int64_t first : {std::int64_t{100}, std::int64_t{n + 2}}) {
    auto resumed = mixOf(gc, first);
    for (std::int64_t i = first; i < first + 4; ++i) {
      const generator::Sample d = resumed->next();
      EXPECT_EQ(d.index, draws[static_cast<size_t>(i)].index) << "draw " << i;
      EXPECT_EQ(cv::norm(d.rgb, draws[static_cast<size_t>(i)].rgb, cv::NORM_INF), 0.0) << "draw " << i;
    }
  }
  // Its keys: a fixed set or data-parallel ranks do not combine with it.
  EXPECT_FALSE(loadTrainConfig("", {"stream_reuse=0"}).ok());
  auto both = loadTrainConfig("", {"stream_reuse=2", "train_images=8"});
  ASSERT_FALSE(both.ok());
  EXPECT_NE(both.error().find("stream_reuse"), std::string::npos) << both.error();
  MixPart part;
  part.stream = std::make_shared<generator::Generator>(generator::Generator::create(withoutPhotometric(gc), 5).take());
  MixOptions ranks;
  ranks.reuse = 2;
  ranks.share = RankShare{0, 2, 4};
  EXPECT_THROW(SampleMix({part}, 0, ranks), Failure);
}

TEST(Sources, DataListParsesBothForms) {
  auto cli = parseDataSources("bop:/d/lm/train_pbr@0.5,bop:/d/lm/test@0.3,stream@0.2").take();
  ASSERT_EQ(cli.size(), 3u);
  EXPECT_EQ(cli[0].kind, "bop");
  EXPECT_EQ(cli[0].path, "/d/lm/train_pbr");
  EXPECT_DOUBLE_EQ(cli[1].weight, 0.3);
  EXPECT_EQ(cli[2].kind, "stream");
  const fs::path dir = tempDir("datalist");
  std::ofstream(dir / "d.yaml") << "data:\n  - {source: bop:/x/test, weight: 2, objects: [5, 6], images: /x/list.txt}\n  - stream\n";
  const auto cfg = loadTrainConfig((dir / "d.yaml").string(), {}).take();
  ASSERT_EQ(cfg.data.size(), 2u);
  EXPECT_EQ(cfg.data[0].objects, (std::vector<int>{5, 6}));
  EXPECT_EQ(cfg.data[0].images, "/x/list.txt");
  EXPECT_DOUBLE_EQ(cfg.data[0].weight, 2.0);
  // args.yaml reads back to the same config.
  const auto again = trainConfigFromArgs(cfg.yaml(), "args.yaml", {}).take();
  EXPECT_EQ(again.yaml(), cfg.yaml());
  for (const char* bad : {"data=bop:", "data=stream@-1", "data=ftp:/x", "data=stream,stream", "bg_replace=2", "d_min=1", "objects=a"})
    EXPECT_FALSE(loadTrainConfig("", {bad}).ok()) << bad;
}

namespace {

// A BOP set of `count` images written by the generator (the small config's camera and objects).
std::string writeBopSet(const fs::path& dir, int count, std::uint64_t seed) {
  auto gc = generator::loadConfig("", {"width=160", "height=120", "fx=143.1", "fy=143.4", "cx=80.1", "cy=60.0", "d_min=0.3", "d_max=0.5",
                                       "distractors_per_image=0", "renderers=1", "hsv_h=0", "hsv_s=0", "hsv_v=0", "noise_std=0", "blur_prob=0"})
                .take();
  auto g = generator::Generator::create(gc, seed).take();
  auto w = g.createWriter(dir.string()).take();
  std::vector<std::int64_t> idx;
  for (int i = 0; i < count; ++i) idx.push_back(i);
  for (const auto& s : g.generate(idx).take()) EXPECT_TRUE(w.write(s).ok());
  EXPECT_TRUE(w.closeScene(0, count).ok());
  return (dir / "train_synt").string();
}

std::vector<std::string> noAugment() {
  return {"gen.hsv_h=0", "gen.hsv_s=0", "gen.hsv_v=0", "gen.noise_std=0", "gen.blur_prob=0", "gen.inplane_rotation=0"};
}

}  // namespace

TEST(Train, OverfitsAFourImageBopFolder) {
  const fs::path dir = tempDir("bopfit");
  const std::string split = writeBopSet(dir / "data", 4, 11);
  std::vector<std::string> o = {"data=bop:" + split, "val_data=bop:" + split, "epochs=25", "epoch_images=48", "ema=false", "lr0=0.002", "name=fit"};
  for (const auto& a : noAugment()) o.push_back(a);
  const auto r = train(smallConfig(dir, o)).take();
  ASSERT_EQ(r.epoch_losses.size(), 25u);
  EXPECT_LT(r.epoch_losses.back(), r.epoch_losses.front() / 10.0) << r.epoch_losses.front() << " -> " << r.epoch_losses.back();
  EXPECT_EQ(r.val.mean.count, 4);
  EXPECT_GE(r.add_s_01d, 0.75);
  EXPECT_LT(r.rot_err_med_deg, 10.0);
}

// Fine-tuning from a checkpoint trained with the demo's head options (rot_ch 64, the ray frame), given no
// architecture key, builds the checkpoint's network and coding (as Ultralytics' model=best.pt) and starts from
// its loss; a key that contradicts the checkpoint is an error naming the key and both values.
TEST(Train, FineTuningStartsFromTheCheckpointsLoss) {
  const fs::path dir = tempDir("finetune");
  const std::string split = writeBopSet(dir / "data", 6, 12);
  const std::vector<std::string> base = {"data=bop:" + split, "val_data=bop:" + split, "epochs=1", "epoch_images=8"};
  auto cfg_a = base;
  cfg_a.push_back("name=a");
  cfg_a.push_back("rot_ch=64");
  cfg_a.push_back("rot_frame=ray");
  const auto a = train(smallConfig(dir, cfg_a)).take();
  const std::string last = (fs::path(a.run_dir) / "weights" / "last.pt").string();
  auto cfg_b = base;
  cfg_b.push_back("name=b");
  cfg_b.push_back("weights=" + last);
  const TrainConfig tb = smallConfig(dir, cfg_b);
  const auto b = train(tb).take();

  // The checkpoint's loss on the same first batch, computed here.
  const CheckpointMeta meta = readCheckpointMeta(last).take();
  ASSERT_EQ(meta.coding.rot_frame, RotFrame::Ray);
  EXPECT_FALSE(tb.isGiven("rot_ch"));
  EXPECT_FALSE(tb.isGiven("rot_frame"));
  const CheckpointMeta b_init = readCheckpointMeta((fs::path(b.run_dir) / "weights" / "init.pt").string()).take();
  EXPECT_EQ(b_init.coding.rot_frame, RotFrame::Ray) << "the fine-tuning run reads the rotation head in the checkpoint's frame";
  Yk6dNet net(specOf(meta));
  EXPECT_EQ(net->headWidth("rot"), 64);
  EXPECT_EQ(Yk6dNet(specOf(b_init))->headWidth("rot"), 64);
  ASSERT_TRUE(loadWeights(last, net, "model").ok());
  net->setMemoryFormat(torch::MemoryFormat::ChannelsLast);  // as the trainer lays it out on the CPU
  net->train();
  auto src = std::make_shared<const generator::BopSource>(generator::BopSource::open(split).take());
  MixPart part;
  part.bop = src;
  MixOptions mo;
  mo.seed = static_cast<std::uint64_t>(tb.seed);
  mo.augment = generator::loadConfig("", tb.gen_overrides).take();
  SampleMix mix({part}, 0, mo);
  std::vector<generator::Sample> samples;
  for (int k = 0; k < tb.batch; ++k) samples.push_back(mix.next());
  std::vector<const generator::Sample*> ptrs;
  for (const auto& s : samples) ptrs.push_back(&s);
  BatchOptions bo;
  bo.imgsz = tb.imgsz;
  bo.visib_min = tb.visib_min;
  bo.coding = meta.coding;
  const Batch batch = makeBatch(ptrs, meta.objects, bo);
  const double expect = computeLoss(net->forward(batch.images), batch.targets, LossOptions{}).total.item<double>();
  EXPECT_NEAR(b.first_loss, expect, 1e-5 * std::abs(expect));
  EXPECT_GT(std::abs(a.first_loss - b.first_loss), 1e-3 * std::abs(expect)) << "fine-tuning started from fresh weights";

  // Keys that contradict the checkpoint are errors naming the file, the key and both values, unless
  // weights_strict=false.
  auto refused = [&](const std::string& key_value, const std::string& what) {
    auto cfg = base;
    cfg.push_back("name=refused");
    cfg.push_back("weights=" + last);
    cfg.push_back(key_value);
    auto r = train(smallConfig(dir, cfg));
    ASSERT_FALSE(r.ok()) << key_value;
    EXPECT_NE(r.error().find(last), std::string::npos) << r.error();
    EXPECT_NE(r.error().find(what), std::string::npos) << r.error();
    EXPECT_NE(r.error().find("weights_strict=false"), std::string::npos) << r.error();
    EXPECT_EQ(r.error().find('\n'), std::string::npos) << "one line: " << r.error();
  };
  refused("model=yk6d11s", "model: yk6d11n (scale n) in the checkpoint, yk6d11s (scale s) here (the command line)");
  refused("rot_ch=16", "rot_ch: 64 in the checkpoint, 16 here");
  refused("rot_ch=0", "rot_ch: 64 in the checkpoint, 16 here");  // 0: the automatic width, resolved
  refused("rot_frame=camera", "rot_frame: ray in the checkpoint, camera here");
  refused("rect=false", "rect: true in the checkpoint, false here");
  // The same values given explicitly agree with the checkpoint.
  auto cfg_same = base;
  for (const char* kv : {"name=same", "rot_ch=64", "rot_frame=ray", "model=yk6d11n", "kpt=true", "rect=true"}) cfg_same.push_back(kv);
  cfg_same.push_back("weights=" + last);
  EXPECT_TRUE(train(smallConfig(dir, cfg_same)).ok());

  // A checkpoint without the keypoint head: without the key the run builds it without one; kpt=true is an error;
  // with weights_strict=false it trains with a fresh keypoint head and the rest taken over.
  auto cfg_c = base;
  cfg_c.push_back("name=c");
  cfg_c.push_back("kpt=false");
  const auto c = train(smallConfig(dir, cfg_c)).take();
  const std::string nokp = (fs::path(c.run_dir) / "weights" / "last.pt").string();
  auto cfg_n = base;
  cfg_n.push_back("weights=" + nokp);
  cfg_n.push_back("name=n");
  const auto n = train(smallConfig(dir, cfg_n)).take();
  EXPECT_FALSE(readCheckpointMeta((fs::path(n.run_dir) / "weights" / "init.pt").string()).take().keypoints);
  auto cfg_d = base;
  cfg_d.push_back("weights=" + nokp);
  cfg_d.push_back("name=d");
  cfg_d.push_back("kpt=true");
  auto d = train(smallConfig(dir, cfg_d));
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.error().find("kpt: false in the checkpoint, true here"), std::string::npos) << d.error();
  cfg_d.push_back("weights_strict=false");
  ASSERT_TRUE(train(smallConfig(dir, cfg_d)).ok());
  Yk6dNet fresh(specOf(readCheckpointMeta(nokp).take()));
  ASSERT_TRUE(loadWeights(nokp, fresh, "model").ok());
  const std::string d_init = (dir / "d" / "weights" / "init.pt").string();
  ASSERT_TRUE(fs::exists(d_init)) << "the refused run must not have taken the folder";
  Yk6dNet started(specOf(readCheckpointMeta(d_init).take()));
  ASSERT_TRUE(loadWeights(d_init, started, "model").ok());
  const auto a_params = fresh->named_parameters();
  int same = 0;
  for (const auto& p : started->named_parameters())
    if (a_params.contains(p.key())) same += torch::equal(p.value(), a_params[p.key()]) ? 1 : 0;
  EXPECT_EQ(same, static_cast<int>(a_params.size())) << "every tensor the checkpoint has must be taken over";
}

// Class rows follow obj_id (object 2's row moves from class 1 to class 0, object 7's starts afresh), or with
// keep_classes=false all start afresh whatever the ids (a start trained on other objects); the rest is copied.
TEST(Checkpoint, ClassRowsMatchByObjIdOrStartAfresh) {
  const fs::path dir = tempDir("classrows");
  auto table = [](std::vector<int> ids) {
    ObjectTable t;
    for (int id : ids) {
      ObjectInfo o;
      o.obj_id = id;
      o.name = "obj" + std::to_string(id);
      o.box.min = Eigen::Vector3d::Constant(-0.05);
      o.box.max = Eigen::Vector3d::Constant(0.05);
      o.diameter = 0.17;
      expandSymmetries(o);
      t.objects.push_back(o);
    }
    return t;
  };
  torch::manual_seed(1);
  const ModelSpec spec2 = loadModelSpec("yk6d11n", 2).take();
  Yk6dNet src(spec2);
  CheckpointMeta meta;
  describeNetwork(meta, spec2);
  meta.objects = table({1, 2});
  const std::string pt = (dir / "src.pt").string();
  ASSERT_TRUE(saveCheckpoint(pt, meta, src, nullptr, nullptr).ok());
  const auto src_params = src->named_parameters();
  // Class tensors, told apart independently of the loader: those whose shape changes with the class count.
  std::set<std::string> class_keys;
  const auto three = Yk6dNet(loadModelSpec("yk6d11n", 3).take())->named_parameters();
  for (const auto& p : src_params)
    if (three[p.key()].sizes() != p.value().sizes()) class_keys.insert(p.key());
  ASSERT_FALSE(class_keys.empty());
  const ObjectTable other = table({2, 7});
  for (bool keep : {true, false}) {
    torch::manual_seed(2);
    Yk6dNet dst(spec2);
    std::map<std::string, torch::Tensor> fresh;
    for (const auto& p : dst->named_parameters()) fresh[p.key()] = p.value().clone();
    // Another class set is refused when strict and matching classes, accepted without class matching.
    const auto wt = loadWeightsForFineTuning(pt, dst, other, /*strict=*/true, /*keep_classes=*/keep);
    if (keep) {
      ASSERT_FALSE(wt.ok());
      EXPECT_NE(wt.error().find(pt), std::string::npos) << wt.error();
      ASSERT_TRUE(loadWeightsForFineTuning(pt, dst, other, /*strict=*/false, /*keep_classes=*/true).ok());
    } else {
      ASSERT_TRUE(wt.ok()) << wt.error();
      EXPECT_GT(wt->reordered, 0);
    }
    int class_tensors = 0;
    for (const auto& p : dst->named_parameters()) {
      const torch::Tensor& s_t = src_params[p.key()];
      if (!class_keys.count(p.key())) {
        EXPECT_TRUE(torch::equal(p.value(), s_t)) << p.key();
        continue;
      }
      ++class_tensors;
      // Row 0 (object 2): the source's row 1 when matching, fresh otherwise; row 1 (object 7) always fresh.
      EXPECT_TRUE(torch::equal(p.value()[0], keep ? s_t[1] : fresh[p.key()][0])) << p.key();
      EXPECT_TRUE(torch::equal(p.value()[1], fresh[p.key()][1])) << p.key();
    }
    EXPECT_EQ(class_tensors, static_cast<int>(class_keys.size()));
  }
  // Past 64 classes the class branch itself widens (YOLO11's min(nc, 100)): a start of 70 objects still loads
  // strictly into a 1-object network without class matching, the branch afresh and every other tensor copied.
  std::vector<int> ids70;
  for (int i = 1; i <= 70; ++i) ids70.push_back(100 + i);
  const ModelSpec spec70 = loadModelSpec("yk6d11n", 70).take();
  Yk6dNet wide(spec70);
  meta.nc = 70;
  meta.objects = table(ids70);
  const std::string pt70 = (dir / "src70.pt").string();
  ASSERT_TRUE(saveCheckpoint(pt70, meta, wide, nullptr, nullptr).ok());
  const ModelSpec spec1 = loadModelSpec("yk6d11n", 1).take();
  Yk6dNet one(spec1);
  EXPECT_FALSE(loadWeightsForFineTuning(pt70, one, table({1}), /*strict=*/true, /*keep_classes=*/true).ok());
  Yk6dNet one_b(spec1);
  ASSERT_TRUE(loadWeightsForFineTuning(pt70, one_b, table({1}), /*strict=*/true, /*keep_classes=*/false).ok());
  const auto wide_params = wide->named_parameters();
  int copied = 0, differ = 0;
  for (const auto& p : one_b->named_parameters()) {
    if (wide_params[p.key()].sizes() != p.value().sizes()) {
      EXPECT_NE(p.key().find("cls"), std::string::npos) << p.key() << ": only the class branch may differ";
      ++differ;
      continue;
    }
    if (p.key().find("cls") == std::string::npos) {
      EXPECT_TRUE(torch::equal(p.value(), wide_params[p.key()])) << p.key();
      ++copied;
    }
  }
  EXPECT_GT(differ, 1) << "the class branch did not widen: the case is not exercised";
  EXPECT_GT(copied, 100);
}

TEST(Sources, PerObjectModelsTurnOtherObjectsIntoBackground) {
  // Two instances of two objects; a per-object model (objects=[2]) gets one target, of class 0.
  generator::Sample s;
  s.camera = geometry::PinholeCamera::fromIntrinsics(100, 100, 80, 60, 160, 120);
  s.rgb = cv::Mat(120, 160, CV_8UC3, cv::Scalar(50, 60, 70));
  for (int id : {1, 2}) {
    generator::InstanceLabel l;
    l.obj_id = id;
    l.pose.t_m2c = Eigen::Vector3d(0.02 * id, 0, 0.5);
    l.bbox_visib = {10 * id, 10, 20, 20};
    l.visib_fract = 1.0;
    s.instances.push_back(l);
  }
  ObjectTable table;
  ObjectInfo o;
  o.obj_id = 2;
  o.box.min = Eigen::Vector3d::Constant(-0.02);
  o.box.max = Eigen::Vector3d::Constant(0.02);
  expandSymmetries(o);
  table.objects.push_back(o);
  BatchOptions bo;
  bo.imgsz = 160;
  const Batch b = makeBatch({&s}, table, bo);
  ASSERT_EQ(b.targets.mask.size(1), 1);
  EXPECT_EQ(b.targets.mask.sum().item<float>(), 1.0f);
  EXPECT_EQ(b.targets.labels[0][0][0].item<std::int64_t>(), 0);
  const auto lb = geometry::Letterbox::compute(160, 120, 160, 160);
  EXPECT_NEAR(b.targets.boxes[0][0][0].item<float>(), lb.forward({19.5, 9.5}).x(), 1e-4) << "the target is object 2's box";
}

TEST(Targets, SymmetricTurnsGiveIdenticalCanonicalTargets) {
  // A solid of revolution about y, and a box with a half-turn symmetry about x: two images that differ only by
  // a symmetry rotation must give the same targets (R, keypoints, sigma); without canonicalisation they do not.
  const auto cam = geometry::PinholeCamera::fromIntrinsics(300, 300, 160, 120, 320, 240);
  auto sampleWith = [&](const geometry::Pose& pose, const ObjectInfo& obj) {
    generator::Sample s;
    s.camera = cam;
    s.rgb = cv::Mat(240, 320, CV_8UC3, cv::Scalar(90, 90, 90));
    generator::InstanceLabel l;
    l.obj_id = obj.obj_id;
    l.pose = pose;
    l.bbox_visib = {100, 80, 60, 60};
    l.visib_fract = 1.0;
    const auto kps = geometry::keypointsInCamera(geometry::modelKeypoints(obj.box), pose);
    for (int k = 0; k < 9; ++k) {
      l.keypoints[k].z = kps[k].z();
      l.keypoints[k].uv = cam.project(kps[k]);
      l.keypoints[k].visibility = generator::KeypointVisibility::Visible;
    }
    s.instances.push_back(l);
    return s;
  };
  std::mt19937 rng(7);
  for (int kind = 0; kind < 2; ++kind) {
    ObjectInfo obj;
    obj.obj_id = 1;
    obj.box.min = Eigen::Vector3d(-0.03, -0.07, -0.03);
    obj.box.max = Eigen::Vector3d(0.03, 0.07, 0.03);
    geometry::Pose S;
    if (kind == 0) {
      obj.symmetries.continuous.push_back({Eigen::Vector3d::UnitY(), Eigen::Vector3d::Zero()});
      S.R_m2c = geometry::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitY(), 1.1);
    } else {
      S.R_m2c = geometry::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitX(), M_PI);
      obj.symmetries.discrete.push_back(S);
    }
    expandSymmetries(obj);
    ObjectTable table;
    table.objects.push_back(obj);
    for (int trial = 0; trial < 10; ++trial) {
      geometry::Pose pose;
      pose.R_m2c = randomRotation(rng);
      pose.t_m2c = Eigen::Vector3d(0.05 * (trial % 3 - 1), 0.02, 0.6 + 0.05 * trial);
      const generator::Sample a = sampleWith(pose, obj), b = sampleWith(pose * S, obj);
      BatchOptions bo;
      bo.imgsz = 320;
      bo.coding.depth = {0.3, 1.5};
      const Batch ba = makeBatch({&a}, table, bo), bb = makeBatch({&b}, table, bo);
      EXPECT_LT((ba.targets.R - bb.targets.R).abs().max().item<float>(), 1e-5) << "kind " << kind;
      EXPECT_LT((ba.targets.kp - bb.targets.kp).abs().max().item<float>(), 1e-3) << "kind " << kind;
      EXPECT_LT((ba.targets.sigma - bb.targets.sigma).abs().max().item<float>(), 1e-6);
      bo.sym_canonical = false;
      const Batch ra = makeBatch({&a}, table, bo), rb = makeBatch({&b}, table, bo);
      EXPECT_GT((ra.targets.R - rb.targets.R).abs().max().item<float>(), 0.1) << "the raw targets differ";
    }
  }
  // Without symmetries the targets are the raw labels.
  ObjectInfo plain;
  plain.obj_id = 1;
  plain.box.min = Eigen::Vector3d::Constant(-0.03);
  plain.box.max = Eigen::Vector3d::Constant(0.03);
  expandSymmetries(plain);
  geometry::Pose pose;
  pose.R_m2c = randomRotation(rng);
  pose.t_m2c = {0, 0, 0.7};
  const generator::Sample s = sampleWith(pose, plain);
  BatchOptions bo;
  bo.imgsz = 320;
  const InstanceTarget t = instanceTarget(s, s.instances[0], plain, bo);
  EXPECT_EQ(t.pose.R_m2c, pose.R_m2c);
  for (int k = 0; k < 9; ++k) EXPECT_EQ(t.keypoints[k].uv, s.instances[0].keypoints[k].uv);
}

TEST(Train, ResumeOnABopFolderReproducesTheUninterruptedRun) {
  // The BOP source's shuffled passes and per-draw augmentation continue exactly from a checkpoint.
  const fs::path dir = tempDir("bopresume");
  const std::string split = writeBopSet(dir / "data", 5, 13);
  const std::vector<std::string> base = {"data=bop:" + split, "val_images=0", "epochs=3", "epoch_images=8", "bg_replace=0.5", "gen.inplane_rotation=30"};
  auto full_cfg = base;
  full_cfg.push_back("name=full");
  const auto full = train(smallConfig(dir, full_cfg)).take();
  auto part_cfg = base;
  part_cfg.push_back("name=part");
  part_cfg.push_back("time=0.0001");
  const auto part = train(smallConfig(dir, part_cfg)).take();
  ASSERT_EQ(part.epoch_losses.size(), 1u);
  EXPECT_DOUBLE_EQ(part.epoch_losses[0], full.epoch_losses[0]);
  const TrainResult resumed = resumeCleaningUp(part.run_dir);
  ASSERT_EQ(resumed.epoch_losses.size(), 2u);
  EXPECT_NEAR(resumed.epoch_losses[0], full.epoch_losses[1], 1e-6 * std::abs(full.epoch_losses[1]));
  EXPECT_NEAR(resumed.epoch_losses[1], full.epoch_losses[2], 1e-6 * std::abs(full.epoch_losses[2]));
}

TEST(Decode, KeypointPnpRecoversThePose) {
  std::mt19937 rng(21);
  std::normal_distribution<double> noise(0.0, 2.0);
  std::uniform_real_distribution<double> u(-1, 1);
  const auto cam = geometry::PinholeCamera::fromIntrinsics(572.4, 573.6, 325.3, 242.0, 640, 480);
  geometry::Box3 box;
  box.min = Eigen::Vector3d(-0.05, -0.04, -0.03);
  box.max = Eigen::Vector3d(0.05, 0.04, 0.03);
  std::vector<Eigen::Vector3d> pts;
  for (const auto& c : geometry::modelKeypoints(box)) pts.push_back(c);
  std::array<bool, 9> all;
  all.fill(true);
  double err_pnp = 0, err_fused = 0;
  for (int trial = 0; trial < 100; ++trial) {
    geometry::Pose gt;
    gt.R_m2c = randomRotation(rng);
    gt.t_m2c = Eigen::Vector3d(0.1 * u(rng), 0.08 * u(rng), 0.7 + 0.3 * u(rng));
    const auto exact = geometry::projectKeypoints(geometry::modelKeypoints(box), gt, cam);
    std::array<Eigen::Vector2d, 9> uv;
    for (int k = 0; k < 9; ++k) uv[k] = exact[k];
    geometry::Pose p;
    ASSERT_TRUE(poseFromKeypoints(uv, all, box, cam, nullptr, p));
    EXPECT_LT((p.R_m2c - gt.R_m2c).norm(), 1e-6);
    EXPECT_LT((p.t_m2c - gt.t_m2c).norm(), 1e-6);
    // 2 px of noise; fused starts from a head-like estimate (5 deg and 1 cm off).
    for (auto& x : uv) x += Eigen::Vector2d(noise(rng), noise(rng));
    geometry::Pose head = gt;
    head.R_m2c = gt.R_m2c * geometry::rotationFromAxisAngle<double>(Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized(), 5.0 * M_PI / 180);
    head.t_m2c += Eigen::Vector3d(0.01, 0, 0);
    geometry::Pose pnp, fused;
    ASSERT_TRUE(poseFromKeypoints(uv, all, box, cam, nullptr, pnp));
    ASSERT_TRUE(poseFromKeypoints(uv, all, box, cam, &head, fused));
    err_pnp += geometry::addError(pts, pnp, gt);
    err_fused += geometry::addError(pts, fused, gt);
  }
  EXPECT_LE(err_fused, err_pnp * 1.001) << "fused " << err_fused / 100 << " m, pnp " << err_pnp / 100 << " m";
  // Too few keypoints: no pose.
  std::array<bool, 9> few{};
  few[0] = few[1] = few[2] = few[3] = few[4] = true;
  geometry::Pose p;
  std::array<Eigen::Vector2d, 9> uv{};
  EXPECT_FALSE(poseFromKeypoints(uv, few, box, cam, nullptr, p));
  EXPECT_FALSE(parsePoseSource("ransac").ok());
}

// A 2 mm board (26 x 19 cm) held by hand: the front half-sphere up to 75 degrees off its normal, any roll,
// 0.22-0.48 m. From its exact keypoints plus 1 px of noise, pnp (and fused from a head-like start) gives the
// pose within 2 degrees and 1% of the distance: the thin box is solved as a plane, not as 8 near-coplanar corners.
TEST(Decode, KeypointPnpOfAThinBoardIsPlanar) {
  std::mt19937 rng(22);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::uniform_real_distribution<double> u(-1, 1), d(0.22, 0.48);
  const auto cam = geometry::PinholeCamera::fromIntrinsics(600.2, 601.0, 319.6, 240.3, 640, 480);
  geometry::Box3 board;
  board.min = Eigen::Vector3d(-0.13, -0.095, -0.001);
  board.max = Eigen::Vector3d(0.13, 0.095, 0.001);
  EXPECT_EQ(thinBoxAxis(board), 2);
  geometry::Box3 book;  // 3 cm thick: an ordinary box
  book.min = Eigen::Vector3d(-0.12, -0.085, -0.015);
  book.max = -book.min;
  EXPECT_EQ(thinBoxAxis(book), -1);
  std::array<bool, 9> all;
  all.fill(true);
  int trials = 0;
  while (trials < 200) {
    geometry::Pose gt;
    gt.R_m2c = randomRotation(rng);
    gt.t_m2c = Eigen::Vector3d(0.05 * u(rng), 0.04 * u(rng), d(rng));
    const Eigen::Vector3d normal_c = gt.R_m2c.col(2), to_camera = -gt.t_m2c.normalized();
    if (normal_c.dot(to_camera) < std::cos(75.0 * M_PI / 180)) continue;  // the printed front, seen from its side
    ++trials;
    auto uv = geometry::projectKeypoints(geometry::modelKeypoints(board), gt, cam);
    for (auto& x : uv) x += Eigen::Vector2d(noise(rng), noise(rng));
    geometry::Pose head = gt;
    head.R_m2c = gt.R_m2c * geometry::rotationFromAxisAngle<double>(Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized(), 5.0 * M_PI / 180);
    head.t_m2c *= 1.03;
    geometry::Pose pnp, fused;
    ASSERT_TRUE(poseFromKeypoints(uv, all, board, cam, nullptr, pnp));
    ASSERT_TRUE(poseFromKeypoints(uv, all, board, cam, &head, fused));
    for (const auto* p : {&pnp, &fused}) {
      EXPECT_LT(geometry::radToDeg(geometry::geodesicAngle<double>(p->R_m2c, gt.R_m2c)), 2.0) << "trial " << trials << (p == &pnp ? " pnp" : " fused");
      EXPECT_LT((p->t_m2c - gt.t_m2c).norm(), 0.01 * gt.t_m2c.norm()) << "trial " << trials << (p == &pnp ? " pnp" : " fused");
    }
  }
  // With a network's keypoint errors (4 px, each corner its own), the 8 corners of a 2 mm box carry no depth:
  // solved as 8 points the pose collapses (tens of degrees, the board far off); as a plane it does not.
  std::normal_distribution<double> rough(0.0, 4.0);
  int collapsed = 0, rough_trials = 0;
  while (rough_trials < 200) {
    geometry::Pose gt;
    gt.R_m2c = randomRotation(rng);
    gt.t_m2c = Eigen::Vector3d(0.05 * u(rng), 0.04 * u(rng), d(rng));
    if (gt.R_m2c.col(2).dot(-gt.t_m2c.normalized()) < std::cos(60.0 * M_PI / 180)) continue;
    ++rough_trials;
    auto uv = geometry::projectKeypoints(geometry::modelKeypoints(board), gt, cam);
    for (auto& x : uv) x += Eigen::Vector2d(rough(rng), rough(rng));
    geometry::Pose pnp;
    const bool ok = poseFromKeypoints(uv, all, board, cam, nullptr, pnp);
    collapsed += !ok || geometry::radToDeg(geometry::geodesicAngle<double>(pnp.R_m2c, gt.R_m2c)) > 20 ||
                 (pnp.t_m2c - gt.t_m2c).norm() > 0.1 * gt.t_m2c.norm();
  }
  EXPECT_EQ(collapsed, 0) << "of " << rough_trials << " trials at 4 px";
  // Three corner pairs and no centre: too few points on the plane.
  std::array<bool, 9> few{};
  few[0] = few[4] = few[1] = few[5] = few[2] = few[6] = true;
  geometry::Pose p;
  std::array<Eigen::Vector2d, 9> uv{};
  EXPECT_FALSE(poseFromKeypoints(uv, few, board, cam, nullptr, p));
}

// The planar twin of a board: a proper rotation, the same picture under an orthographic camera (hand-computed:
// x, y of every corner equal), the tilt the same size on the other side of the ray, and its own twin back. Under
// a real camera at 0.22-0.48 m the corners move by a few pixels, and nearerPlanarTwin, given the true pose's
// exact keypoints, returns the true pose from either start.
TEST(Decode, PlanarTwinLooksTheSameAndTheKeypointsPickTheTrueOne) {
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> u(-1, 1), d(0.22, 0.48);
  const auto cam = geometry::PinholeCamera::fromIntrinsics(600.2, 601.0, 319.6, 240.3, 640, 480);
  geometry::Box3 board;
  board.min = Eigen::Vector3d(-0.13, -0.095, -0.001);
  board.max = Eigen::Vector3d(0.13, 0.095, 0.001);
  const auto kps = geometry::modelKeypoints(board);
  int picked = 0, trials = 0;
  double moved_px = 0;
  while (trials < 100) {
    geometry::Pose gt;
    gt.R_m2c = randomRotation(rng);
    gt.t_m2c = Eigen::Vector3d(0.05 * u(rng), 0.04 * u(rng), d(rng));
    const Eigen::Vector3d ray = gt.t_m2c.normalized();
    const double cos_tilt = -gt.R_m2c.col(2).dot(ray);
    if (cos_tilt < std::cos(70.0 * M_PI / 180) || cos_tilt > std::cos(20.0 * M_PI / 180)) continue;
    ++trials;
    const geometry::Pose twin{geometry::planarTwin(gt.R_m2c, gt.t_m2c, 2), gt.t_m2c};
    EXPECT_NEAR(twin.R_m2c.determinant(), 1.0, 1e-12);
    EXPECT_LT((twin.R_m2c.transpose() * twin.R_m2c - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR(-twin.R_m2c.col(2).dot(ray), cos_tilt, 1e-12);  // the same tilt...
    EXPECT_GT(geometry::geodesicAngle<double>(twin.R_m2c, gt.R_m2c), 2 * std::acos(cos_tilt) - 1e-6);  // ...the other way
    EXPECT_LT((geometry::planarTwin(twin.R_m2c, twin.t_m2c, 2) - gt.R_m2c).norm(), 1e-12);
    // Orthographic along the ray (the ray's frame): each corner reflected in depth only. F swaps a corner with its
    // partner across the 2 mm (corner k ^ 4 for a box thin along z), so corner k's twin is the partner's image.
    const Eigen::Matrix3d R_ray = geometry::rayRotation(gt.t_m2c);
    for (int k = 0; k < geometry::kNumCorners; ++k) {
      const Eigen::Vector3d a = R_ray.transpose() * gt.R_m2c * kps[k], b = R_ray.transpose() * twin.R_m2c * kps[k ^ 4];
      EXPECT_NEAR(a.x(), b.x(), 1e-12);
      EXPECT_NEAR(a.y(), b.y(), 1e-12);
      EXPECT_NEAR(a.z(), -b.z(), 1e-12);
    }
    const auto uv_gt = geometry::projectKeypoints(kps, gt, cam), uv_twin = geometry::projectKeypoints(kps, twin, cam);
    for (int k = 0; k < geometry::kNumCorners; ++k) moved_px = std::max(moved_px, (uv_gt[k] - uv_twin[k]).norm());
    Detection det;
    for (int k = 0; k < 9; ++k) det.keypoints[static_cast<size_t>(k)] = {uv_gt[k].x(), uv_gt[k].y(), 1.0};
    det.pose = gt;
    picked += (nearerPlanarTwin(det, board, 2, cam).R_m2c - gt.R_m2c).norm() < 1e-9;
    det.pose = twin;
    picked += (nearerPlanarTwin(det, board, 2, cam).R_m2c - gt.R_m2c).norm() < 1e-9;
  }
  EXPECT_EQ(picked, 2 * trials);
  EXPECT_GT(moved_px, 5.0);  // perspective separates them: at least somewhere by pixels
}

// With planar_twin a flat object's batch targets carry each symmetric pose's twin as an extra right factor: R
// times it is the twin's head target, in the ray frame as in the camera frame. Without it, or for a box that is
// not flat, the symmetry slots are the object's own.
TEST(Data, PlanarTwinTargetsAreTheTwinsHeadRotation) {
  for (const RotFrame frame : {RotFrame::Camera, RotFrame::Ray}) {
    generator::Sample s;
    s.camera = geometry::PinholeCamera::fromIntrinsics(300, 300, 159.5, 119.5, 320, 240);
    s.rgb = cv::Mat(240, 320, CV_8UC3, cv::Scalar(90, 90, 90));
    generator::InstanceLabel inst;
    inst.obj_id = 1;
    inst.pose.R_m2c = geometry::rotationFromAxisAngle<double>(Eigen::Vector3d(1, 0.3, 0).normalized(), 0.7);
    inst.pose.t_m2c = Eigen::Vector3d(0.04, -0.02, 0.5);
    inst.visib_fract = 1.0;
    inst.bbox_visib = {100, 80, 120, 80};
    for (auto& k : inst.keypoints) k.uv = Eigen::Vector2d(160, 120), k.z = 0.5, k.visibility = generator::KeypointVisibility::Visible;
    ObjectTable table;
    ObjectInfo board;
    board.obj_id = 1;
    board.box.min = Eigen::Vector3d(-0.1, -0.07, -0.001);
    board.box.max = -board.box.min;
    expandSymmetries(board);
    table.objects.push_back(board);
    BatchOptions bo;
    bo.imgsz = 320;
    bo.coding.rot_frame = frame;
    bo.coding.depth = {0.3, 1.0};
    s.instances.push_back(inst);
    const Batch plain = makeBatch({&s}, table, bo);
    EXPECT_EQ(plain.targets.sym.size(2), 1);
    bo.coding.planar_twin = true;
    const Batch b = makeBatch({&s}, table, bo);
    ASSERT_EQ(b.targets.sym.size(2), 2);
    const Eigen::Matrix3d R_head = toEigen(b.targets.R[0][0].to(torch::kDouble));
    const Eigen::Matrix3d X = toEigen(b.targets.sym[0][0][1].to(torch::kDouble));
    const Eigen::Matrix3d want = bo.coding.rotationTarget(geometry::planarTwin(inst.pose.R_m2c, inst.pose.t_m2c, 2), inst.pose.t_m2c);
    EXPECT_LT((R_head * X - want).norm(), 1e-5) << (frame == RotFrame::Ray ? "ray" : "camera");
    table.objects[0].box.min.z() = -0.03;  // 6 cm thick: not flat, no twin
    table.objects[0].box.max.z() = 0.03;
    EXPECT_EQ(makeBatch({&s}, table, bo).targets.sym.size(2), 1);
  }
}

// --resume takes only the keys that do not change what the checkpoint was trained for.
TEST(Train, ResumeOverridesAreLimitedToTheMachineAndTheLength) {
  const std::string args = "batch: 4\nlr0: 0.003\n";
  for (const char* ok : {"epochs=9", "time=5", "threads=1", "workers=2", "device=cpu", "dist_timeout=60"})
    EXPECT_TRUE(trainConfigFromArgs(args, "last.pt", {ok}).ok()) << ok;
  for (const char* bad : {"lr0=0.01", "batch=8", "imgsz=320"}) {
    auto r = trainConfigFromArgs(args, "last.pt", {bad});
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_NE(r.error().find("--resume: only epochs=, time=, threads="), std::string::npos) << r.error();
  }
  EXPECT_EQ(trainConfigFromArgs(args, "last.pt", {"threads=1"}).take().batch, 4);
}

// flat_params: FlatOptimizer over flat groups does torch::optim's arithmetic. The same parameters (a
// channels-last 4-D weight among them), the same gradients for six steps, with and without weight decay: AdamW
// and Nesterov SGD match torch::optim to float rounding, the clip matches clip_grad_norm_, and the optimiser's
// state is views into the flat moments (what a checkpoint saves), which a second FlatOptimizer adopts.
TEST(FlatParams, OptimiserStepsMatchTorchOptim) {
  torch::manual_seed(7);
  auto make = [] {
    std::vector<torch::Tensor> ps = {torch::randn({8, 4, 3, 3}).contiguous(torch::MemoryFormat::ChannelsLast), torch::randn({16, 5}),
                                     torch::randn({8}), torch::randn({5})};
    for (auto& p : ps) p.set_requires_grad(true);
    return ps;
  };
  std::vector<std::vector<torch::Tensor>> grads;
  for (int s = 0; s < 6; ++s) grads.push_back({torch::randn({8, 4, 3, 3}) * 3, torch::randn({16, 5}), torch::randn({8}), torch::randn({5}) * 0.1});
  for (const bool sgd : {false, true}) {
    std::vector<torch::Tensor> ref = make(), flat = make();
    {
      torch::NoGradGuard ng;
      for (size_t i = 0; i < ref.size(); ++i) flat[i].copy_(ref[i]);
    }
    auto build = [&](std::vector<torch::Tensor>& ps) -> std::unique_ptr<torch::optim::Optimizer> {
      std::vector<torch::optim::OptimizerParamGroup> groups;
      if (sgd) {
        groups.emplace_back(std::vector<torch::Tensor>{ps[0], ps[1]}, std::make_unique<torch::optim::SGDOptions>(torch::optim::SGDOptions(0.01).momentum(0.9).nesterov(true).weight_decay(5e-4)));
        groups.emplace_back(std::vector<torch::Tensor>{ps[2], ps[3]}, std::make_unique<torch::optim::SGDOptions>(torch::optim::SGDOptions(0.01).momentum(0.9).nesterov(true).weight_decay(0)));
        return std::make_unique<torch::optim::SGD>(std::move(groups), torch::optim::SGDOptions(0.01));
      }
      groups.emplace_back(std::vector<torch::Tensor>{ps[0], ps[1]}, std::make_unique<torch::optim::AdamWOptions>(torch::optim::AdamWOptions(0.003).betas({0.9, 0.999}).weight_decay(0.05)));
      groups.emplace_back(std::vector<torch::Tensor>{ps[2], ps[3]}, std::make_unique<torch::optim::AdamWOptions>(torch::optim::AdamWOptions(0.003).betas({0.9, 0.999}).weight_decay(0)));
      return std::make_unique<torch::optim::AdamW>(std::move(groups), torch::optim::AdamWOptions(0.003));
    };
    auto ref_opt = build(ref), flat_opt = build(flat);
    std::deque<FlatGroup> groups;
    groups.emplace_back(std::vector<torch::Tensor>{flat[0], flat[1]}, true);
    groups.emplace_back(std::vector<torch::Tensor>{flat[2], flat[3]}, true);
    EXPECT_TRUE(flat[0].is_contiguous(torch::MemoryFormat::ChannelsLast)) << "the view keeps the layout";
    FlatOptimizer fo(*flat_opt, {&groups[0], &groups[1]}, sgd);
    for (int s = 0; s < 6; ++s) {
      ref_opt->zero_grad();
      fo.zeroGrad();
      for (size_t i = 0; i < ref.size(); ++i) {
        ref[i].mutable_grad() = grads[s][i].clone();
        torch::NoGradGuard ng;
        flat[i].mutable_grad().add_(grads[s][i]);  // as autograd accumulates into the view
      }
      const double max_norm = 4.0;
      const double ref_norm = torch::nn::utils::clip_grad_norm_(ref, max_norm);
      EXPECT_NEAR(fo.clipGradNorm(max_norm), ref_norm, 1e-4 * ref_norm) << "step " << s;
      ref_opt->step();
      fo.step();
      for (size_t i = 0; i < ref.size(); ++i)
        EXPECT_LT((ref[i] - flat[i]).abs().max().item<double>(), 1e-6) << (sgd ? "SGD" : "AdamW") << " step " << s << " tensor " << i;
    }
    // The states a checkpoint saves are the flat moments: equal to torch::optim's own.
    for (size_t i = 0; i < ref.size(); ++i) {
      const auto key_ref = c10::guts::to_string(ref[i].unsafeGetTensorImpl()), key_flat = c10::guts::to_string(flat[i].unsafeGetTensorImpl());
      if (sgd) {
        const auto& a = static_cast<torch::optim::SGDParamState&>(*ref_opt->state().at(key_ref));
        const auto& b = static_cast<torch::optim::SGDParamState&>(*flat_opt->state().at(key_flat));
        EXPECT_LT((a.momentum_buffer() - b.momentum_buffer()).abs().max().item<double>(), 1e-6);
      } else {
        const auto& a = static_cast<torch::optim::AdamWParamState&>(*ref_opt->state().at(key_ref));
        const auto& b = static_cast<torch::optim::AdamWParamState&>(*flat_opt->state().at(key_flat));
        EXPECT_EQ(a.step(), b.step());
        EXPECT_LT((a.exp_avg() - b.exp_avg()).abs().max().item<double>(), 1e-6);
        EXPECT_LT((a.exp_avg_sq() - b.exp_avg_sq()).abs().max().item<double>(), 1e-6);
      }
    }
  }
}

// The training loop on flat buffers against torch::optim per tensor: the same first loss, epochs close (the
// gradient norm is summed in another order, which the assigner's near-ties can amplify), and a per-tensor
// run's last.pt (today's checkpoints) resumes on flat buffers, ending near the per-tensor run it continues.
TEST(FlatParams, TrainingMatchesPerTensorAndResumesItsCheckpoints) {
  const fs::path dir = tempDir("flat");
  const auto per = train(smallConfig(dir, {"epochs=3", "epoch_images=8", "name=per", "flat_params=false", "calib_images=0"})).take();
  const auto flat = train(smallConfig(dir, {"epochs=3", "epoch_images=8", "name=flat", "flat_params=true", "calib_images=0"})).take();
  ASSERT_EQ(per.epoch_losses.size(), 3u);
  ASSERT_EQ(flat.epoch_losses.size(), 3u);
  EXPECT_EQ(flat.first_loss, per.first_loss);
  for (size_t e = 0; e < 3; ++e) EXPECT_NEAR(flat.epoch_losses[e], per.epoch_losses[e], 0.02 * std::abs(per.epoch_losses[e])) << "epoch " << e + 1;
  // The files do not grow: each tensor is written with a storage of its own, not its whole flat buffer.
  for (const char* f : {"weights/init.pt", "weights/last.pt", "weights/best.pt"})
    EXPECT_LT(fs::file_size(fs::path(flat.run_dir) / f), 1.02 * fs::file_size(fs::path(per.run_dir) / f)) << f;
  const auto part = train(smallConfig(dir, {"epochs=3", "epoch_images=8", "name=part", "flat_params=false", "calib_images=0", "time=0.0001"})).take();
  ASSERT_EQ(part.epoch_losses.size(), 1u);
  const TrainResult resumed =
      resumeTraining((fs::path(part.run_dir) / "weights" / "last.pt").string(), {"flat_params=true", "time=0"}).take();
  ASSERT_EQ(resumed.epoch_losses.size(), 2u);
  for (size_t e = 0; e < 2; ++e)
    EXPECT_NEAR(resumed.epoch_losses[e], per.epoch_losses[e + 1], 0.02 * std::abs(per.epoch_losses[e + 1])) << "epoch " << e + 2;
}

// The pipelined stream (reader, network, writer on three threads) gives the same JSON lines, in frame order, as
// one thread frame by frame; a live source faster than the network drops frames (each counted once, the rest
// processed) and keeps every pose within about two network passes of its frame. With idle_io the reader of a
// file and the writer run under SCHED_IDLE, a camera's reader and the network's thread at the normal policy.
TEST(Stream, PipelinedEqualsSequentialAndALiveSourceDropsFrames) {
  const fs::path dir = tempDir("stream");
  const auto r = train(smallConfig(dir, {"epochs=1", "epoch_images=4", "val_images=0", "calib_images=0", "name=stream"})).take();
  LoadedNet net = loadNet((fs::path(r.run_dir) / "weights" / "last.pt").string()).take();
  const auto cam = geometry::PinholeCamera::fromIntrinsics(143.1, 143.4, 80.1, 60.0, 160, 120);
  std::vector<cv::Mat> frames;
  for (int i = 0; i < 12; ++i) {
    cv::Mat bgr(120, 160, CV_8UC3);
    cv::theRNG().state = 100 + i;
    cv::randu(bgr, cv::Scalar::all(0), cv::Scalar::all(256));
    frames.push_back(bgr);
  }
  InferOptions io;
  io.decode.conf = 0;  // every candidate up to max_det: many poses to compare
  std::set<int> reader_policy, writer_policy;  // sched_getscheduler on the thread that reads, and that writes
  auto fileSource = [&] {
    auto k = std::make_shared<size_t>(0);
    FrameSource src;
    src.read = [&frames, &reader_policy, k](cv::Mat& f) {
      reader_policy.insert(::sched_getscheduler(0));
      if (*k >= frames.size()) return false;
      f = frames[(*k)++].clone();
      return true;
    };
    return src;
  };
  auto lines = [&](bool pipeline) {
    StreamOptions so;
    so.pipeline = pipeline;
    so.idle_io = pipeline;  // the poses may not depend on it either
    so.jsonl_out = (dir / (pipeline ? "piped.jsonl" : "sequential.jsonl")).string();
    so.video_out = (dir / (pipeline ? "piped.avi" : "sequential.avi")).string();
    std::vector<std::int64_t> order;
    reader_policy.clear();
    writer_policy.clear();
    const auto n = predictFrames(net, fileSource(), "frames", cam, io, so, [&](const StreamFrame& f) {
                     order.push_back(f.index);
                     writer_policy.insert(::sched_getscheduler(0));
                   }).take();
    const std::set<int> expected_policy{pipeline ? SCHED_IDLE : SCHED_OTHER};
    EXPECT_EQ(reader_policy, expected_policy) << (pipeline ? "pipelined" : "sequential") << " reader";
    EXPECT_EQ(writer_policy, expected_policy) << (pipeline ? "pipelined" : "sequential") << " writer";
    EXPECT_EQ(n, 12);
    std::vector<std::int64_t> expected(12);
    std::iota(expected.begin(), expected.end(), 0);
    EXPECT_EQ(order, expected) << "callbacks in frame order";
    EXPECT_TRUE(fs::exists(so.video_out));
    std::ifstream in(so.jsonl_out);
    std::vector<std::string> out;
    for (std::string line; std::getline(in, line);) out.push_back(line);
    return out;
  };
  const auto seq = lines(false), piped = lines(true);
  EXPECT_EQ(::sched_getscheduler(0), SCHED_OTHER) << "the caller, which runs the network, keeps its policy";
  ASSERT_EQ(seq.size(), 12u);
  ASSERT_EQ(piped.size(), 12u);
  for (size_t i = 0; i < seq.size(); ++i) {
    // time_s differs from run to run; the poses may not.
    const auto a = nlohmann::json::parse(seq[i]), b = nlohmann::json::parse(piped[i]);
    EXPECT_EQ(a["frame"], b["frame"]);
    ASSERT_EQ(a["poses"].size(), b["poses"].size()) << "frame " << i;
    ASSERT_FALSE(a["poses"].empty());
    for (size_t k = 0; k < a["poses"].size(); ++k) {
      EXPECT_NEAR(a["poses"][k]["score"].get<double>(), b["poses"][k]["score"].get<double>(), 1e-6);
      for (int e = 0; e < 3; ++e) EXPECT_NEAR(a["poses"][k]["t_m2c"][e].get<double>(), b["poses"][k]["t_m2c"][e].get<double>(), 1e-6);
      for (int e = 0; e < 9; ++e) EXPECT_NEAR(a["poses"][k]["R_m2c"][e].get<double>(), b["poses"][k]["R_m2c"][e].get<double>(), 1e-6);
    }
  }
  // A fake camera: a new frame every millisecond, far faster than the network.
  auto produced = std::make_shared<std::int64_t>(0);
  FrameSource cam_src;
  cam_src.live = true;
  std::set<int> camera_policy;
  cam_src.read = [&frames, produced, &camera_policy](cv::Mat& f) {
    camera_policy.insert(::sched_getscheduler(0));
    if (*produced >= 300) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    f = frames[static_cast<size_t>((*produced)++) % frames.size()].clone();
    return true;
  };
  StreamOptions live;
  live.idle_io = true;  // a camera's reader stays at the normal policy even so
  std::int64_t dropped = 0;
  std::vector<double> latency, network;
  const auto n = predictFrames(net, cam_src, "camera", cam, io, live, [&](const StreamFrame& f) {
                   dropped += f.dropped;
                   latency.push_back(f.latency);
                   network.push_back(f.seconds);
                 }).take();
  EXPECT_GT(dropped, 0);
  EXPECT_EQ(n + dropped, *produced) << "every frame processed or counted as dropped";
  EXPECT_EQ(camera_policy, std::set<int>{SCHED_OTHER}) << "a camera's frame is read the moment it arrives";
  std::sort(latency.begin(), latency.end());
  std::sort(network.begin(), network.end());
  // A queue would hold every frame the network could not take: 300 frames at 1 ms against passes of ~10 ms, so
  // the last would wait seconds. Without one a frame waits at most for the pass before its own. The bound is in
  // network passes as this run measured them (p90, which follows the machine's load) plus 50 ms of scheduling:
  // far below any queue, and not a speed target (those live in `yk6d bench predict`).
  const double net_p90 = network[network.size() * 9 / 10];
  EXPECT_LT(latency[latency.size() * 9 / 10], 4.0 * net_p90 + 0.05) << "latency stays about one frame: no queue builds up";
}

// A camera a little faster than the network: each time the network frees up, the newest frame is some part of a
// period old. With StreamOptions::fresh (the default) one over half a period old waits for its successor, so the
// frames run are at most about half a period old; the newest-at-once policy runs them at up to a whole period.
TEST(Stream, ACameraFrameOverHalfAPeriodOldWaitsForTheNext) {
  const fs::path dir = tempDir("fresh");
  const auto r = train(smallConfig(dir, {"epochs=1", "epoch_images=4", "val_images=0", "calib_images=0", "name=fresh"})).take();
  LoadedNet net = loadNet((fs::path(r.run_dir) / "weights" / "last.pt").string()).take();
  const auto cam = geometry::PinholeCamera::fromIntrinsics(143.1, 143.4, 80.1, 60.0, 160, 120);
  cv::Mat bgr(120, 160, CV_8UC3);
  cv::theRNG().state = 7;
  cv::randu(bgr, cv::Scalar::all(0), cv::Scalar::all(256));
  InferOptions io;
  io.imgsz = 640;  // a pass long enough that scheduling is small beside the camera's period, set from it
  // The pass as this machine runs it now: the median of a few frames from a file.
  std::vector<double> pass;
  {
    auto k = std::make_shared<int>(0);
    FrameSource file;
    file.read = [&bgr, k](cv::Mat& f) {
      if ((*k)++ >= 7) return false;
      f = bgr.clone();
      return true;
    };
    predictFrames(net, file, "warm-up", cam, io, StreamOptions{}, [&](const StreamFrame& f) { pass.push_back(f.seconds); }).take();
  }
  std::sort(pass.begin(), pass.end());
  const double period = 0.7 * pass[pass.size() / 2];  // s; frames come faster than passes
  auto ages = [&](bool fresh) {  // s from each frame's arrival to the start of its pass, sorted
    auto produced = std::make_shared<int>(0);
    const auto t0 = std::chrono::steady_clock::now();
    FrameSource camera;
    camera.live = true;
    camera.read = [&bgr, produced, t0, period](cv::Mat& f) {
      if (*produced >= 40) return false;
      ++*produced;
      std::this_thread::sleep_until(t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(*produced * period)));
      f = bgr.clone();
      return true;
    };
    StreamOptions so;
    so.fresh = fresh;
    std::vector<double> out;
    predictFrames(net, camera, "camera", cam, io, so, [&](const StreamFrame& f) { out.push_back(f.latency - f.seconds); }).take();
    std::sort(out.begin(), out.end());
    return out;
  };
  const auto fresh = ages(true);
  ASSERT_GE(fresh.size(), 10u);
  const double p90 = fresh[fresh.size() * 9 / 10];
  // Without the policy (fresh = false) the same camera gave a p90 of 31-32 ms for a 35 ms period, over this bound
  // (2026-12-25, these 2 cores); with it, 15 ms.
  EXPECT_LT(p90, 0.75 * period + 0.002) << "period " << period << " s: frames run at most about half a period old";
}

// OpenBLAS's own pool spins after each GEMM and takes a core from LibTorch's OpenMP team: yk6d puts OpenBLAS on
// its caller's thread, unless the user set OPENBLAS_NUM_THREADS, whose value then stands.
TEST(Threads, OpenBlasRunsOnItsCallersThread) {
  using GetThreads = int (*)();
  auto* get = reinterpret_cast<GetThreads>(::dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
  if (!get) GTEST_SKIP() << "LibTorch's BLAS here is not OpenBLAS";
  if (std::getenv("OPENBLAS_NUM_THREADS")) {
    EXPECT_FALSE(keepBlasOnCallingThread()) << "the user's value stands";
    return;
  }
  ::setenv("OPENBLAS_NUM_THREADS", "2", /*overwrite=*/1);
  EXPECT_FALSE(keepBlasOnCallingThread());
  ::unsetenv("OPENBLAS_NUM_THREADS");
  EXPECT_TRUE(keepBlasOnCallingThread());
  EXPECT_EQ(get(), 1);
}

// Defaults are written twice, in the struct and in the bundled YAML that every run loads first: they must agree,
// key by key, or a program that fills TrainConfig{} by hand trains something else than `yk6d train`.
TEST(Config, TrainConfigDefaultsEqualTheBundledYaml) {
  const std::string from_struct = TrainConfig{}.yaml(), from_yaml = loadTrainConfig("", {}).take().yaml();
  std::istringstream a(from_struct), b(from_yaml);
  std::string la, lb;
  int line = 0;
  while (std::getline(a, la) && std::getline(b, lb)) {
    ++line;
    EXPECT_EQ(la, lb) << "line " << line;
  }
  EXPECT_EQ(from_struct.size(), from_yaml.size());
}

// Both key sets go through one engine (core/config_fields.hpp): an unknown key, a bad scalar and a generator key
// given to training are each one line naming where it was written and the key; both write their keys back in
// their bundled YAML's order.
TEST(Config, OneEngineNamesTheFileAndTheKey) {
  const fs::path dir = tempDir("engine");
  auto errorOf = [](const auto& r) { return r.ok() ? std::string("(no error)") : r.error(); };
  auto expectNames = [](const std::string& e, const std::vector<std::string>& parts) {
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
    for (const auto& p : parts) EXPECT_NE(e.find(p), std::string::npos) << "'" << p << "' not in: " << e;
  };
  const std::string unknown = (dir / "unknown.yaml").string(), bad = (dir / "bad.yaml").string(), gen = (dir / "gen.yaml").string(),
                    gen_bad = (dir / "gen_bad.yaml").string();
  std::ofstream(unknown) << "imgsz: 256\ncolour: red\n";
  std::ofstream(bad) << "batch: many\n";
  std::ofstream(gen) << "gen: [width=320, colour=red]\n";
  std::ofstream(gen_bad) << "width: wide\n";
  expectNames(errorOf(loadTrainConfig(unknown, {})), {unknown, "unknown key 'colour'", "configs/train.yaml"});
  expectNames(errorOf(loadTrainConfig(bad, {})), {bad, "batch", "'many' is not an integer"});
  expectNames(errorOf(loadTrainConfig("", {"epochs=2.5"})), {"override 'epochs=2.5'", "epochs", "not an integer"});
  expectNames(errorOf(loadTrainConfig("", {"optimizer=Lion"})), {"optimizer", "AdamW or SGD", "Lion"});
  expectNames(errorOf(generator::loadConfig(gen_bad, {})), {gen_bad, "width", "'wide' is not an integer"});
  expectNames(errorOf(generator::loadConfig("", {"width=wide"})), {"command line", "width", "'wide' is not an integer"});
  // A generator key in a training YAML's gen: list, and one on the command line: the generator names where each was written.
  const TrainConfig from_file = loadTrainConfig(gen, {}).take();
  expectNames(errorOf(generator::loadConfig(from_file.generate, from_file.gen_overrides, from_file.gen_origins)),
              {gen, "unknown key 'colour'", "configs/generate.yaml"});
  const TrainConfig from_cli = loadTrainConfig("", {"gen.height=oops"}).take();
  expectNames(errorOf(generator::loadConfig(from_cli.generate, from_cli.gen_overrides, from_cli.gen_origins)),
              {"command line (gen.height)", "height", "'oops' is not an integer"});
  // Lists read the same from YAML and from the command line's comma form.
  EXPECT_EQ(loadTrainConfig("", {"objects=[3, 5]"}).take().objects, (std::vector<int>{3, 5}));
  EXPECT_EQ(loadTrainConfig("", {"objects=3,5"}).take().objects, (std::vector<int>{3, 5}));
  // Written back in the bundled files' key order.
  auto keysOf = [](const std::string& yaml) {
    std::vector<std::string> keys;
    std::istringstream in(yaml);
    for (std::string line; std::getline(in, line);)
      if (!line.empty() && line[0] != '#' && line[0] != ' ' && line[0] != '-' && line.find(':') != std::string::npos) keys.push_back(line.substr(0, line.find(':')));
    return keys;
  };
  auto fileText = [](const std::string& path) {
    std::ifstream in(path);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  };
  const std::string configs = std::string(YK6D_ASSETS_DIR) + "/../configs/";
  EXPECT_EQ(keysOf(generator::toYaml(generator::GeneratorConfig{})), keysOf(fileText(configs + "generate.yaml")));
  EXPECT_EQ(keysOf(TrainConfig{}.yaml()), keysOf(fileText(configs + "train.yaml")));
}
