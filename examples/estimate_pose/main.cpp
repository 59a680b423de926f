// Estimates the 6D poses in one image with yk6d's C++ API and prints one JSON line per pose.
//   estimate_pose CHECKPOINT IMAGE FX,FY,CX,CY [CONF]
// CONF: minimum score (default: the checkpoint's calibrated threshold).
#include <cstdio>
#include <exception>
#include <sstream>
#include <string>

#include <opencv2/imgcodecs.hpp>
#include <yk6d/yk6d.hpp>

int main(int argc, char** argv) {
  if (argc != 4 && argc != 5) {
    std::fprintf(stderr, "usage: %s CHECKPOINT IMAGE FX,FY,CX,CY [CONF]\n", argv[0]);
    return 2;
  }
  try {
    double fx = 0, fy = 0, cx = 0, cy = 0;
    char c1 = 0, c2 = 0, c3 = 0;
    std::istringstream in(argv[3]);
    if (!(in >> fx >> c1 >> fy >> c2 >> cx >> c3 >> cy) || c1 != ',' || c2 != ',' || c3 != ',') {
      std::fprintf(stderr, "%s: expected FX,FY,CX,CY\n", argv[3]);
      return 2;
    }
    const cv::Mat bgr = cv::imread(argv[2], cv::IMREAD_COLOR);
    if (bgr.empty()) {
      std::fprintf(stderr, "%s: cannot read image\n", argv[2]);
      return 2;
    }
    Eigen::Matrix3d K;
    K << fx, 0, cx, 0, fy, cy, 0, 0, 1;

    yk6d::EstimatorOptions options;
    if (argc == 5) options.conf = std::stod(argv[4]);
    auto est = yk6d::PoseEstimator::load(argv[1], options);
    for (const yk6d::ObjectPose& p : est.estimate(bgr, K)) {
      std::printf("{\"obj_id\": %d, \"name\": \"%s\", \"score\": %.9g, \"R_m2c\": [", p.obj_id, p.name.c_str(), p.score);
      for (int i = 0; i < 9; ++i) std::printf("%s%.9g", i ? ", " : "", p.R_m2c(i / 3, i % 3));
      std::printf("], \"t_m2c\": [%.9g, %.9g, %.9g]}\n", p.t_m2c.x(), p.t_m2c.y(), p.t_m2c.z());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  }
  return 0;
}
