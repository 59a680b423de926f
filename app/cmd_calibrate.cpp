// yk6d calibrate: the pinhole model plus distortion from photos (or a video) of a printed board.
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "commands.hpp"
#include "yk6d/calib/calibrate.hpp"
#include "yk6d/core/atomic_file.hpp"

namespace yk6d::app {

void registerCalibrate(CLI::App& app) {
  auto* cmd = app.add_subcommand("calibrate", "Calibrate a camera from photos or a video of a board: camera.json with K and distortion");
  struct Opts {
    std::string images, board, out = "camera.json", undistort;
    int max_frames = 60, min_views = 8;
    bool k3 = false;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--images", o->images, "Folder of photos, or a video file")->required();
  cmd->add_option("--board", o->board, "board.yaml from `yk6d board`, or inline: chessboard:9x6:25, charuco:7x5:40:30:DICT_5X5_100")->required();
  cmd->add_option("--out", o->out, "camera.json to write (BOP's fields plus dist and rms_px)")->capture_default_str();
  cmd->add_option("--undistort", o->undistort, "Folder for undistorted copies of the images (the same K, no distortion)");
  cmd->add_option("--max-frames", o->max_frames, "A video: frames taken evenly over the clip (0: all)")->capture_default_str();
  cmd->add_option("--min-views", o->min_views, "Usable views needed")->capture_default_str()->check(CLI::Range(3, 10000));
  cmd->add_flag("--k3", o->k3, "Also fit k3, the sixth-order radial term (wide-angle lenses); by default k3 = 0, as in ROS's camera_calibration");
  cmd->callback([o]() {
    const calib::BoardSpec board = calib::parseBoard(o->board).take();
    const std::vector<calib::Frame> frames = calib::readFrames(o->images, o->max_frames).take();
    calib::CalibrationOptions opts;
    opts.min_views = o->min_views;
    opts.fit_k3 = o->k3;
    std::vector<calib::ViewReport> views;
    auto result = calib::calibrateCamera(board, frames, o->images, opts, &views);
    for (const auto& v : views)  // before a possible error, so the user sees why views were lost
      if (!v.used) std::printf("  rejected %s: %s\n", v.name.c_str(), v.reason.c_str());
    const calib::Calibration cal = std::move(result).take();
    calib::writeCameraJson(cal, o->out).take();
    std::printf("calibrate: %d of %zu images used, reprojection RMS %.3f px\n", cal.usedViews(), frames.size(), cal.rms_px);
    std::printf("  fx %.2f fy %.2f cx %.2f cy %.2f (%dx%d), dist k1 %.5f k2 %.5f p1 %.5f p2 %.5f k3 %.5f -> %s\n", cal.camera.fx(), cal.camera.fy(),
                cal.camera.cx(), cal.camera.cy(), cal.camera.width, cal.camera.height, cal.dist[0], cal.dist[1], cal.dist[2], cal.dist[3], cal.dist[4],
                o->out.c_str());
    if (!o->undistort.empty()) {
      std::filesystem::create_directories(o->undistort);
      for (const auto& f : frames) {
        std::vector<unsigned char> png;
        cv::imencode(".png", calib::undistortImage(f.bgr, cal), png);
        const std::filesystem::path out = std::filesystem::path(o->undistort) / std::filesystem::path(f.name).replace_extension(".png");
        std::filesystem::create_directories(out.parent_path());
        writeFileAtomic(out, png.data(), png.size()).take();
      }
      std::printf("  %zu undistorted images in %s (camera.json's K, no distortion)\n", frames.size(), o->undistort.c_str());
    }
  });
}

}  // namespace yk6d::app
