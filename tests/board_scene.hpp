// Photos of a ChArUco board, with or without an object standing on it, rendered by yk6d's renderer and
// distorted with known coefficients: the ground truth of the calibration and annotation tests (test_calib)
// and of yk6d_board_shots, which writes such photos for the annotate experiments (docs/experiments.md).
#pragma once

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "yk6d/calib/board.hpp"
#include "yk6d/calib/calibrate.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/model/model.hpp"
#include "yk6d/renderer/renderer.hpp"

namespace yk6d::test {

namespace c = yk6d::calib;
namespace g = yk6d::geometry;

inline c::BoardSpec charuco() { return c::parseBoard("charuco:7x5:40:30:DICT_5X5_100").take(); }

struct Scene {
  c::BoardSpec board = charuco();
  g::PinholeCamera camera;  // the true K (undistorted)
  cv::Mat K_true, dist_true;
  cv::Size size{640, 480};
  std::vector<g::Pose> poses;  // board -> camera
  std::vector<c::Frame> frames;
};

// Renders `n` views at 2x and averages down (a lens' antialiasing), then distorts, blurs and adds noise.
// With `object`, that model stands on the board at T_m2b in every view.
// `T_b2c`, when given, places the views (n = its size) instead of the random ones.
inline Scene renderScene(int n, unsigned seed, const c::BoardSpec& board, const yk6d::model::Model* object = nullptr, const g::Pose& T_m2b = {},
                  const std::vector<g::Pose>& T_b2c = {}) {
  Scene s;
  constexpr int ss = 2;  // supersampling
  s.board = board;
  s.K_true = (cv::Mat_<double>(3, 3) << 612.0, 0, 323.4, 0, 607.0, 236.1, 0, 0, 1);
  s.dist_true = (cv::Mat_<double>(1, 5) << -0.14, 0.06, 0.0012, -0.0009, 0.0);
  auto r = yk6d::renderer::RendererBuilder().build();
  if (!r) throw std::runtime_error(r.error());
  const auto mesh = r->addMesh(c::sheetMesh(s.board)).take();
  const auto object_mesh = object ? r->addMesh(object->mesh).take() : mesh;
  std::mt19937 rng(seed);
  cv::RNG noise_rng(seed);
  std::uniform_real_distribution<double> U(-1, 1), dist(0.42, 0.75);
  const Eigen::Vector3d centre(board.squares_x * board.square_m / 2, board.squares_y * board.square_m / 2, 0);
  // The ideal image: 2x size, pixel (u, v) there covers [u - 0.5, u + 0.5] -> low-res 2 x + 0.5.
  const double fx = s.K_true.at<double>(0, 0), fy = s.K_true.at<double>(1, 1), cx = s.K_true.at<double>(0, 2), cy = s.K_true.at<double>(1, 2);
  s.camera = g::PinholeCamera::fromIntrinsics(fx, fy, cx, cy, s.size.width, s.size.height);
  const g::PinholeCamera cam2 = g::PinholeCamera::fromIntrinsics(ss * fx, ss * fy, ss * cx + 0.5 * (ss - 1), ss * cy + 0.5 * (ss - 1), ss * s.size.width, ss * s.size.height);
  // Where each distorted pixel looks in the ideal image.
  std::vector<cv::Point2f> px;
  for (int v = 0; v < s.size.height; ++v)
    for (int u = 0; u < s.size.width; ++u) px.emplace_back(static_cast<float>(u), static_cast<float>(v));
  std::vector<cv::Point2f> ideal;
  cv::undistortPoints(px, ideal, s.K_true, s.dist_true, cv::noArray(), s.K_true,
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-9));  // converged, not OpenCV's 5 steps
  cv::Mat map_x(s.size, CV_32F), map_y(s.size, CV_32F);
  for (int k = 0; k < static_cast<int>(ideal.size()); ++k) {
    map_x.at<float>(k) = ideal[k].x;
    map_y.at<float>(k) = ideal[k].y;
  }
  if (!T_b2c.empty()) n = static_cast<int>(T_b2c.size());
  for (int i = 0; i < n; ++i) {
    // Facing the camera (the print's -z toward it), tilted up to 50 degrees, any roll, the centre off axis.
    const Eigen::Matrix3d roll = g::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitZ(), M_PI * U(rng));
    const Eigen::Vector3d tilt_axis(U(rng), U(rng), 0);
    const Eigen::Matrix3d tilt = g::rotationFromAxisAngle<double>(tilt_axis.normalized(), g::degToRad(15 + 35 * std::abs(U(rng))));
    g::Pose p;
    p.R_m2c = tilt * roll;
    const double z = dist(rng);
    // Centres up to a third of the image off axis, so the views reach the corners where distortion is largest.
    p.t_m2c = Eigen::Vector3d(0.35 * z * U(rng), 0.26 * z * U(rng), z) - p.R_m2c * centre;
    if (!T_b2c.empty()) p = T_b2c[i];
    yk6d::renderer::Frame f;
    f.camera = cam2;
    f.clear_color = Eigen::Vector3f(0.35f, 0.4f, 0.3f);
    f.ambient = Eigen::Vector3f::Constant(0.35f);
    yk6d::renderer::Light light;
    light.type = yk6d::renderer::Light::Type::Directional;
    light.direction_cam = Eigen::Vector3d(0.3 * U(rng), 0.3 * U(rng), 1).normalized();
    light.intensity = 0.7f;
    f.lights.push_back(light);
    yk6d::renderer::Instance inst;
    inst.mesh = mesh;
    inst.pose = p;
    f.instances.push_back(inst);
    if (object) {
      inst.mesh = object_mesh;
      inst.pose = p * T_m2b;
      inst.id = 2;
      f.instances.push_back(inst);
    }
    const auto res = std::move(r->render({f}).take()[0]);
    cv::Mat rgba(res.height, res.width, CV_8UC4, const_cast<std::uint8_t*>(res.rgba.data()));
    cv::Mat bgr2, bgr, distorted;
    cv::cvtColor(rgba, bgr2, cv::COLOR_RGBA2BGR);
    cv::resize(bgr2, bgr, s.size, 0, 0, cv::INTER_AREA);
    cv::remap(bgr, distorted, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(90, 100, 80));
    cv::GaussianBlur(distorted, distorted, cv::Size(0, 0), 0.6);
    cv::Mat noise(distorted.size(), CV_16SC3);
    noise_rng.fill(noise, cv::RNG::NORMAL, 0, 3.0);  // its own generator: the same images whichever tests ran before
    distorted.convertTo(distorted, CV_16SC3);
    distorted += noise;
    distorted.convertTo(distorted, CV_8UC3);
    s.poses.push_back(p);
    s.frames.push_back({"view_" + std::to_string(i) + ".png", distorted});
  }
  return s;
}


// The object upright on the print: its +y (up) along the board's -z (out of the sheet), its base on z = 0,
// turned about the board normal and placed at (x, y) on the board (metres).
inline g::Pose standingOnTheBoard(const yk6d::model::Model& object, double turn_deg, double x, double y) {
  g::Pose T_m2b;
  T_m2b.R_m2c = g::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitZ(), g::degToRad(turn_deg)) *
                (Eigen::Matrix3d() << 1, 0, 0, 0, 0, 1, 0, -1, 0).finished();
  T_m2b.t_m2c = Eigen::Vector3d(x, y, -0.5 * object.box.size().y());
  return T_m2b;
}

// Board poses of a user walking round the object with the camera held upright: in the object's frame (y up),
// azimuth within +-az_deg of its front (+z), elevation 25-60 degrees, roll +-15, 0.30-0.50 m, the object
// up to a sixth of the image off centre. As the generator's view sphere (generator/src/scene.cpp) draws them.
inline std::vector<g::Pose> aroundTheObject(int n, unsigned seed, const g::Pose& T_m2b, double az_deg = 80) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(-1, 1), U01(0, 1);
  std::vector<g::Pose> T_b2c;
  for (int i = 0; i < n; ++i) {
    const double az = g::degToRad(az_deg * U(rng)), el = g::degToRad(25 + 35 * U01(rng)), roll = g::degToRad(15 * U(rng));
    const Eigen::Vector3d cam_dir(std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az));
    const Eigen::Vector3d z_cam = -cam_dir, x_cam = z_cam.cross(Eigen::Vector3d::UnitY()).normalized(), y_cam = z_cam.cross(x_cam);
    Eigen::Matrix3d R_c2m;
    R_c2m << x_cam, y_cam, z_cam;
    g::Pose T_m2c;
    T_m2c.R_m2c = g::rotZ(roll) * R_c2m.transpose();
    const double z = 0.30 + 0.20 * U01(rng);
    T_m2c.t_m2c = Eigen::Vector3d(z * 0.17 * U(rng), z * 0.13 * U(rng), z);
    T_b2c.push_back(T_m2c * T_m2b.inverse());
  }
  return T_b2c;
}

// The scene's own camera model, as a perfect calibration would give it.
inline c::Calibration trueCalibration(const Scene& s) {
  c::Calibration cal;
  cal.camera = s.camera;
  for (int k = 0; k < 5; ++k) cal.dist[k] = s.dist_true.at<double>(k);
  return cal;
}


}  // namespace yk6d::test
