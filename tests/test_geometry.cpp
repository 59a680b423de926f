// Pose maths against independent references: OpenCV (projectPoints, Rodrigues, resize, copyMakeBorder,
// getRotationMatrix2D), brute-force searches, and hand-computed cases.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>
#include <string>
#include <type_traits>
#include <vector>

#include "yk6d/geometry/geometry.hpp"

namespace g = yk6d::geometry;

namespace {

constexpr double kPi = 3.14159265358979323846;

class Rng {
 public:
  explicit Rng(unsigned seed) : gen_(seed) {}
  double uniform(double a, double b) { return std::uniform_real_distribution<double>(a, b)(gen_); }
  double normal(double sigma = 1.0) { return std::normal_distribution<double>(0.0, sigma)(gen_); }
  int integer(int a, int b) { return std::uniform_int_distribution<int>(a, b)(gen_); }
  Eigen::Vector3d normal3(double sigma = 1.0) { return {normal(sigma), normal(sigma), normal(sigma)}; }
  Eigen::Vector3d unitVector() {
    Eigen::Vector3d v;
    do v = normal3(); while (v.norm() < 1e-3);
    return v.normalized();
  }
  // Rotation vector with a uniformly drawn direction and an angle in [0, max_angle).
  cv::Vec3d rvec(double max_angle = kPi) {
    const Eigen::Vector3d a = unitVector() * uniform(0.0, max_angle);
    return {a.x(), a.y(), a.z()};
  }

 private:
  std::mt19937 gen_;
};

Eigen::Matrix3d toEigen(const cv::Matx33d& m) {
  Eigen::Matrix3d e;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) e(r, c) = m(r, c);
  return e;
}

cv::Matx33d toCv(const Eigen::Matrix3d& e) {
  cv::Matx33d m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = e(r, c);
  return m;
}

// Independent rotation: OpenCV's Rodrigues formula.
Eigen::Matrix3d cvRotation(const cv::Vec3d& rvec) {
  cv::Matx33d R;
  cv::Rodrigues(rvec, R);
  return toEigen(R);
}

double cvAngle(const Eigen::Matrix3d& R) {
  cv::Vec3d rvec;
  cv::Rodrigues(toCv(R), rvec);
  return cv::norm(rvec);
}

Eigen::Matrix3d randomRotation(Rng& rng) { return cvRotation(rng.rvec()); }

g::Pose randomPose(Rng& rng, double zmin = 0.5, double zmax = 3.0) {
  g::Pose p;
  p.R_m2c = randomRotation(rng);
  p.t_m2c = Eigen::Vector3d(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(zmin, zmax));
  return p;
}

g::PinholeCamera randomCamera(Rng& rng, int width, int height, double skew = 0.0) {
  const double fx = rng.uniform(300.0, 1500.0);
  double fy = fx * rng.uniform(0.7, 1.3);
  if (std::abs(fy - fx) < 1.0) fy = fx + 5.0;  // fx != fy
  // Principal point well off the image centre.
  const double cx = width * rng.uniform(0.2, 0.8) + 13.37;
  const double cy = height * rng.uniform(0.2, 0.8) - 7.21;
  return g::PinholeCamera::fromIntrinsics(fx, fy, cx, cy, width, height, skew);
}

std::vector<Eigen::Vector3d> randomCloud(Rng& rng, int n, double half = 0.1) {
  std::vector<Eigen::Vector3d> pts(n);
  for (auto& p : pts) p = Eigen::Vector3d(rng.uniform(-half, half), rng.uniform(-half, half), rng.uniform(-half, half));
  return pts;
}

// ADD-S by brute force: mean over GT-posed points of the distance to the nearest estimated-posed point.
double bruteAddS(const std::vector<Eigen::Vector3d>& pts, const g::Pose& est, const g::Pose& gt) {
  double sum = 0.0;
  for (const auto& p : pts) {
    const Eigen::Vector3d q = gt.R_m2c * p + gt.t_m2c;
    double best = std::numeric_limits<double>::infinity();
    for (const auto& x : pts) best = std::min(best, (est.R_m2c * x + est.t_m2c - q).norm());
    sum += best;
  }
  return sum / static_cast<double>(pts.size());
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------
// Projection vs cv::projectPoints
// ---------------------------------------------------------------------------------------------------------

TEST(Projection, MatchesOpenCvProjectPointsInCameraFrame) {
  Rng rng(11);
  for (int trial = 0; trial < 200; ++trial) {
    const g::PinholeCamera cam = randomCamera(rng, 1280, 960);
    ASSERT_NE(cam.fx(), cam.fy());
    const cv::Matx33d K(cam.fx(), 0, cam.cx(), 0, cam.fy(), cam.cy(), 0, 0, 1);
    std::vector<cv::Point3d> obj;
    for (int i = 0; i < 20; ++i)
      obj.emplace_back(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(0.2, 5.0));
    std::vector<cv::Point2d> img;
    cv::projectPoints(obj, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, cv::noArray(), img);
    for (size_t i = 0; i < obj.size(); ++i) {
      const Eigen::Vector2d uv = cam.project({obj[i].x, obj[i].y, obj[i].z});
      EXPECT_NEAR(uv.x(), img[i].x, 1e-9);
      EXPECT_NEAR(uv.y(), img[i].y, 1e-9);
    }
  }
}

TEST(Projection, MatchesOpenCvProjectPointsThroughPose) {
  Rng rng(12);
  for (int trial = 0; trial < 200; ++trial) {
    const g::PinholeCamera cam = randomCamera(rng, 640, 480);
    const cv::Matx33d K(cam.fx(), 0, cam.cx(), 0, cam.fy(), cam.cy(), 0, 0, 1);
    const cv::Vec3d rvec = rng.rvec();
    const cv::Vec3d tvec(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(0.6, 3.0));
    g::Pose pose;
    pose.R_m2c = cvRotation(rvec);
    pose.t_m2c = Eigen::Vector3d(tvec[0], tvec[1], tvec[2]);
    std::vector<cv::Point3d> obj;
    std::vector<Eigen::Vector3d> pts;
    for (int i = 0; i < 20; ++i) {
      pts.emplace_back(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2));
      obj.emplace_back(pts.back().x(), pts.back().y(), pts.back().z());
    }
    std::vector<cv::Point2d> img;
    cv::projectPoints(obj, rvec, tvec, K, cv::noArray(), img);
    const std::vector<Eigen::Vector3d> cam_pts = pose.apply(pts);
    for (size_t i = 0; i < obj.size(); ++i) {
      const Eigen::Vector2d uv = cam.project(pose.apply(pts[i]));
      EXPECT_NEAR(uv.x(), img[i].x, 1e-9);
      EXPECT_NEAR(uv.y(), img[i].y, 1e-9);
      const Eigen::Vector2d uv2 = cam.project(cam_pts[i]);  // vector overload of Pose::apply
      EXPECT_NEAR(uv2.x(), img[i].x, 1e-9);
      EXPECT_NEAR(uv2.y(), img[i].y, 1e-9);
    }
    // The keypoint path (box corners + origin) agrees with OpenCV too.
    g::Box3 box;
    box.min = Eigen::Vector3d(-0.05, -0.12, -0.03);
    box.max = Eigen::Vector3d(0.07, 0.02, 0.09);
    const g::Keypoints3 kps = g::modelKeypoints(box);
    std::vector<cv::Point3d> kobj;
    for (const auto& k : kps) kobj.emplace_back(k.x(), k.y(), k.z());
    std::vector<cv::Point2d> kimg;
    cv::projectPoints(kobj, rvec, tvec, K, cv::noArray(), kimg);
    const g::Keypoints2 kuv = g::projectKeypoints(kps, pose, cam);
    for (int i = 0; i < g::kNumKeypoints; ++i) {
      EXPECT_NEAR(kuv[i].x(), kimg[i].x, 1e-9);
      EXPECT_NEAR(kuv[i].y(), kimg[i].y, 1e-9);
    }
  }
}

TEST(Projection, SkewHandComputed) {
  // u = fx X/Z + s Y/Z + cx, v = fy Y/Z + cy  (conventions.hpp)
  const auto cam = g::PinholeCamera::fromIntrinsics(500.0, 400.0, 320.0, 240.0, 640, 480, 2.0);
  const Eigen::Vector2d uv = cam.project({0.2, -0.1, 2.0});
  EXPECT_NEAR(uv.x(), 500.0 * 0.1 + 2.0 * -0.05 + 320.0, 1e-12);  // 369.9
  EXPECT_NEAR(uv.y(), 400.0 * -0.05 + 240.0, 1e-12);               // 220
}

// ---------------------------------------------------------------------------------------------------------
// Rotations vs cv::Rodrigues
// ---------------------------------------------------------------------------------------------------------

TEST(Rotation, AxisAngleMatchesRodrigues) {
  Rng rng(21);
  for (int trial = 0; trial < 500; ++trial) {
    const Eigen::Vector3d unit = rng.unitVector();
    const double angle = rng.uniform(-2.0 * kPi, 2.0 * kPi);
    const Eigen::Vector3d axis = unit * rng.uniform(0.05, 20.0);  // need not be unit
    const Eigen::Vector3d rv = unit * angle;
    const Eigen::Matrix3d ref = cvRotation(cv::Vec3d(rv.x(), rv.y(), rv.z()));
    const Eigen::Matrix3d R = g::rotationFromAxisAngle<double>(axis, angle);
    EXPECT_LT((R - ref).cwiseAbs().maxCoeff(), 1e-12) << "trial " << trial;
  }
  EXPECT_EQ(g::rotationFromAxisAngle<double>(Eigen::Vector3d::Zero(), 1.0), Eigen::Matrix3d::Identity());
}

TEST(Rotation, RotZMatchesRodrigues) {
  Rng rng(22);
  for (int trial = 0; trial < 100; ++trial) {
    const double theta = rng.uniform(-kPi, kPi);
    EXPECT_LT((g::rotZ(theta) - cvRotation(cv::Vec3d(0, 0, theta))).cwiseAbs().maxCoeff(), 1e-14);
  }
}

TEST(Rotation, GeodesicAngleMatchesRodriguesAngle) {
  Rng rng(23);
  for (int trial = 0; trial < 500; ++trial) {
    const Eigen::Matrix3d Ra = randomRotation(rng);
    const Eigen::Matrix3d Rb = randomRotation(rng);
    const double ref = cvAngle(Ra.transpose() * Rb);
    const double a = g::geodesicAngle<double>(Ra, Rb);
    EXPECT_NEAR(a, ref, 1e-8) << "trial " << trial;
    EXPECT_GE(a, 0.0);
    EXPECT_LE(a, kPi);
    EXPECT_NEAR(g::geodesicAngle<double>(Rb, Ra), a, 1e-15);  // symmetric
  }
}

TEST(Rotation, GeodesicAngleRecoversKnownRelativeAngle) {
  Rng rng(24);
  for (int trial = 0; trial < 500; ++trial) {
    const Eigen::Matrix3d Ra = randomRotation(rng);
    const double theta = rng.uniform(0.0, kPi);
    const Eigen::Vector3d rv = rng.unitVector() * theta;
    const Eigen::Matrix3d Rb = Ra * cvRotation(cv::Vec3d(rv.x(), rv.y(), rv.z()));
    EXPECT_NEAR(g::geodesicAngle<double>(Ra, Rb), theta, 1e-12);
    EXPECT_NEAR(g::geodesicAngle<double>(Rb, Ra), theta, 1e-12);
    EXPECT_NEAR(g::geodesicAngle<double>(Rb, Ra), g::geodesicAngle<double>(Ra, Rb), 1e-15);
  }
}

TEST(Rotation, GeodesicAngleNearZero) {
  Rng rng(25);
  for (double theta : {0.0, 1e-12, 1e-10, 1e-9, 1e-7, 1e-5, 1e-3}) {
    for (int trial = 0; trial < 50; ++trial) {
      const Eigen::Matrix3d Ra = randomRotation(rng);
      const Eigen::Vector3d rv = rng.unitVector() * theta;
      const Eigen::Matrix3d Rb = Ra * cvRotation(cv::Vec3d(rv.x(), rv.y(), rv.z()));
      // acos((tr - 1) / 2) would give 0 for theta = 1e-9 (error 1e-9); atan2 keeps ~1e-16 absolute.
      EXPECT_NEAR(g::geodesicAngle<double>(Ra, Rb), theta, 1e-14) << "theta " << theta;
      EXPECT_NEAR(g::geodesicAngle<double>(Rb, Ra), theta, 1e-14) << "theta " << theta;
    }
  }
  EXPECT_EQ(g::geodesicAngle<double>(Eigen::Matrix3d::Identity(), Eigen::Matrix3d::Identity()), 0.0);
}

TEST(Rotation, GeodesicAngleNearPi) {
  Rng rng(26);
  for (double delta : {0.0, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3}) {
    const double theta = kPi - delta;
    for (int trial = 0; trial < 50; ++trial) {
      const Eigen::Matrix3d Ra = randomRotation(rng);
      const Eigen::Vector3d rv = rng.unitVector() * theta;
      const Eigen::Matrix3d Rb = Ra * cvRotation(cv::Vec3d(rv.x(), rv.y(), rv.z()));
      const double a = g::geodesicAngle<double>(Ra, Rb);
      EXPECT_NEAR(a, theta, 1e-14) << "delta " << delta;
      EXPECT_LE(a, kPi);
      EXPECT_NEAR(g::geodesicAngle<double>(Rb, Ra), a, 1e-15);
    }
  }
  // Exactly pi about each axis (a diagonal matrix, no skew part at all).
  EXPECT_NEAR(g::geodesicAngle<double>(Eigen::Matrix3d::Identity(), Eigen::Vector3d(1, -1, -1).asDiagonal()), kPi, 1e-15);
  EXPECT_NEAR(g::geodesicAngle<double>(Eigen::Matrix3d::Identity(), Eigen::Vector3d(-1, -1, 1).asDiagonal()), kPi, 1e-15);
}

TEST(Rotation, GeodesicAngleFloat) {
  Rng rng(27);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Matrix3d Ra = randomRotation(rng);
    const double theta = rng.uniform(0.0, kPi);
    const Eigen::Vector3d rv = rng.unitVector() * theta;
    const Eigen::Matrix3d Rb = Ra * cvRotation(cv::Vec3d(rv.x(), rv.y(), rv.z()));
    const float a = g::geodesicAngle<float>(Ra.cast<float>(), Rb.cast<float>());
    EXPECT_NEAR(a, theta, 2e-6);
  }
}

// ---------------------------------------------------------------------------------------------------------
// makeRotationMatrix (SVD projection onto SO(3)), float and double
// ---------------------------------------------------------------------------------------------------------

namespace {

// Frobenius distance, always evaluated in double.
double frob(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) { return (a - b).norm(); }

// True when no rotation among many random ones and many small perturbations of Q is closer to M than Q by
// more than tol. Q and M are in double; Q is the candidate nearest rotation.
bool noRotationCloser(const Eigen::Matrix3d& M, const Eigen::Matrix3d& Q, Rng& rng, double tol,
                      std::string* why = nullptr) {
  const double dq = frob(M, Q);
  auto closer = [&](const Eigen::Matrix3d& R, const char* what) {
    const double d = frob(M, R);
    if (d < dq - tol) {
      if (why) *why = std::string(what) + ": " + std::to_string(d) + " < " + std::to_string(dq);
      return true;
    }
    return false;
  };
  for (int k = 0; k < 300; ++k)
    if (closer(randomRotation(rng), "random rotation")) return false;
  for (double eps : {0.3, 0.1, 0.03, 0.01}) {
    for (int k = 0; k < 40; ++k) {
      const Eigen::Vector3d axis = k < 6 ? Eigen::Vector3d(Eigen::Vector3d::Unit(k % 3) * (k < 3 ? 1.0 : -1.0))
                                         : rng.unitVector();
      const Eigen::Vector3d rv = axis * eps;
      const Eigen::Matrix3d E = cvRotation(cv::Vec3d(rv.x(), rv.y(), rv.z()));
      if (closer(Q * E, "right perturbation") || closer(E * Q, "left perturbation")) return false;
    }
  }
  return true;
}

// Nearest rotation by the polar decomposition M (M^T M)^-1/2, valid when det(M) > 0.
Eigen::Matrix3d polarRotation(const Eigen::Matrix3d& M) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(M.transpose() * M);
  return M * es.operatorInverseSqrt();
}

// Gram-Schmidt orthonormalisation: a rotation, but not the nearest one. Used to show the check has teeth.
Eigen::Matrix3d gramSchmidt(const Eigen::Matrix3d& M) {
  Eigen::Matrix3d Q;
  Q.col(0) = M.col(0).normalized();
  Q.col(1) = (M.col(1) - Q.col(0).dot(M.col(1)) * Q.col(0)).normalized();
  Q.col(2) = Q.col(0).cross(Q.col(1));
  return Q;
}

}  // namespace

template <typename S>
class MakeRotationMatrix : public ::testing::Test {
 protected:
  using Scalar = S;
  static constexpr bool kFloat = std::is_same<S, float>::value;
  static double orthoTol() { return kFloat ? 3e-6 : 1e-13; }
  static double distTol() { return kFloat ? 2e-5 : 1e-12; }
  static Eigen::Matrix3d project(const Eigen::Matrix3d& M_in, Eigen::Matrix3d* M_used) {
    const g::Mat3<S> M = M_in.cast<S>();
    *M_used = M.template cast<double>();  // what the function really saw
    return g::makeRotationMatrix<S>(M).template cast<double>();
  }
  static void expectRotation(const Eigen::Matrix3d& Q) {
    EXPECT_LT((Q.transpose() * Q - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), orthoTol());
    EXPECT_NEAR(Q.determinant(), 1.0, orthoTol());
  }
};

using Scalars = ::testing::Types<float, double>;
TYPED_TEST_SUITE(MakeRotationMatrix, Scalars);

TYPED_TEST(MakeRotationMatrix, NoisyRotationGivesNearestRotation) {
  Rng rng(31);
  int polar_checked = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const double sigma = trial < 100 ? 0.05 : 0.4;
    const Eigen::Matrix3d R = randomRotation(rng);
    Eigen::Matrix3d noise;
    for (int i = 0; i < 9; ++i) noise(i) = rng.normal(sigma);
    Eigen::Matrix3d M;
    const Eigen::Matrix3d Q = TestFixture::project(R + noise, &M);
    TestFixture::expectRotation(Q);
    std::string why;
    EXPECT_TRUE(noRotationCloser(M, Q, rng, TestFixture::distTol(), &why)) << "trial " << trial << " " << why;
    if (M.determinant() > 1e-3) {
      EXPECT_LT((Q - polarRotation(M)).cwiseAbs().maxCoeff(), TestFixture::kFloat ? 2e-5 : 1e-11) << "trial " << trial;
      ++polar_checked;
    }
  }
  EXPECT_GT(polar_checked, 150);
}

TYPED_TEST(MakeRotationMatrix, ArbitraryMatrixGivesNearestRotation) {
  Rng rng(32);
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::Matrix3d A;
    for (int i = 0; i < 9; ++i) A(i) = rng.normal(1.0);
    Eigen::Matrix3d M;
    const Eigen::Matrix3d Q = TestFixture::project(A, &M);
    TestFixture::expectRotation(Q);
    std::string why;
    EXPECT_TRUE(noRotationCloser(M, Q, rng, TestFixture::distTol(), &why)) << "trial " << trial << " " << why;
  }
}

TYPED_TEST(MakeRotationMatrix, ReflectionGivesProperRotation) {
  Rng rng(33);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Matrix3d R = randomRotation(rng);
    Eigen::Matrix3d refl = R * Eigen::Vector3d(1, 1, -1).asDiagonal();  // det -1
    if (trial % 2) {
      Eigen::Matrix3d noise;
      for (int i = 0; i < 9; ++i) noise(i) = rng.normal(0.1);
      refl += noise;
    }
    Eigen::Matrix3d M;
    const Eigen::Matrix3d Q = TestFixture::project(refl, &M);
    TestFixture::expectRotation(Q);  // det +1 although det(M) < 0
    std::string why;
    EXPECT_TRUE(noRotationCloser(M, Q, rng, TestFixture::distTol(), &why)) << "trial " << trial << " " << why;
    if (trial % 2 == 0) {
      // Exact reflection: every singular value is 1; flipping one axis costs exactly 2 in Frobenius norm.
      EXPECT_NEAR(frob(M, Q), 2.0, TestFixture::kFloat ? 1e-5 : 1e-12);
    }
  }
  // -R is a reflection too.
  const Eigen::Matrix3d R = randomRotation(rng);
  Eigen::Matrix3d M;
  const Eigen::Matrix3d Q = TestFixture::project(-R, &M);
  TestFixture::expectRotation(Q);
  EXPECT_NEAR(frob(M, Q), 2.0, TestFixture::kFloat ? 1e-5 : 1e-12);
}

TYPED_TEST(MakeRotationMatrix, HandComputedReflection) {
  // diag(3, 2, -1): U V^T = diag(1, 1, -1) has det -1; flipping the smallest singular value's axis gives I,
  // at squared distance 4 + 1 + 4 = 9 (diag(1, -1, -1) would cost 13, diag(-1, 1, -1) 17).
  Eigen::Matrix3d M;
  const Eigen::Matrix3d Q = TestFixture::project(Eigen::Vector3d(3, 2, -1).asDiagonal(), &M);
  EXPECT_LT((Q - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), TestFixture::kFloat ? 1e-6 : 1e-14);
}

TYPED_TEST(MakeRotationMatrix, ExactAndScaledRotationsAreFixed) {
  Rng rng(34);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Matrix3d R = randomRotation(rng);
    Eigen::Matrix3d M;
    const Eigen::Matrix3d Q = TestFixture::project(R, &M);
    EXPECT_LT((Q - M).cwiseAbs().maxCoeff(), TestFixture::kFloat ? 2e-6 : 1e-14) << "trial " << trial;
    const double scale = rng.uniform(0.1, 10.0);
    const Eigen::Matrix3d Qs = TestFixture::project(scale * R, &M);
    EXPECT_LT((Qs - R).cwiseAbs().maxCoeff(), TestFixture::kFloat ? 2e-6 : 1e-13) << "trial " << trial;
  }
}

TEST(MakeRotationMatrixCheck, NearestCheckRejectsGramSchmidt) {
  // The nearest-rotation check must be able to fail: Gram-Schmidt gives a rotation that is not the nearest.
  Rng rng(35);
  int rejected = 0;
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::Matrix3d noise;
    for (int i = 0; i < 9; ++i) noise(i) = rng.normal(0.3);
    const Eigen::Matrix3d M = randomRotation(rng) + noise;
    if (M.determinant() <= 0) continue;
    rejected += noRotationCloser(M, gramSchmidt(M), rng, 2e-5) ? 0 : 1;
  }
  EXPECT_GE(rejected, 45);
}

// ---------------------------------------------------------------------------------------------------------
// In-plane rotation augmentation
// ---------------------------------------------------------------------------------------------------------

TEST(InPlane, HomographyMovesKeypointsLikeRotatedPose) {
  Rng rng(41);
  for (int trial = 0; trial < 300; ++trial) {
    const double skew = trial % 3 == 0 ? rng.uniform(-3.0, 3.0) : 0.0;
    const g::PinholeCamera cam = randomCamera(rng, 640, 480, skew);
    const g::Pose pose = randomPose(rng, 0.8, 3.0);
    const double theta = rng.uniform(-kPi, kPi);
    g::Box3 box;
    box.min = Eigen::Vector3d(rng.uniform(-0.15, -0.01), rng.uniform(-0.15, -0.01), rng.uniform(-0.15, -0.01));
    box.max = Eigen::Vector3d(rng.uniform(0.01, 0.15), rng.uniform(0.01, 0.15), rng.uniform(0.01, 0.15));
    const g::Keypoints3 kps = g::modelKeypoints(box);

    const g::Keypoints2 before = g::projectKeypoints(kps, pose, cam);
    const g::Pose rotated = g::rotatePoseInPlane(pose, theta);
    const g::Keypoints2 after = g::projectKeypoints(kps, rotated, cam);
    const Eigen::Matrix3d H = g::inPlaneHomography(cam, theta);
    for (int i = 0; i < g::kNumKeypoints; ++i) {
      const Eigen::Vector2d warped = g::applyHomography(H, before[i]);
      EXPECT_NEAR(after[i].x(), warped.x(), 1e-6) << "trial " << trial << " kp " << i;
      EXPECT_NEAR(after[i].y(), warped.y(), 1e-6) << "trial " << trial << " kp " << i;
    }
    // The new pose is a rotation about the optical axis: a proper rotation, every depth unchanged.
    EXPECT_LT((rotated.R_m2c.transpose() * rotated.R_m2c - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_NEAR(rotated.R_m2c.determinant(), 1.0, 1e-12);
    const g::Keypoints3 c0 = g::keypointsInCamera(kps, pose), c1 = g::keypointsInCamera(kps, rotated);
    for (int i = 0; i < g::kNumKeypoints; ++i) EXPECT_NEAR(c0[i].z(), c1[i].z(), 1e-12);
    EXPECT_NEAR(g::geodesicAngle<double>(pose.R_m2c, rotated.R_m2c), std::abs(theta), 1e-9);
  }
}

TEST(InPlane, HomographyMatchesOpenCvRotationAboutPrincipalPoint) {
  // With fx == fy and no skew, H is the 2D rotation about (cx, cy). OpenCV's angle is positive
  // counter-clockwise on screen (y down), i.e. the opposite sense of R_z(theta) here.
  Rng rng(42);
  for (int trial = 0; trial < 100; ++trial) {
    const double f = rng.uniform(300, 1200);
    const double cx = 320.25 + rng.integer(-50, 50), cy = 240.5 + rng.integer(-40, 40);  // exact in float
    const auto cam = g::PinholeCamera::fromIntrinsics(f, f, cx, cy, 640, 480);
    const double theta = rng.uniform(-kPi, kPi);
    const cv::Mat A = cv::getRotationMatrix2D(cv::Point2f(static_cast<float>(cx), static_cast<float>(cy)),
                                              -theta * 180.0 / kPi, 1.0);
    const Eigen::Matrix3d H = g::inPlaneHomography(cam, theta);
    for (int k = 0; k < 10; ++k) {
      const Eigen::Vector2d uv(rng.uniform(0, 640), rng.uniform(0, 480));
      const Eigen::Vector2d w = g::applyHomography(H, uv);
      const double ru = A.at<double>(0, 0) * uv.x() + A.at<double>(0, 1) * uv.y() + A.at<double>(0, 2);
      const double rv = A.at<double>(1, 0) * uv.x() + A.at<double>(1, 1) * uv.y() + A.at<double>(1, 2);
      EXPECT_NEAR(w.x(), ru, 1e-9);
      EXPECT_NEAR(w.y(), rv, 1e-9);
    }
  }
}

TEST(InPlane, ZeroAngleIsIdentity) {
  Rng rng(43);
  const g::PinholeCamera cam = randomCamera(rng, 640, 480, 1.5);
  EXPECT_LT((g::inPlaneHomography(cam, 0.0) - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  const g::Pose p = randomPose(rng);
  const g::Pose q = g::rotatePoseInPlane(p, 0.0);
  EXPECT_EQ(q.R_m2c, p.R_m2c);
  EXPECT_EQ(q.t_m2c, p.t_m2c);
}

// ---------------------------------------------------------------------------------------------------------
// Back-projection, translation from centre, depth range
// ---------------------------------------------------------------------------------------------------------

TEST(BackProject, InvertsProjection) {
  Rng rng(51);
  for (int trial = 0; trial < 500; ++trial) {
    const double skew = trial % 2 ? rng.uniform(-5.0, 5.0) : 0.0;
    const g::PinholeCamera cam = randomCamera(rng, 1024, 768, skew);
    const Eigen::Vector2d uv(rng.uniform(-50, 1100), rng.uniform(-50, 800));
    const double depth = rng.uniform(0.05, 20.0);
    const Eigen::Vector3d X = cam.backProject(uv, depth);
    EXPECT_DOUBLE_EQ(X.z(), depth);
    const Eigen::Vector2d back = cam.project(X);
    EXPECT_NEAR(back.x(), uv.x(), 1e-9);
    EXPECT_NEAR(back.y(), uv.y(), 1e-9);
    // Reference: depth K^-1 [u v 1]^T.
    const Eigen::Vector3d ref = depth * (cam.K.inverse() * Eigen::Vector3d(uv.x(), uv.y(), 1.0));
    EXPECT_LT((X - ref).cwiseAbs().maxCoeff(), 1e-9);
    // And the other way: a camera point comes back from its pixel and depth.
    const Eigen::Vector3d P(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.1, 10));
    EXPECT_LT((cam.backProject(cam.project(P), P.z()) - P).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(BackProject, TranslationFromCentre) {
  Rng rng(52);
  for (int trial = 0; trial < 300; ++trial) {
    const double skew = trial % 2 ? rng.uniform(-5.0, 5.0) : 0.0;
    const g::PinholeCamera cam = randomCamera(rng, 640, 480, skew);
    const Eigen::Vector2d o(rng.uniform(0, 640), rng.uniform(0, 480));
    const double tz = rng.uniform(0.2, 5.0);
    const Eigen::Vector3d t = g::translationFromCentre(cam, o, tz);
    EXPECT_DOUBLE_EQ(t.z(), tz);
    const Eigen::Vector2d p = cam.project(t);
    EXPECT_NEAR(p.x(), o.x(), 1e-9);
    EXPECT_NEAR(p.y(), o.y(), 1e-9);
    // The object origin (keypoint 8) of a pose with that t lands on (ox, oy) whatever R is.
    g::Pose pose;
    pose.R_m2c = randomRotation(rng);
    pose.t_m2c = t;
    const g::Keypoints2 kp = g::projectKeypoints(g::modelKeypoints(g::Box3{}), pose, cam);
    EXPECT_NEAR(kp[g::kCentreKeypoint].x(), o.x(), 1e-9);
    EXPECT_NEAR(kp[g::kCentreKeypoint].y(), o.y(), 1e-9);
  }
}

TEST(DepthRange, SigmaDepthRoundTrip) {
  Rng rng(53);
  for (int trial = 0; trial < 300; ++trial) {
    g::DepthRange dr;
    dr.d_min = rng.uniform(0.0, 1.0);
    dr.d_max = dr.d_min + rng.uniform(0.1, 5.0);
    ASSERT_TRUE(dr.valid());
    EXPECT_NEAR(dr.depth(0.0), dr.d_min, 1e-15);
    EXPECT_NEAR(dr.depth(1.0), dr.d_max, 1e-12);
    EXPECT_NEAR(dr.sigma(dr.d_min), 0.0, 1e-15);
    EXPECT_NEAR(dr.sigma(dr.d_max), 1.0, 1e-12);
    const double s = rng.uniform(-0.2, 1.2);
    EXPECT_NEAR(dr.sigma(dr.depth(s)), s, 1e-12);
    const double z = rng.uniform(0.0, 8.0);
    EXPECT_NEAR(dr.depth(dr.sigma(z)), z, 1e-12);
  }
  // Hand case: [0.5, 2.5] m, sigma 0.25 -> 1.0 m.
  const g::DepthRange dr{0.5, 2.5};
  EXPECT_DOUBLE_EQ(dr.depth(0.25), 1.0);
  EXPECT_DOUBLE_EQ(dr.sigma(2.0), 0.75);
  EXPECT_FALSE((g::DepthRange{1.0, 1.0}).valid());
  EXPECT_FALSE((g::DepthRange{2.0, 1.0}).valid());
  EXPECT_FALSE((g::DepthRange{-0.1, 1.0}).valid());
}

// ---------------------------------------------------------------------------------------------------------
// Keypoints
// ---------------------------------------------------------------------------------------------------------

TEST(Keypoints, CornerOrderFollowsConvention) {
  g::Box3 box;
  box.min = Eigen::Vector3d(-1, -2, -3);
  box.max = Eigen::Vector3d(4, 5, 6);
  // Written out by hand: corner i has x = max if i & 1, y = max if i & 2, z = max if i & 4.
  const Eigen::Vector3d expected[8] = {{-1, -2, -3}, {4, -2, -3}, {-1, 5, -3}, {4, 5, -3},
                                       {-1, -2, 6},  {4, -2, 6},  {-1, 5, 6},  {4, 5, 6}};
  const g::Keypoints3 kps = g::modelKeypoints(box);
  const auto corners = box.corners();
  for (int i = 0; i < 8; ++i) {
    EXPECT_EQ(kps[i], expected[i]) << "corner " << i;
    EXPECT_EQ(box.corner(i), expected[i]) << "corner " << i;
    EXPECT_EQ(corners[i], expected[i]) << "corner " << i;
  }
  // Keypoint 8 is the model origin, even for a box that is not centred on it.
  EXPECT_EQ(kps[g::kCentreKeypoint], Eigen::Vector3d::Zero());
  EXPECT_EQ(g::kNumKeypoints, 9);
  EXPECT_EQ(g::kCentreKeypoint, 8);
}

TEST(Keypoints, BoxEdgesAreTheTwelveEdges) {
  g::Box3 box;
  box.min = Eigen::Vector3d(-1, -2, -3);
  box.max = Eigen::Vector3d(4, 5, 6);
  std::set<std::pair<int, int>> seen;
  int per_axis[3] = {0, 0, 0};
  for (const auto& e : g::kBoxEdges) {
    const Eigen::Vector3d d = box.corner(e[1]) - box.corner(e[0]);
    int nonzero = 0, axis = -1;
    for (int k = 0; k < 3; ++k)
      if (d[k] != 0) { ++nonzero; axis = k; }
    EXPECT_EQ(nonzero, 1) << e[0] << "-" << e[1];
    if (axis >= 0) ++per_axis[axis];
    seen.insert({std::min(e[0], e[1]), std::max(e[0], e[1])});
  }
  EXPECT_EQ(seen.size(), 12u);
  EXPECT_EQ(per_axis[0], 4);
  EXPECT_EQ(per_axis[1], 4);
  EXPECT_EQ(per_axis[2], 4);
}

TEST(Keypoints, BoxFromPoints) {
  const std::vector<Eigen::Vector3d> pts = {{1, -2, 3}, {-4, 5, 0.5}, {0, 0, -6}};
  const g::Box3 b = g::Box3::fromPoints(pts);
  EXPECT_EQ(b.min, Eigen::Vector3d(-4, -2, -6));
  EXPECT_EQ(b.max, Eigen::Vector3d(1, 5, 3));
  EXPECT_EQ(b.size(), Eigen::Vector3d(5, 7, 9));
  EXPECT_EQ(b.centre(), Eigen::Vector3d(-1.5, 1.5, -1.5));
}

TEST(Keypoints, HandComputedProjection) {
  // Cube of half-size 0.1 m, 1 m in front of the camera, identity rotation.
  g::Box3 box;
  box.min = Eigen::Vector3d::Constant(-0.1);
  box.max = Eigen::Vector3d::Constant(0.1);
  g::Pose pose;
  pose.t_m2c = Eigen::Vector3d(0, 0, 1);
  const auto cam = g::PinholeCamera::fromIntrinsics(100, 200, 50, 40, 100, 80);
  const g::Keypoints2 kp = g::projectKeypoints(g::modelKeypoints(box), pose, cam);
  // corner 0 = (-0.1, -0.1, -0.1) at z = 0.9: u = 50 - 10 / 0.9, v = 40 - 20 / 0.9
  EXPECT_NEAR(kp[0].x(), 50.0 - 10.0 / 0.9, 1e-12);
  EXPECT_NEAR(kp[0].y(), 40.0 - 20.0 / 0.9, 1e-12);
  // corner 1 = (+0.1, -0.1, -0.1)
  EXPECT_NEAR(kp[1].x(), 50.0 + 10.0 / 0.9, 1e-12);
  EXPECT_NEAR(kp[1].y(), 40.0 - 20.0 / 0.9, 1e-12);
  // corner 6 = (-0.1, +0.1, +0.1) at z = 1.1
  EXPECT_NEAR(kp[6].x(), 50.0 - 10.0 / 1.1, 1e-12);
  EXPECT_NEAR(kp[6].y(), 40.0 + 20.0 / 1.1, 1e-12);
  // corner 7 = (+0.1, +0.1, +0.1)
  EXPECT_NEAR(kp[7].x(), 50.0 + 10.0 / 1.1, 1e-12);
  EXPECT_NEAR(kp[7].y(), 40.0 + 20.0 / 1.1, 1e-12);
  // centre -> principal point
  EXPECT_NEAR(kp[8].x(), 50.0, 1e-12);
  EXPECT_NEAR(kp[8].y(), 40.0, 1e-12);
  const g::Keypoints3 kc = g::keypointsInCamera(g::modelKeypoints(box), pose);
  EXPECT_NEAR(kc[5].x(), 0.1, 1e-15);
  EXPECT_NEAR(kc[5].y(), -0.1, 1e-15);
  EXPECT_NEAR(kc[5].z(), 1.1, 1e-15);
}

// ---------------------------------------------------------------------------------------------------------
// Metrics
// ---------------------------------------------------------------------------------------------------------

TEST(Metrics, AddZeroForEqualPoses) {
  Rng rng(61);
  const auto pts = randomCloud(rng, 300);
  for (int trial = 0; trial < 20; ++trial) {
    const g::Pose p = randomPose(rng);
    EXPECT_EQ(g::addError(pts, p, p), 0.0);
    EXPECT_NEAR(g::addsError(pts, p, p), 0.0, 1e-15);
    EXPECT_EQ(g::projectionError(pts, p, p, randomCamera(rng, 640, 480)), 0.0);
  }
}

TEST(Metrics, AddForTranslationOffsetIsItsLength) {
  Rng rng(62);
  const auto pts = randomCloud(rng, 200);
  for (int trial = 0; trial < 50; ++trial) {
    const g::Pose gt = randomPose(rng);
    g::Pose est = gt;
    const Eigen::Vector3d dt = rng.normal3(0.05);
    est.t_m2c += dt;
    EXPECT_NEAR(g::addError(pts, est, gt), dt.norm(), 1e-12);
    EXPECT_NEAR(g::translationError(est, gt), dt.norm(), 1e-15);
    EXPECT_NEAR(g::rotationErrorRad(est, gt), 0.0, 1e-15);
  }
  // Hand case: two points, rotation by 90 deg about z of (1, 0, 0) and (0, 0, 1):
  // |Rz(90)(1,0,0) - (1,0,0)| = sqrt(2), the point on the axis does not move -> ADD = sqrt(2) / 2.
  const std::vector<Eigen::Vector3d> two = {{1, 0, 0}, {0, 0, 1}};
  g::Pose est;
  est.R_m2c = g::rotZ(kPi / 2);
  EXPECT_NEAR(g::addError(two, est, g::Pose{}), std::sqrt(2.0) / 2.0, 1e-15);
}

TEST(Metrics, AddSMatchesBruteForceAndIsAtMostAdd) {
  Rng rng(63);
  for (int trial = 0; trial < 30; ++trial) {
    const auto pts = randomCloud(rng, 150 + 10 * trial, rng.uniform(0.02, 0.2));
    g::AddSScorer scorer(pts);
    for (int k = 0; k < 5; ++k) {
      const g::Pose gt = randomPose(rng);
      g::Pose est = randomPose(rng);
      if (k % 2) {  // near miss: small error
        est = gt;
        est.R_m2c = gt.R_m2c * cvRotation(rng.rvec(0.2));
        est.t_m2c += rng.normal3(0.01);
      }
      const double add = g::addError(pts, est, gt);
      const double adds = scorer.error(est, gt);
      EXPECT_LE(adds, add + 1e-15);
      EXPECT_NEAR(adds, bruteAddS(pts, est, gt), 1e-12);
      EXPECT_NEAR(g::addsError(pts, est, gt), adds, 1e-15);
    }
  }
}

TEST(Metrics, AddSScorerSurvivesMove) {
  Rng rng(64);
  const auto pts = randomCloud(rng, 200);
  const g::Pose gt = randomPose(rng), est = randomPose(rng);
  const double ref = bruteAddS(pts, est, gt);
  g::AddSScorer a(pts);
  g::AddSScorer b(std::move(a));
  EXPECT_NEAR(b.error(est, gt), ref, 1e-12);
  g::AddSScorer c(randomCloud(rng, 10));
  c = std::move(b);
  EXPECT_NEAR(c.error(est, gt), ref, 1e-12);
  EXPECT_EQ(g::AddSScorer({}).error(est, gt), 0.0);
  EXPECT_EQ(g::addError({}, est, gt), 0.0);
}

TEST(Metrics, AddSInvariantUnderDiscreteSymmetry) {
  // Cloud exactly symmetric under 180 deg about z: every (x, y, z) has its partner (-x, -y, z).
  Rng rng(65);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d p(rng.uniform(-0.1, 0.1), rng.uniform(-0.05, 0.05), rng.uniform(-0.08, 0.08));
    pts.push_back(p);
    pts.emplace_back(-p.x(), -p.y(), p.z());
  }
  g::Pose S;
  S.R_m2c = Eigen::Vector3d(-1, -1, 1).asDiagonal();
  for (int trial = 0; trial < 20; ++trial) {
    const g::Pose gt = randomPose(rng);
    const g::Pose est = randomPose(rng);
    EXPECT_NEAR(g::addsError(pts, est, gt), g::addsError(pts, est, gt * S), 1e-12);
    // The symmetric-equivalent pose: ADD sees mean 2 r_xy, ADD-S sees nothing.
    const g::Pose sym = gt * S;
    double expected_add = 0.0;
    for (const auto& p : pts) expected_add += 2.0 * std::hypot(p.x(), p.y());
    expected_add /= static_cast<double>(pts.size());
    EXPECT_NEAR(g::addError(pts, sym, gt), expected_add, 1e-12);
    EXPECT_GT(g::addError(pts, sym, gt), 0.05);
    EXPECT_NEAR(g::addsError(pts, sym, gt), 0.0, 1e-12);
    EXPECT_NEAR(g::addErrorSymmetric(pts, sym, gt, {g::Pose{}, S}), 0.0, 1e-12);
    EXPECT_NEAR(g::addErrorSymmetric(pts, sym, gt, {g::Pose{}}), expected_add, 1e-12);
  }
}

TEST(Metrics, AddSInvariantUnderContinuousSymmetry) {
  // Rings of points about an axis a through o (random direction, off the origin): a solid of revolution
  // sampled every 5 degrees.
  Rng rng(66);
  const Eigen::Vector3d a = rng.unitVector();
  const Eigen::Vector3d o(0.03, -0.02, 0.01);
  const Eigen::Vector3d e1 = a.unitOrthogonal(), e2 = a.cross(e1);
  const int n_ring = 72;
  std::vector<Eigen::Vector3d> pts;
  for (int h = 0; h < 4; ++h) {
    const double r = 0.02 + 0.015 * h, z = -0.03 + 0.02 * h;
    for (int k = 0; k < n_ring; ++k) {
      const double phi = 2.0 * kPi * k / n_ring;
      pts.push_back(o + z * a + r * (std::cos(phi) * e1 + std::sin(phi) * e2));
    }
  }
  const double r_max = 0.065;
  auto symAbout = [&](double alpha) {
    g::Pose S;
    S.R_m2c = cvRotation(cv::Vec3d(a.x() * alpha, a.y() * alpha, a.z() * alpha));
    S.t_m2c = o - S.R_m2c * o;
    return S;
  };
  g::Symmetries syms;
  syms.continuous.push_back({a, o});
  const double step = 0.001;
  const std::vector<g::Pose> T = syms.transforms(r_max, step);
  for (int trial = 0; trial < 20; ++trial) {
    const g::Pose gt = randomPose(rng);
    const g::Pose est = randomPose(rng);
    const double alpha_exact = 2.0 * kPi * rng.integer(1, n_ring - 1) / n_ring;
    EXPECT_NEAR(g::addsError(pts, est, gt), g::addsError(pts, est, gt * symAbout(alpha_exact)), 1e-12);
    // Symmetric-equivalent estimate: ADD is large, ADD-S is 0 when the ring maps onto itself.
    const g::Pose sym = gt * symAbout(alpha_exact);
    EXPECT_GT(g::addError(pts, sym, gt), 0.01);
    EXPECT_NEAR(g::addsError(pts, sym, gt), 0.0, 1e-12);
    // Any angle: ADD-S at most half the spacing of the ring samples.
    const double alpha = rng.uniform(0.1, 2.0 * kPi - 0.1);
    const g::Pose any = gt * symAbout(alpha);
    EXPECT_LE(g::addsError(pts, any, gt), r_max * kPi / n_ring + 1e-12);
    // ADD over the sampled symmetry transforms: the nearest sample is within half a step.
    const double add_any = g::addError(pts, any, gt);
    const double add_sym = g::addErrorSymmetric(pts, any, gt, T);
    EXPECT_GT(add_any, 0.005);
    EXPECT_LE(add_sym, step / 2 + 1e-12);
    EXPECT_GE(add_sym, 0.0);
  }
}

TEST(Metrics, SymmetryTransformsSampleTheAxis) {
  Rng rng(67);
  const Eigen::Vector3d a = rng.unitVector();
  const Eigen::Vector3d o(0.01, 0.02, -0.03);
  g::Symmetries syms;
  EXPECT_TRUE(syms.empty());
  syms.continuous.push_back({a, o});
  EXPECT_FALSE(syms.empty());
  const double r = 0.1, step = 0.005;
  const std::vector<g::Pose> T = syms.transforms(r, step);
  // ceil(2 pi r / step) samples (identity included).
  EXPECT_EQ(T.size(), static_cast<size_t>(std::ceil(2.0 * kPi * r / step)));
  std::vector<double> angles;
  for (const auto& t : T) {
    // Each is a rotation about the axis through o: fixes o and o + a.
    EXPECT_LT((t.apply(o) - o).norm(), 1e-12);
    EXPECT_LT((t.apply(o + a) - (o + a)).norm(), 1e-12);
    EXPECT_NEAR(t.R_m2c.determinant(), 1.0, 1e-12);
    // Signed angle about a.
    const Eigen::Vector3d e1 = a.unitOrthogonal();
    const Eigen::Vector3d m = t.R_m2c * e1;
    angles.push_back(std::atan2(a.cross(e1).dot(m), e1.dot(m)));
  }
  EXPECT_NEAR(angles.front(), 0.0, 1e-15);  // identity first
  std::sort(angles.begin(), angles.end());
  for (size_t i = 0; i + 1 < angles.size(); ++i) EXPECT_LE((angles[i + 1] - angles[i]) * r, step + 1e-12);
  EXPECT_LE((angles.front() + 2 * kPi - angles.back()) * r, step + 1e-12);

  // Discrete x continuous: every combination, applying the discrete one first.
  g::Pose D;
  D.R_m2c = Eigen::Vector3d(1, -1, -1).asDiagonal();
  D.t_m2c = Eigen::Vector3d(0.0, 0.04, -0.06);
  syms.discrete.push_back(D);
  const std::vector<g::Pose> TD = syms.transforms(r, step);
  EXPECT_EQ(TD.size(), 2 * T.size());
  const Eigen::Vector3d p(0.03, -0.01, 0.02);
  int found = 0;
  for (const auto& c : T) {
    const Eigen::Vector3d want = c.apply(D.apply(p));
    for (const auto& t : TD)
      if ((t.apply(p) - want).norm() < 1e-12) { ++found; break; }
  }
  EXPECT_EQ(found, static_cast<int>(T.size()));
  // Only discrete: identity and the listed ones.
  g::Symmetries only_d;
  only_d.discrete.push_back(D);
  EXPECT_EQ(only_d.transforms(r, step).size(), 2u);
}

TEST(Metrics, AddSymmetricAppliesSymmetryInModelFrame) {
  // min_S mean |est(p) - gt(S p)|: S acts before gt. With a symmetry that has a translation and a rotated gt,
  // S * gt would be wrong.
  Rng rng(68);
  const auto pts = randomCloud(rng, 100);
  g::Pose S;  // 180 deg about z through (0.05, 0.02, 0)
  S.R_m2c = Eigen::Vector3d(-1, -1, 1).asDiagonal();
  S.t_m2c = Eigen::Vector3d(0.1, 0.04, 0.0);
  for (int trial = 0; trial < 20; ++trial) {
    const g::Pose gt = randomPose(rng);
    g::Pose est;  // est(p) = gt(S p)
    est.R_m2c = gt.R_m2c * S.R_m2c;
    est.t_m2c = gt.R_m2c * S.t_m2c + gt.t_m2c;
    EXPECT_NEAR(g::addErrorSymmetric(pts, est, gt, {g::Pose{}, S}), 0.0, 1e-12);
    EXPECT_GT(g::addError(pts, est, gt), 0.01);
    // Empty list: plain ADD.
    EXPECT_NEAR(g::addErrorSymmetric(pts, est, gt, {}), g::addError(pts, est, gt), 1e-15);
  }
}

TEST(Metrics, Cm5Deg5Boundaries) {
  Rng rng(69);
  for (int trial = 0; trial < 20; ++trial) {
    const g::Pose gt = randomPose(rng);
    const Eigen::Vector3d dir = rng.unitVector();
    const Eigen::Vector3d axis = rng.unitVector();
    auto make = [&](double dt, double deg) {
      g::Pose est = gt;
      est.t_m2c += dt * dir;
      est.R_m2c = gt.R_m2c * cvRotation(cv::Vec3d(axis.x(), axis.y(), axis.z()) * (deg * kPi / 180.0));
      return est;
    };
    EXPECT_TRUE(g::cm5deg5Correct(make(0.0, 0.0), gt));
    EXPECT_TRUE(g::cm5deg5Correct(make(0.0499, 0.0), gt));
    EXPECT_FALSE(g::cm5deg5Correct(make(0.0501, 0.0), gt));
    EXPECT_TRUE(g::cm5deg5Correct(make(0.0, 4.99), gt));
    EXPECT_FALSE(g::cm5deg5Correct(make(0.0, 5.01), gt));
    EXPECT_TRUE(g::cm5deg5Correct(make(0.0499, 4.99), gt));
    EXPECT_FALSE(g::cm5deg5Correct(make(0.0501, 4.99), gt));
    EXPECT_FALSE(g::cm5deg5Correct(make(0.0499, 5.01), gt));
    EXPECT_NEAR(g::rotationErrorRad(make(0.0, 4.99), gt), 4.99 * kPi / 180.0, 1e-12);
    EXPECT_NEAR(g::translationError(make(0.0499, 0.0), gt), 0.0499, 1e-12);
  }
}

TEST(Metrics, AddCorrectThreshold) {
  EXPECT_TRUE(g::addCorrect(0.0099, 0.1));
  EXPECT_FALSE(g::addCorrect(0.0101, 0.1));
  EXPECT_TRUE(g::addCorrect(0.019, 0.1, 0.2));
}

TEST(Metrics, ProjectionErrorHandCase) {
  // Two model points 1 m in front of the camera; est shifted by 1 cm in x: fx 500 -> 5 px for both.
  const auto cam = g::PinholeCamera::fromIntrinsics(500, 400, 320, 240, 640, 480);
  const std::vector<Eigen::Vector3d> pts = {{0, 0, 0}, {0.1, 0.0, 0.0}};
  g::Pose gt;
  gt.t_m2c = Eigen::Vector3d(0, 0, 1);
  g::Pose est = gt;
  est.t_m2c.x() += 0.01;
  EXPECT_NEAR(g::projectionError(pts, est, gt, cam), 5.0, 1e-9);
  // Shift by 1 cm in y: fy 400 -> 4 px.
  est = gt;
  est.t_m2c.y() += 0.01;
  EXPECT_NEAR(g::projectionError(pts, est, gt, cam), 4.0, 1e-9);
  // Shift in depth to 2 m: (0,0,0) stays on the principal point; (0.1, 0, 0) moves from 370 to 345 -> mean 12.5.
  est = gt;
  est.t_m2c.z() = 2.0;
  EXPECT_NEAR(g::projectionError(pts, est, gt, cam), 12.5, 1e-9);
}

// ---------------------------------------------------------------------------------------------------------
// K updates: resize, crop, letterbox
// ---------------------------------------------------------------------------------------------------------

TEST(KUpdate, ResizedCameraMatchesResizePixel) {
  Rng rng(71);
  for (int trial = 0; trial < 200; ++trial) {
    const int W = rng.integer(100, 2000), H = rng.integer(100, 2000);
    const int W2 = rng.integer(32, 1500), H2 = rng.integer(32, 1500);
    const double skew = trial % 2 ? rng.uniform(-3.0, 3.0) : 0.0;
    const g::PinholeCamera cam = randomCamera(rng, W, H, skew);
    const g::PinholeCamera rs = cam.resized(W2, H2);
    EXPECT_EQ(rs.width, W2);
    EXPECT_EQ(rs.height, H2);
    for (int k = 0; k < 10; ++k) {
      const Eigen::Vector3d P(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.3, 5));
      const Eigen::Vector2d a = rs.project(P);
      const Eigen::Vector2d b = g::resizePixel(cam.project(P), W, H, W2, H2);
      EXPECT_NEAR(a.x(), b.x(), 1e-9);
      EXPECT_NEAR(a.y(), b.y(), 1e-9);
    }
  }
  // Pixel-edge convention by hand, halving: the image edge -0.5 stays at -0.5, the edge 0.5 between source
  // pixels 0 and 1 becomes the centre 0 of the new pixel 0, source pixel 0's centre goes to -0.25, the far
  // edge 99.5 to 49.5.
  EXPECT_NEAR(g::resizePixel({-0.5, -0.5}, 100, 100, 50, 50).x(), -0.5, 1e-15);
  EXPECT_NEAR(g::resizePixel({0.5, 0.5}, 100, 100, 50, 50).x(), 0.0, 1e-15);
  EXPECT_NEAR(g::resizePixel({0.0, 0.0}, 100, 100, 50, 50).x(), -0.25, 1e-15);
  EXPECT_NEAR(g::resizePixel({99.5, 99.5}, 100, 100, 50, 50).y(), 49.5, 1e-15);
}

TEST(KUpdate, CroppedCameraShiftsPixels) {
  Rng rng(72);
  for (int trial = 0; trial < 100; ++trial) {
    const g::PinholeCamera cam = randomCamera(rng, 1280, 960, trial % 2 ? 1.0 : 0.0);
    const int x0 = rng.integer(0, 600), y0 = rng.integer(0, 400);
    const g::PinholeCamera cr = cam.cropped(x0, y0, 320, 240);
    EXPECT_EQ(cr.width, 320);
    EXPECT_EQ(cr.height, 240);
    const Eigen::Vector3d P(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.3, 5));
    const Eigen::Vector2d a = cr.project(P), b = cam.project(P);
    EXPECT_NEAR(a.x(), b.x() - x0, 1e-9);
    EXPECT_NEAR(a.y(), b.y() - y0, 1e-9);
  }
}

TEST(KUpdate, LetterboxNumbersHandComputed) {
  // Ultralytics: r = min(W'/W, H'/H); unpadded = round(W r) x round(H r); left/top = round(d/2 - 0.1).
  g::Letterbox lb = g::Letterbox::compute(1280, 720, 640, 640);
  EXPECT_EQ(lb.resized_width, 640);
  EXPECT_EQ(lb.resized_height, 360);
  EXPECT_EQ(lb.pad_left, 0);
  EXPECT_EQ(lb.pad_top, 140);
  lb = g::Letterbox::compute(100, 51, 64, 64);  // r = 0.64: 64 x round(32.64) = 33, dh = 15.5 -> top 15
  EXPECT_EQ(lb.resized_width, 64);
  EXPECT_EQ(lb.resized_height, 33);
  EXPECT_EQ(lb.pad_left, 0);
  EXPECT_EQ(lb.pad_top, 15);
  lb = g::Letterbox::compute(480, 640, 640, 640);  // upscale limited by height: r = 1
  EXPECT_EQ(lb.resized_width, 480);
  EXPECT_EQ(lb.resized_height, 640);
  EXPECT_EQ(lb.pad_left, 80);
  EXPECT_EQ(lb.pad_top, 0);
  lb = g::Letterbox::compute(100, 60, 320, 320);  // r = 3.2: 320 x 192, top 64
  EXPECT_EQ(lb.resized_width, 320);
  EXPECT_EQ(lb.resized_height, 192);
  EXPECT_EQ(lb.pad_top, 64);
}

TEST(KUpdate, RectLetterboxHandComputed) {
  // Ultralytics' auto letterbox: the square's scale, each padding reduced modulo the stride.
  g::Letterbox lb = g::Letterbox::computeRect(640, 480, 640, 32);  // nothing to pad
  EXPECT_EQ(lb.dst_width, 640);
  EXPECT_EQ(lb.dst_height, 480);
  EXPECT_EQ(lb.pad_left, 0);
  EXPECT_EQ(lb.pad_top, 0);
  lb = g::Letterbox::computeRect(1280, 720, 640, 32);  // 640 x 360: dh = 280 mod 32 = 24 -> 384, top round(11.9) = 12
  EXPECT_EQ(lb.resized_height, 360);
  EXPECT_EQ(lb.dst_width, 640);
  EXPECT_EQ(lb.dst_height, 384);
  EXPECT_EQ(lb.pad_top, 12);
  lb = g::Letterbox::computeRect(100, 51, 64, 32);  // 64 x 33: dh = 31 mod 32 = 31 -> 64, top 15 as the square
  EXPECT_EQ(lb.dst_height, 64);
  EXPECT_EQ(lb.pad_top, 15);
  lb = g::Letterbox::computeRect(480, 640, 640, 32);  // portrait: 480 wide, no padding
  EXPECT_EQ(lb.dst_width, 480);
  EXPECT_EQ(lb.dst_height, 640);
  EXPECT_EQ(lb.pad_left, 0);
}

TEST(KUpdate, RectLetterboxKeepsTheSquareScaleOnRandomSizes) {
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> size(16, 3000), sides(2, 40);
  for (int i = 0; i < 2000; ++i) {
    const int W = size(rng), H = size(rng), side = 32 * sides(rng);
    const g::Letterbox sq = g::Letterbox::compute(W, H, side, side), rect = g::Letterbox::computeRect(W, H, side, 32);
    SCOPED_TRACE(std::to_string(W) + "x" + std::to_string(H) + " at " + std::to_string(side));
    EXPECT_EQ(rect.resized_width, sq.resized_width);
    EXPECT_EQ(rect.resized_height, sq.resized_height);
    for (const auto& [dst, resized] : {std::pair{rect.dst_width, rect.resized_width}, std::pair{rect.dst_height, rect.resized_height}}) {
      EXPECT_EQ(dst % 32, 0);
      EXPECT_LE(dst, side);
      EXPECT_GE(dst, resized);
      EXPECT_LT(dst - resized, 32);
    }
    EXPECT_TRUE(rect.dst_width == side || rect.dst_height == side);
    // Same pixel mapping as the square one up to the shift of the padding.
    const Eigen::Vector2d uv(0.3 * W, 0.7 * H);
    const Eigen::Vector2d shift(sq.pad_left - rect.pad_left, sq.pad_top - rect.pad_top);
    EXPECT_LT((sq.forward(uv) - rect.forward(uv) - shift).norm(), 1e-9);
    EXPECT_LT((rect.inverse(rect.forward(uv)) - uv).norm(), 1e-9);
  }
}

TEST(KUpdate, LetterboxCameraMatchesForwardAndInverse) {
  Rng rng(73);
  for (int trial = 0; trial < 200; ++trial) {
    const int W = rng.integer(50, 2000), H = rng.integer(50, 2000);
    const int D = 32 * rng.integer(4, 40);
    const int D2 = trial % 3 ? D : 32 * rng.integer(4, 40);
    const g::Letterbox lb = g::Letterbox::compute(W, H, D, D2);
    EXPECT_LE(lb.resized_width + lb.pad_left, D);
    EXPECT_LE(lb.resized_height + lb.pad_top, D2);
    EXPECT_GE(lb.pad_left, 0);
    EXPECT_GE(lb.pad_top, 0);
    const g::PinholeCamera cam = randomCamera(rng, W, H, trial % 2 ? 2.0 : 0.0);
    const g::PinholeCamera lcam = lb.apply(cam);
    EXPECT_EQ(lcam.width, D);
    EXPECT_EQ(lcam.height, D2);
    for (int k = 0; k < 10; ++k) {
      const Eigen::Vector3d P(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.3, 5));
      const Eigen::Vector2d a = lcam.project(P);
      const Eigen::Vector2d b = lb.forward(cam.project(P));
      EXPECT_NEAR(a.x(), b.x(), 1e-9);
      EXPECT_NEAR(a.y(), b.y(), 1e-9);
      const Eigen::Vector2d x(rng.uniform(-10, W + 10), rng.uniform(-10, H + 10));
      const Eigen::Vector2d back = lb.inverse(lb.forward(x));
      EXPECT_NEAR(back.x(), x.x(), 1e-9);
      EXPECT_NEAR(back.y(), x.y(), 1e-9);
    }
  }
}

namespace {

cv::Mat gaussianBlob(int width, int height, double u0, double v0, double sigma) {
  cv::Mat img(height, width, CV_64F);
  for (int r = 0; r < height; ++r)
    for (int c = 0; c < width; ++c)
      img.at<double>(r, c) = std::exp(-((c - u0) * (c - u0) + (r - v0) * (r - v0)) / (2.0 * sigma * sigma));
  return img;
}

// Intensity-weighted centroid; pixel (col c, row r) is at continuous coordinate (c, r).
Eigen::Vector2d centroid(const cv::Mat& img) {
  double s = 0, su = 0, sv = 0;
  for (int r = 0; r < img.rows; ++r)
    for (int c = 0; c < img.cols; ++c) {
      const double w = img.at<double>(r, c);
      s += w;
      su += w * c;
      sv += w * r;
    }
  return {su / s, sv / s};
}

}  // namespace

TEST(KUpdate, ResizeMatchesOpenCvImage) {
  Rng rng(74);
  struct Case {
    int w, h, w2, h2, interp;
  };
  const Case cases[] = {
      {200, 150, 130, 110, cv::INTER_LINEAR}, {200, 150, 130, 110, cv::INTER_AREA},
      {200, 150, 100, 75, cv::INTER_AREA},    {200, 150, 100, 75, cv::INTER_LINEAR},
      {120, 90, 347, 263, cv::INTER_LINEAR},  {201, 151, 67, 50, cv::INTER_AREA},
  };
  for (const Case& cs : cases) {
    for (int k = 0; k < 3; ++k) {
      const double u0 = rng.uniform(0.35, 0.65) * cs.w, v0 = rng.uniform(0.35, 0.65) * cs.h;
      // Blob wide enough to stay smooth after a 3x downscale (sigma >= 2 px in the smaller image).
      const double sigma = 2.2 * std::max(static_cast<double>(cs.w) / cs.w2, static_cast<double>(cs.h) / cs.h2) + 1.0;
      const cv::Mat src = gaussianBlob(cs.w, cs.h, u0, v0, sigma);
      const Eigen::Vector2d c_src = centroid(src);
      ASSERT_NEAR(c_src.x(), u0, 1e-3);
      ASSERT_NEAR(c_src.y(), v0, 1e-3);
      cv::Mat dst;
      cv::resize(src, dst, cv::Size(cs.w2, cs.h2), 0, 0, cs.interp);
      const Eigen::Vector2d c_dst = centroid(dst);
      const Eigen::Vector2d expected = g::resizePixel({u0, v0}, cs.w, cs.h, cs.w2, cs.h2);
      EXPECT_NEAR(c_dst.x(), expected.x(), 0.05) << cs.w << "x" << cs.h << " -> " << cs.w2 << "x" << cs.h2;
      EXPECT_NEAR(c_dst.y(), expected.y(), 0.05) << cs.w << "x" << cs.h << " -> " << cs.w2 << "x" << cs.h2;
      // The naive u' = s u mapping is measurably wrong here, so the check has teeth.
      const double sx = static_cast<double>(cs.w2) / cs.w;
      EXPECT_GT(std::abs(sx * u0 - c_dst.x()), 0.1);
      // Same through K: a camera point that projects to the blob centre.
      const auto cam = g::PinholeCamera::fromIntrinsics(1.3 * cs.w, 1.1 * cs.w, 0.47 * cs.w, 0.53 * cs.h, cs.w, cs.h);
      const Eigen::Vector3d P = cam.backProject({u0, v0}, 1.7);
      const Eigen::Vector2d via_k = cam.resized(cs.w2, cs.h2).project(P);
      EXPECT_NEAR(via_k.x(), c_dst.x(), 0.05);
      EXPECT_NEAR(via_k.y(), c_dst.y(), 0.05);
    }
  }
}

TEST(KUpdate, CropMatchesImage) {
  const cv::Mat src = gaussianBlob(200, 150, 103.3, 71.8, 4.0);
  const cv::Mat crop = src(cv::Rect(37, 21, 120, 100)).clone();
  const auto cam = g::PinholeCamera::fromIntrinsics(300, 280, 90.5, 80.25, 200, 150);
  const Eigen::Vector2d via_k = cam.cropped(37, 21, 120, 100).project(cam.backProject({103.3, 71.8}, 2.0));
  const Eigen::Vector2d c = centroid(crop);
  EXPECT_NEAR(c.x(), via_k.x(), 0.01);
  EXPECT_NEAR(c.y(), via_k.y(), 0.01);
}

TEST(KUpdate, LetterboxMatchesOpenCvImage) {
  Rng rng(75);
  struct Case {
    int w, h, dw, dh, interp;
  };
  const Case cases[] = {
      {301, 203, 160, 160, cv::INTER_LINEAR}, {301, 203, 160, 160, cv::INTER_AREA},
      {203, 301, 160, 160, cv::INTER_AREA},   {100, 60, 320, 320, cv::INTER_LINEAR},
      {257, 111, 128, 96, cv::INTER_LINEAR},
  };
  for (const Case& cs : cases) {
    const g::Letterbox lb = g::Letterbox::compute(cs.w, cs.h, cs.dw, cs.dh);
    for (int k = 0; k < 3; ++k) {
      const double u0 = rng.uniform(0.35, 0.65) * cs.w, v0 = rng.uniform(0.35, 0.65) * cs.h;
      const double down = std::max(static_cast<double>(cs.w) / lb.resized_width, static_cast<double>(cs.h) / lb.resized_height);
      const cv::Mat src = gaussianBlob(cs.w, cs.h, u0, v0, 2.2 * down + 1.0);
      cv::Mat rs, dst;
      cv::resize(src, rs, cv::Size(lb.resized_width, lb.resized_height), 0, 0, cs.interp);
      cv::copyMakeBorder(rs, dst, lb.pad_top, cs.dh - lb.resized_height - lb.pad_top, lb.pad_left,
                         cs.dw - lb.resized_width - lb.pad_left, cv::BORDER_CONSTANT, cv::Scalar(0));
      ASSERT_EQ(dst.cols, cs.dw);
      ASSERT_EQ(dst.rows, cs.dh);
      const Eigen::Vector2d c = centroid(dst);
      const Eigen::Vector2d f = lb.forward({u0, v0});
      EXPECT_NEAR(c.x(), f.x(), 0.05) << cs.w << "x" << cs.h << " -> " << cs.dw << "x" << cs.dh;
      EXPECT_NEAR(c.y(), f.y(), 0.05) << cs.w << "x" << cs.h << " -> " << cs.dw << "x" << cs.dh;
      const auto cam = g::PinholeCamera::fromIntrinsics(1.2 * cs.w, 1.25 * cs.w, 0.45 * cs.w, 0.55 * cs.h, cs.w, cs.h);
      const Eigen::Vector3d P = cam.backProject({u0, v0}, 0.9);
      const Eigen::Vector2d via_k = lb.apply(cam).project(P);
      EXPECT_NEAR(via_k.x(), c.x(), 0.05);
      EXPECT_NEAR(via_k.y(), c.y(), 0.05);
      const Eigen::Vector2d back = lb.inverse(c);
      EXPECT_NEAR(back.x(), u0, 0.05 * down + 1e-9);
      EXPECT_NEAR(back.y(), v0, 0.05 * down + 1e-9);
    }
  }
}

TEST(KUpdate, InImageUsesPixelEdges) {
  const auto cam = g::PinholeCamera::fromIntrinsics(100, 100, 5, 5, 10, 8);
  EXPECT_TRUE(cam.inImage({-0.5, -0.5}));
  EXPECT_FALSE(cam.inImage({-0.5001, 0}));
  EXPECT_TRUE(cam.inImage({9.4999, 7.4999}));
  EXPECT_FALSE(cam.inImage({9.5, 0}));
  EXPECT_FALSE(cam.inImage({0, 7.5}));
  EXPECT_TRUE(cam.valid());
  EXPECT_FALSE(g::PinholeCamera::fromIntrinsics(0, 100, 5, 5, 10, 8).valid());
  EXPECT_FALSE(g::PinholeCamera::fromIntrinsics(100, 100, 5, 5, 0, 8).valid());
  EXPECT_FALSE(g::PinholeCamera::fromIntrinsics(std::nan(""), 100, 5, 5, 10, 8).valid());
}

// ---------------------------------------------------------------------------------------------------------
// Symmetry: canonical poses, errors modulo symmetry, BOP's MSSD / MSPD.

namespace {

g::Symmetries continuousAbout(const Eigen::Vector3d& axis) {
  g::Symmetries s;
  g::ContinuousSymmetry c;
  c.axis = axis.normalized();
  s.continuous.push_back(c);
  return s;
}

g::Symmetries halfTurnAbout(const Eigen::Vector3d& axis) {
  g::Symmetries s;
  s.discrete.push_back({g::rotationFromAxisAngle<double>(axis.normalized(), kPi), Eigen::Vector3d::Zero()});
  return s;
}

}  // namespace

TEST(Symmetry, CanonicalPoseIsTheSameForEveryEquivalent) {
  Rng rng(161);
  const Eigen::Vector3d y = Eigen::Vector3d::UnitY();
  for (int trial = 0; trial < 200; ++trial) {
    const g::Pose pose = randomPose(rng);
    // A solid of revolution about y, turned by any angle; a box turned by a half turn about x.
    const g::Symmetries cyl = continuousAbout(y), box = halfTurnAbout(Eigen::Vector3d::UnitX());
    const g::Pose turned = pose * g::Pose{g::rotationFromAxisAngle<double>(y, rng.uniform(-kPi, kPi)), Eigen::Vector3d::Zero()};
    const g::Pose a = g::canonicalPose(pose, cyl), b = g::canonicalPose(turned, cyl);
    EXPECT_LT((a.R_m2c - b.R_m2c).norm(), 1e-9);
    EXPECT_LT((a.t_m2c - b.t_m2c).norm(), 1e-12);
    // The canonical pose is an equivalent: R^T R_c is a turn about the axis (y is fixed by it).
    EXPECT_LT(((pose.R_m2c.transpose() * a.R_m2c) * y - y).norm(), 1e-9);
    const g::Pose flipped = pose * box.discrete[0];
    const g::Pose c = g::canonicalPose(pose, box), d = g::canonicalPose(flipped, box);
    EXPECT_LT((c.R_m2c - d.R_m2c).norm(), 1e-12);
    EXPECT_TRUE((c.R_m2c - pose.R_m2c).norm() < 1e-12 || (c.R_m2c - flipped.R_m2c).norm() < 1e-12);
    // The canonical one is the closer of the two to the view-aligned reference.
    const Eigen::Matrix3d ref = g::rayRotation(pose.t_m2c);
    EXPECT_LE((c.R_m2c - ref).norm(), std::min((pose.R_m2c - ref).norm(), (flipped.R_m2c - ref).norm()) + 1e-12);
    // No symmetries: the pose itself.
    const g::Pose e = g::canonicalPose(pose, g::Symmetries{});
    EXPECT_EQ(e.R_m2c, pose.R_m2c);
  }
}

TEST(Symmetry, ClosedFormTurnBeatsEverySampledTurn) {
  Rng rng(162);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Vector3d axis = rng.unitVector();
    const g::Symmetries sym = continuousAbout(axis);
    const g::Pose pose = randomPose(rng);
    const Eigen::Matrix3d ref = randomRotation(rng);
    const g::Pose best = g::closestEquivalent(pose, sym, ref);
    for (const auto& S : sym.transforms(1.0, 0.01)) EXPECT_LE((best.R_m2c - ref).norm(), ((pose * S).R_m2c - ref).norm() + 1e-9);
  }
}

TEST(Symmetry, RotationErrorOfAnySymmetricTurnIsZero) {
  Rng rng(163);
  const g::Symmetries cyl = continuousAbout(Eigen::Vector3d(0.3, 1, -0.2));
  const g::Symmetries box = halfTurnAbout(Eigen::Vector3d::UnitZ());
  for (int trial = 0; trial < 100; ++trial) {
    const g::Pose gt = randomPose(rng);
    const g::Pose est = gt * g::Pose{g::rotationFromAxisAngle<double>(cyl.continuous[0].axis, rng.uniform(-kPi, kPi)), Eigen::Vector3d::Zero()};
    EXPECT_NEAR(g::symmetricRotationError(est, gt, cyl), 0.0, 1e-6);
    EXPECT_NEAR(g::symmetricRotationError(gt * box.discrete[0], gt, box), 0.0, 1e-6);
    // Without symmetries it is the plain geodesic angle.
    const g::Pose other = randomPose(rng);
    EXPECT_NEAR(g::symmetricRotationError(other, gt, g::Symmetries{}), g::rotationErrorRad(other, gt), 1e-12);
    // A turn about another axis is not forgiven: at least the part of it that is not about the axis.
    const g::Pose tilted = gt * g::Pose{g::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitX(), 0.3), Eigen::Vector3d::Zero()};
    EXPECT_GT(g::symmetricRotationError(tilted, gt, box), 0.29);
  }
}

TEST(Symmetry, MssdAndMspdOnTwoPointsByHand) {
  // Points (+-0.1, 0, 0); GT at (0, 0, 1); the estimate shifted by 0.03 m along x.
  const std::vector<Eigen::Vector3d> pts = {{0.1, 0, 0}, {-0.1, 0, 0}};
  g::Pose gt;
  gt.t_m2c = {0, 0, 1};
  g::Pose est = gt;
  est.t_m2c.x() += 0.03;
  const auto cam = g::PinholeCamera::fromIntrinsics(500, 500, 320, 240, 640, 480);
  EXPECT_NEAR(g::mssdError(pts, est, gt, {}), 0.03, 1e-12);
  EXPECT_NEAR(g::mspdError(pts, est, gt, cam, {}), 15.0, 1e-9);  // 500 px/m x 0.03 m at z = 1
  // Turned by a half turn about z: without the symmetry each point lands on the other (0.2 m, 100 px); with it, 0.
  g::Pose flipped = gt;
  flipped.R_m2c = g::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitZ(), kPi);
  const std::vector<g::Pose> sym = halfTurnAbout(Eigen::Vector3d::UnitZ()).transforms(0.1, 0.001);
  EXPECT_NEAR(g::mssdError(pts, flipped, gt, {}), 0.2, 1e-12);
  EXPECT_NEAR(g::mspdError(pts, flipped, gt, cam, {}), 100.0, 1e-9);
  EXPECT_NEAR(g::mssdError(pts, flipped, gt, sym), 0.0, 1e-12);
  EXPECT_NEAR(g::mspdError(pts, flipped, gt, cam, sym), 0.0, 1e-9);
  EXPECT_NEAR(g::projectionErrorSymmetric(pts, flipped, gt, cam, sym), 0.0, 1e-9);
  EXPECT_NEAR(g::projectionErrorSymmetric(pts, flipped, gt, cam, {}), g::projectionError(pts, flipped, gt, cam), 1e-12);
  // Recall over BOP's thresholds: 0.035 m of a 0.2 m diameter is under 0.05 d x k for k >= 4 (0.04 m): 7 of 10.
  EXPECT_NEAR(g::mssdRecall(0.035, 0.2), 0.7, 1e-12);
  // 17 px at width 640: under 5 k px for k >= 4: 7 of 10; at width 1280 the thresholds double: k >= 2, 9 of 10.
  EXPECT_NEAR(g::mspdRecall(17.0, 640), 0.7, 1e-12);
  EXPECT_NEAR(g::mspdRecall(17.0, 1280), 0.9, 1e-12);
}

// ---------------------------------------------------------------------------------------------------------------
// Depth from a detection box given the rotation, against cv::projectPoints' box of the posed model

namespace {

// The xyxy extent of pts_model posed by (R, t), by OpenCV's projection (a second path).
Eigen::Vector4d cvBox(const std::vector<Eigen::Vector3d>& pts_model, const Eigen::Matrix3d& R, const Eigen::Vector3d& t, const g::PinholeCamera& cam) {
  std::vector<cv::Point3d> obj;
  for (const auto& p : pts_model) {
    const Eigen::Vector3d q = R * p + t;
    obj.emplace_back(q.x(), q.y(), q.z());
  }
  cv::Mat K(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) K.at<double>(r, c) = cam.K(r, c);
  std::vector<cv::Point2d> img;
  cv::projectPoints(obj, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, cv::noArray(), img);
  Eigen::Vector4d b(1e18, 1e18, -1e18, -1e18);
  for (const auto& q : img) b << std::min(b[0], q.x), std::min(b[1], q.y), std::max(b[2], q.x), std::max(b[3], q.y);
  return b;
}

}  // namespace

TEST(BoxDepth, SupportPointsAreTheHullsExtremesAndKeepTheProjectedBox) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  // A box's 8 corners among points inside it: exactly the corners are kept.
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 8; ++i) pts.emplace_back(i & 1 ? 0.05 : -0.05, i & 2 ? 0.02 : -0.02, i & 4 ? 0.1 : -0.1);
  for (int i = 0; i < 500; ++i) pts.emplace_back(0.04 * u(rng), 0.015 * u(rng), 0.09 * u(rng));
  const auto corners = g::supportPoints(pts);
  ASSERT_EQ(corners.size(), 8u);
  for (const auto& c : corners) EXPECT_NEAR(c.cwiseAbs().sum(), 0.17, 1e-12);
  // A blob of 5000 points (a noisy ellipsoid): the support's projected box is the whole cloud's to 0.5%.
  std::vector<Eigen::Vector3d> blob;
  for (int i = 0; i < 5000; ++i) {
    Eigen::Vector3d d(u(rng), u(rng), u(rng));
    if (d.norm() > 1 || d.norm() < 1e-3) continue;
    blob.push_back(Eigen::Vector3d(0.12, 0.05, 0.03).cwiseProduct(d.normalized()) * (0.9 + 0.1 * std::abs(u(rng))));
  }
  const auto support = g::supportPoints(blob);
  EXPECT_LT(support.size(), 1025u);
  const auto cam = g::PinholeCamera::fromIntrinsics(300, 300, 160, 120, 320, 240);
  for (int k = 0; k < 20; ++k) {
    const Eigen::Matrix3d R = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
    const Eigen::Vector3d t(0.1 * u(rng), 0.1 * u(rng), 0.6);
    const Eigen::Vector4d all = cvBox(blob, R, t, cam), sub = cvBox(support, R, t, cam);
    EXPECT_NEAR(sub[2] - sub[0], all[2] - all[0], 0.005 * (all[2] - all[0])) << k;
    EXPECT_NEAR(sub[3] - sub[1], all[3] - all[1], 0.005 * (all[3] - all[1])) << k;
  }
}

TEST(BoxDepth, TheBoxOfAPosedModelGivesItsDepthBackAndOcclusionOnlyBoundsIt) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Eigen::Vector3d> pts;  // an elongated, asymmetric cloud
  for (int i = 0; i < 800; ++i) pts.emplace_back(0.15 * u(rng), 0.04 * u(rng) + 0.02 * std::abs(u(rng)), 0.06 * u(rng));
  const auto support = g::supportPoints(pts);
  const auto cam = g::PinholeCamera::fromIntrinsics(286, 287, 162.6, 121.0, 320, 240);
  for (int k = 0; k < 30; ++k) {
    const Eigen::Matrix3d R = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
    const double z = 0.45 + 0.4 * (u(rng) + 1);  // 0.45-1.25 m
    const Eigen::Vector3d t(0.2 * z * u(rng), 0.15 * z * u(rng), z);
    const Eigen::Vector4d b = cvBox(pts, R, t, cam);
    const Eigen::Vector2d centre = cam.project(t);
    // Started 40% too far or too near, the fixed point finds the depth.
    for (double z0 : {0.6 * z, 1.4 * z}) {
      const g::BoxDepth bd = g::depthFromBoxSize(R, support, centre, b[2] - b[0], b[3] - b[1], cam, z0);
      EXPECT_NEAR(bd.from_width, z, 0.01 * z) << k;
      EXPECT_NEAR(bd.from_height, z, 0.01 * z) << k;
      EXPECT_NEAR(bd.bound(), z, 0.01 * z) << k;
    }
    // A third of the width hidden (an occluder, the border): that side reads farther, the bound keeps the height's.
    const g::BoxDepth cut = g::depthFromBoxSize(R, support, centre, (b[2] - b[0]) * 2.0 / 3.0, b[3] - b[1], cam, z);
    EXPECT_GT(cut.from_width, 1.2 * z) << k;
    EXPECT_NEAR(cut.bound(), z, 0.01 * z) << k;
  }
  // Nothing to solve: an empty box, no points.
  EXPECT_EQ(g::depthFromBoxSize(Eigen::Matrix3d::Identity(), support, {160, 120}, 0, 0, cam, 1.0).bound(), 0.0);
  EXPECT_EQ(g::depthFromBoxSize(Eigen::Matrix3d::Identity(), {}, {160, 120}, 50, 50, cam, 1.0).bound(), 0.0);
}
