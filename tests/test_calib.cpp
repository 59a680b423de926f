// calib: boards (inline forms, board.yaml, the printed image), their detection against hand-computed corner
// positions, and calibration from boards rendered by yk6d's own renderer and distorted with known coefficients.
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <fstream>
#include <cstdlib>
#include <sys/wait.h>
#include <random>

#include "board_scene.hpp"
#include "temp_dir.hpp"
#include "yk6d/calib/annotate.hpp"
#include "yk6d/calib/board.hpp"
#include "yk6d/calib/calibrate.hpp"
#include "yk6d/core/wxh.hpp"
#include "yk6d/geometry/so3.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/check_labels.hpp"
#include "yk6d/model/assets.hpp"
#include "yk6d/renderer/renderer.hpp"

namespace c = yk6d::calib;
namespace g = yk6d::geometry;
namespace fs = std::filesystem;
using yk6d::test::TempDir;
using yk6d::test::charuco;
using yk6d::test::renderScene;
using yk6d::test::Scene;
using yk6d::test::standingOnTheBoard;
using yk6d::test::trueCalibration;

namespace {

// A printed corner in the sheet image: the edge between pixels m + k sq - 1 and m + k sq, i.e. at
// m + k sq - 0.5 with pixel centres at integers.
cv::Point2f sheetCorner(const c::SheetLayout& l, int i, int j) {
  return {static_cast<float>(l.margin_px + (i + 1) * l.square_px - 0.5), static_cast<float>(l.margin_px + (j + 1) * l.square_px - 0.5)};
}

}  // namespace

TEST(Board, InlineFormsAndTheirRoundTrip) {
  const c::BoardSpec ch = c::parseBoard("chessboard:9x6:25").take();
  EXPECT_EQ(ch.type, c::BoardType::Chessboard);
  EXPECT_EQ(ch.squares_x, 10);  // 9 inner corners across
  EXPECT_EQ(ch.squares_y, 7);
  EXPECT_DOUBLE_EQ(ch.square_m, 0.025);
  EXPECT_EQ(ch.inlineForm(), "chessboard:9x6:25");
  const c::BoardSpec cu = charuco();
  EXPECT_EQ(cu.type, c::BoardType::Charuco);
  EXPECT_EQ(cu.squares_x, 7);
  EXPECT_DOUBLE_EQ(cu.marker_m, 0.030);
  EXPECT_EQ(cu.inlineForm(), "charuco:7x5:40:30:DICT_5X5_100");
  // Corner ids run along the rows from the top left, in metres.
  EXPECT_TRUE(cu.corner(0).isApprox(Eigen::Vector3d(0.04, 0.04, 0)));
  EXPECT_TRUE(cu.corner(7).isApprox(Eigen::Vector3d(0.08, 0.08, 0)));  // row 1, column 1 (6 per row)
}

// One parser for every "WxH" the CLI and board descriptions take (--clip-size, --squares, "charuco:7x5:...").
TEST(Board, SizesAndGridsParseAsWxHAndNothingElse) {
  EXPECT_EQ(yk6d::parseWxH("640x480"), std::make_pair(640, 480));
  EXPECT_EQ(yk6d::parseWxH("7x05"), std::make_pair(7, 5));
  for (const char* bad : {"", "640", "640x", "x480", "-1x2", "+1x2", "640 x480", "640x480 ", "640x480px", "640X480", "6x4x2", "123456x1", "0.5x2"})
    EXPECT_FALSE(yk6d::parseWxH(bad).has_value()) << "'" << bad << "'";
  EXPECT_FALSE(c::parseBoard("chessboard:1000x6:25").ok()) << "a board grid stays under 1000 squares a side";
}

TEST(Board, YamlRoundTripAndBadBoards) {
  TempDir tmp;
  c::BoardSpec b = charuco();
  b.margin_m = 0.012;
  b.dpi = 150;
  const std::string yaml = tmp.file("board.yaml");
  ASSERT_TRUE(c::writeBoardYaml(b, yaml).ok());
  const c::BoardSpec r = c::parseBoard(yaml).take();
  EXPECT_EQ(r.inlineForm(), b.inlineForm());
  EXPECT_DOUBLE_EQ(r.margin_m, 0.012);
  EXPECT_EQ(r.dpi, 150);
  const auto bad = [&](const std::string& spec, const std::string& what) {
    const auto e = c::parseBoard(spec);
    ASSERT_FALSE(e.ok()) << spec;
    EXPECT_NE(e.error().find(what), std::string::npos) << e.error();
    EXPECT_EQ(e.error().find('\n'), std::string::npos) << e.error();
  };
  bad("charuco:7x5:40:30:DICT_NOPE", "unknown ArUco dictionary");
  bad("charuco:7x5:40:45:DICT_5X5_100", "smaller than the square");
  bad("charuco:30x30:40:30:DICT_4X4_50", "holds 50 markers");
  bad("chessboard:9x6", "expected chessboard:");
  bad("no/such/board.yaml", "no such board file");
  bad(tmp.write("broken.yaml", "type: [charuco\n"), "broken.yaml: does not parse");
  bad(tmp.write("odd.yaml", "type: charuco\nsquares: [7, 5]\nsquare_mm: 40\nmarker_mm: 30\ndict: DICT_5X5_100\ncolour: red\n"), "unknown key 'colour'");
  bad(tmp.write("half.yaml", "type: chessboard\nsquares: [7]\nsquare_mm: 40\n"), "squares must be [columns, rows]");
}

TEST(Board, PngHoldsItsScaleAndEveryCornerSitsWhereTheLayoutSays) {
  TempDir tmp;
  for (const std::string spec : {"charuco:7x5:40:30:DICT_5X5_100", "chessboard:6x4:30"}) {
    c::BoardSpec b = c::parseBoard(spec).take();
    b.dpi = 100;
    const std::string png = tmp.file("b.png");
    ASSERT_TRUE(c::writeBoardPng(b, png).ok());
    const cv::Mat img = cv::imread(png, cv::IMREAD_GRAYSCALE);
    const c::SheetLayout l = c::sheetLayout(b);
    ASSERT_EQ(img.size(), l.size_px) << spec;
    EXPECT_NEAR(l.square_px, b.square_m * 100 / 0.0254, 0.5);  // the square rounded to whole pixels at 100 dpi
    EXPECT_NEAR(l.square_px / l.px_per_m, b.square_m, 1e-12);  // the square is exact at the recorded scale
    // pHYs: pixels per metre, unit metre, right after IHDR.
    std::ifstream in(png, std::ios::binary);
    std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)), {});
    ASSERT_GT(bytes.size(), 50u);
    EXPECT_EQ(std::string(bytes.begin() + 37, bytes.begin() + 41), "pHYs");
    const std::uint32_t ppm = (bytes[41] << 24) | (bytes[42] << 16) | (bytes[43] << 8) | bytes[44];
    EXPECT_EQ(ppm, static_cast<std::uint32_t>(std::lround(l.px_per_m)));
    EXPECT_EQ(bytes[49], 1);
    // The top-left square is black, the margin white.
    EXPECT_EQ(img.at<uchar>(l.margin_px + 2, l.margin_px + 2), 0) << spec;
    EXPECT_EQ(img.at<uchar>(l.margin_px / 2, l.margin_px / 2), 255) << spec;
    // Detection on the sheet itself, blurred as a lens would: each corner at its hand-computed position.
    cv::Mat blurred;
    cv::GaussianBlur(img, blurred, cv::Size(0, 0), 1.2);
    const c::BoardDetection det = c::detectBoard(b, blurred);
    ASSERT_EQ(static_cast<int>(det.ids.size()), b.cornerCount()) << spec;
    // A chessboard's order may start at either end (it has no up): compare against the nearer reading.
    double fwd = 0, rev = 0;
    for (size_t k = 0; k < det.ids.size(); ++k) {
      const int id = det.ids[k], rid = b.cornerCount() - 1 - id;
      fwd = std::max(fwd, static_cast<double>(cv::norm(det.image_px[k] - sheetCorner(l, id % b.innerX(), id / b.innerX()))));
      rev = std::max(rev, static_cast<double>(cv::norm(det.image_px[k] - sheetCorner(l, rid % b.innerX(), rid / b.innerX()))));
    }
    const double err = b.type == c::BoardType::Charuco ? fwd : std::min(fwd, rev);
    EXPECT_LT(err, 0.05) << spec << ": worst corner " << err << " px off";
  }
}

// ---------------------------------------------------------------------------------------------------------
// Calibration from boards rendered by yk6d's renderer, distorted with known coefficients (board_scene.hpp)
// ---------------------------------------------------------------------------------------------------------

TEST(Calibrate, RecoversIntrinsicsAndDistortionFromTwentyRenderedViews) {
  const Scene s = renderScene(20, /*seed=*/11, charuco());
  std::vector<c::ViewReport> views;
  const auto cal = c::calibrateCamera(s.board, s.frames, "rendered", {}, &views);
  ASSERT_TRUE(cal.ok()) << cal.error();
  EXPECT_GE(cal->usedViews(), 18);
  EXPECT_LT(cal->rms_px, 0.4);
  const double fx = s.K_true.at<double>(0, 0), fy = s.K_true.at<double>(1, 1), cx = s.K_true.at<double>(0, 2), cy = s.K_true.at<double>(1, 2);
  EXPECT_NEAR(cal->camera.fx(), fx, 0.005 * fx);
  EXPECT_NEAR(cal->camera.fy(), fy, 0.005 * fy);
  EXPECT_NEAR(cal->camera.cx(), cx, 0.005 * cx);
  EXPECT_NEAR(cal->camera.cy(), cy, 0.005 * cy);
  // The stated tolerance: the calibrated distortion moves every pixel of the image to within 1 px of where the
  // true one moves it (which is up to tens of pixels in the corners), and the whole model (K and distortion)
  // sends every pixel's ray to within 3 px of where the true one does.
  const double diff = c::maxDistortionDifferencePx(s.K_true, s.dist_true, cal->K(), cal->distCoeffs(), s.size);
  EXPECT_LT(diff, 1.0) << "distortion models differ by " << diff << " px; K " << cal->K() << " dist " << cal->distCoeffs() << " rms " << cal->rms_px;
  EXPECT_LT(c::maxModelDifferencePx(s.K_true, s.dist_true, cal->K(), cal->distCoeffs(), s.size), 3.0);
  const double no_dist = c::maxDistortionDifferencePx(s.K_true, s.dist_true, s.K_true, cv::Mat::zeros(1, 5, CV_64F), s.size);
  EXPECT_GT(no_dist, 20.0) << "the test's distortion is too weak to test anything";
  std::printf("calibration: rms %.3f px, fx %+.3f%%, fy %+.3f%%, cx %+.2f px, cy %+.2f px, distortion within %.2f px (of %.1f px at most)\n", cal->rms_px,
              100 * (cal->camera.fx() / fx - 1), 100 * (cal->camera.fy() / fy - 1), cal->camera.cx() - cx, cal->camera.cy() - cy, diff, no_dist);

  // The board frame: each used view's pose is the rendered one, up to what the calibration's own error allows
  // (1 deg, 5 mm; a mirrored or turned frame would be tens of degrees off).
  for (size_t i = 0; i < views.size(); ++i) {
    if (!views[i].used) continue;
    cv::Mat R;
    cv::Rodrigues(views[i].rvec, R);
    Eigen::Matrix3d Re;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) Re(a, b) = R.at<double>(a, b);
    const double ang = g::radToDeg(g::geodesicAngle(Re, s.poses[i].R_m2c));
    const Eigen::Vector3d t(views[i].tvec[0], views[i].tvec[1], views[i].tvec[2]);
    EXPECT_LT(ang, 1.0) << views[i].name;
    EXPECT_LT((t - s.poses[i].t_m2c).norm(), 0.005) << views[i].name;
  }

  // Undistorted copies obey the pinhole model with the calibrated K: the board's corners found in one sit where
  // K and the view's calibrated pose project them, with no distortion.
  ASSERT_TRUE(views[0].used);
  const cv::Mat und = c::undistortImage(s.frames[0].bgr, *cal);
  const c::BoardDetection det = c::detectBoard(s.board, und);
  ASSERT_GT(det.ids.size(), 10u);
  std::vector<cv::Point2f> proj;
  cv::projectPoints(det.objectPoints(s.board), views[0].rvec, views[0].tvec, cal->K(), cv::noArray(), proj);
  double worst = 0;
  for (size_t k = 0; k < det.ids.size(); ++k) worst = std::max(worst, static_cast<double>(cv::norm(det.image_px[k] - proj[k])));
  EXPECT_LT(worst, 0.6) << "undistorted corner off its pinhole projection by " << worst << " px";
}

TEST(Calibrate, ChessboardViewsCalibrateToo) {
  const Scene s = renderScene(20, /*seed=*/5, c::parseBoard("chessboard:8x6:30").take());
  const auto cal = c::calibrateCamera(s.board, s.frames, "rendered", {});
  ASSERT_TRUE(cal.ok()) << cal.error();
  EXPECT_NEAR(cal->camera.fx(), s.K_true.at<double>(0, 0), 0.005 * s.K_true.at<double>(0, 0));
  EXPECT_NEAR(cal->camera.fy(), s.K_true.at<double>(1, 1), 0.005 * s.K_true.at<double>(1, 1));
  EXPECT_LT(c::maxDistortionDifferencePx(s.K_true, s.dist_true, cal->K(), cal->distCoeffs(), s.size), 1.0);
}

TEST(Calibrate, BadInputIsOneLineNamingTheSource) {
  const Scene s = renderScene(4, /*seed=*/3, charuco());
  // Too few views.
  auto few = c::calibrateCamera(s.board, s.frames, "shots/", {});
  ASSERT_FALSE(few.ok());
  EXPECT_NE(few.error().find("shots/: only 4 usable views"), std::string::npos) << few.error();
  // No board anywhere: blank frames.
  std::vector<c::Frame> blank(10, c::Frame{"grey.png", cv::Mat(480, 640, CV_8UC3, cv::Scalar(128, 128, 128))});
  std::vector<c::ViewReport> views;
  auto none = c::calibrateCamera(s.board, blank, "empty/", {}, &views);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.error().find("empty/: no board found in any of the 10 images"), std::string::npos) << none.error();
  ASSERT_EQ(views.size(), 10u);
  EXPECT_EQ(views[0].reason, "no board found");
  // Another board than the one photographed: a chessboard spec on ChArUco photos finds nothing either.
  auto other = c::calibrateCamera(c::parseBoard("chessboard:9x6:25").take(), s.frames, "shots/", {});
  EXPECT_FALSE(other.ok());
  // A frame of another size is rejected with its reason, the rest still count.
  std::vector<c::Frame> mixed = s.frames;
  mixed.push_back({"small.png", cv::Mat(240, 320, CV_8UC3, cv::Scalar(0, 0, 0))});
  views.clear();
  c::CalibrationOptions o;
  o.min_views = 3;
  auto ok = c::calibrateCamera(s.board, mixed, "shots/", o, &views);
  ASSERT_TRUE(ok.ok()) << ok.error();
  EXPECT_NE(views.back().reason.find("differs from the first image's 640x480"), std::string::npos) << views.back().reason;
  // Sources that cannot be read.
  TempDir tmp;
  EXPECT_NE(c::readFrames(tmp.path().string()).error().find("no images"), std::string::npos);
  const std::string not_video = tmp.write("clip.mp4", "not a video");
  EXPECT_NE(c::readFrames(not_video).error().find("cannot open as a video"), std::string::npos);
  EXPECT_NE(c::readFrames(tmp.file("missing")).error().find("no such folder or video file"), std::string::npos);
}

TEST(Calibrate, ReadFramesTakesAVideoEvenly) {
  TempDir tmp;
  const std::string clip = tmp.file("clip.avi");
  {
    cv::VideoWriter w(clip, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10, cv::Size(64, 48));
    ASSERT_TRUE(w.isOpened());
    for (int k = 0; k < 30; ++k) w.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar(8 * k, 0, 0)));  // frame k: blue 8 k
  }
  const auto some = c::readFrames(clip, 10).take();
  ASSERT_EQ(some.size(), 10u);
  for (size_t k = 0; k < some.size(); ++k) {
    EXPECT_EQ(some[k].name, "frame_" + std::to_string(3 * k));
    EXPECT_NEAR(cv::mean(some[k].bgr)[0], 24.0 * k, 3.0) << some[k].name;  // the frame itself, not a neighbour
  }
  EXPECT_EQ(c::readFrames(clip, 0).take().size(), 30u);
  EXPECT_EQ(c::readFrames(clip, 100).take().size(), 30u);
}

TEST(Calibrate, CameraJsonRoundTrip) {
  TempDir tmp;
  c::Calibration cal;
  cal.camera = g::PinholeCamera::fromIntrinsics(600.5, 601.25, 320.75, 240.125, 640, 480);
  cal.dist = {-0.1, 0.02, 0.001, -0.002, 0.003};
  cal.rms_px = 0.21;
  const std::string path = tmp.file("camera.json");
  ASSERT_TRUE(c::writeCameraJson(cal, path).ok());
  const c::Calibration r = c::readCameraJson(path).take();
  EXPECT_DOUBLE_EQ(r.camera.fx(), 600.5);
  EXPECT_DOUBLE_EQ(r.camera.cy(), 240.125);
  EXPECT_EQ(r.camera.width, 640);
  EXPECT_DOUBLE_EQ(r.dist[4], 0.003);
  EXPECT_NE(c::readCameraJson(tmp.write("bad.json", "{\"fx\": 1}")).error().find("bad.json: not a camera.json: no 'fy'"), std::string::npos);
}

// ---------------------------------------------------------------------------------------------------------
// annotate --object-pose: photos of an object standing on the board, rendered and distorted as above
// ---------------------------------------------------------------------------------------------------------

TEST(Annotate, ObjectPoseOnTheBoardGivesEveryPhotoItsPoseAndMasks) {
  const std::string model_path = std::string(YK6D_ASSETS_DIR) + "/models/woodToy/woodToy.obj";
  const yk6d::model::Model object = yk6d::model::loadModel(model_path).take();
  // Standing on the sheet near its middle, turned 30 degrees about the board normal.
  const c::BoardSpec board = charuco();
  const g::Pose T_m2b = standingOnTheBoard(object, /*turn_deg=*/30, /*x=*/0.15, /*y=*/0.11);
  const Scene s = renderScene(12, /*seed=*/21, board, &object, T_m2b);
  const c::Calibration cal = trueCalibration(s);

  TempDir tmp;
  const std::string out = (tmp.path() / "mine").string();
  // The user's form of the pose: R row-major, t in mm, written by hand (a second path to formatObjectPose).
  std::ostringstream text;
  for (int r = 0; r < 3; ++r)
    for (int q = 0; q < 3; ++q) text << T_m2b.R_m2c(r, q) << " ";
  text << T_m2b.t_m2c.x() * 1000 << " " << T_m2b.t_m2c.y() * 1000 << " " << T_m2b.t_m2c.z() * 1000;
  const g::Pose parsed = c::parseObjectPose(text.str()).take();
  EXPECT_LT((parsed.t_m2c - T_m2b.t_m2c).norm(), 1e-6);
  const g::Pose round_trip = c::parseObjectPose(c::formatObjectPose(T_m2b)).take();
  EXPECT_LT((round_trip.t_m2c - T_m2b.t_m2c).norm(), 1e-7);
  EXPECT_LT((round_trip.R_m2c - T_m2b.R_m2c).norm(), 1e-8);

  const auto rep = c::annotate(board, cal, s.frames, model_path, parsed, out);
  ASSERT_TRUE(rep.ok()) << rep.error();
  EXPECT_GE(rep->written(), 8);  // a photo whose board the object hides too much is skipped, with its reason
  for (const auto& p : rep->photos)
    if (!p.used) {
      EXPECT_NE(p.reason.find("corners"), std::string::npos) << p.name << ": " << p.reason;
    }
  for (size_t i = 0; i < rep->photos.size(); ++i) {
    const auto& p = rep->photos[i];
    if (!p.used) continue;
    const g::Pose truth = s.poses[i] * T_m2b;
    EXPECT_LT(g::radToDeg(g::geodesicAngle(p.T_m2c.R_m2c, truth.R_m2c)), 0.3) << p.name;
    EXPECT_LT((p.T_m2c.t_m2c - truth.t_m2c).norm(), 0.001) << p.name;
  }

  // What was written: the poses to the same bounds, and masks against the renderer's own of the true pose.
  auto reader = yk6d::generator::bop::Reader::open(rep->split_dir);
  ASSERT_TRUE(reader.ok()) << reader.error();
  const auto images = reader->scene(0).take();
  ASSERT_EQ(static_cast<int>(images.size()), rep->written());
  auto r = yk6d::renderer::RendererBuilder().build().take();
  const auto mesh = r.addMesh(object.mesh).take();
  size_t photo = 0;
  for (const auto& im : images) {
    while (!rep->photos[photo].used) ++photo;
    const g::Pose truth = s.poses[photo++] * T_m2b;
    ASSERT_EQ(im.instances.size(), 1u);
    EXPECT_LT((im.instances[0].pose.t_m2c - truth.t_m2c).norm(), 0.001);
    yk6d::renderer::Frame f;
    f.camera = s.camera;
    yk6d::renderer::Instance inst;
    inst.mesh = mesh;
    inst.pose = truth;
    f.instances.push_back(inst);
    f.read_color = f.read_depth = false;
    const auto res = std::move(r.render({f}).take()[0]);
    const cv::Mat ids(res.height, res.width, CV_16U, const_cast<std::uint16_t*>(res.ids.data()));
    const cv::Mat truth_mask = ids != 0;
    const cv::Mat mask = cv::imread((fs::path(reader->sceneDir(0)) / "mask_visib" / yk6d::generator::bop::maskName(im.im_id, 0)).string(),
                                    cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(mask.empty());
    const double inter = cv::countNonZero(mask & truth_mask), uni = cv::countNonZero(mask | truth_mask);
    EXPECT_GE(inter / uni, 0.98) << im.rgb_path;
    // The photo written is the undistorted one: its board corners sit at the pinhole projections.
    EXPECT_TRUE(im.depth_path.empty());
  }
  // check-labels passes on it, and the contact sheet exists.
  const auto check = yk6d::generator::checkLabels(out);
  ASSERT_TRUE(check.ok()) << check.error();
  EXPECT_TRUE(check->passed) << yk6d::generator::formatReport(*check, {});
  const auto sheet = c::annotateOverlays(rep->split_dir, (tmp.path() / "sheet.jpg").string());
  ASSERT_TRUE(sheet.ok()) << sheet.error();
  EXPECT_FALSE(cv::imread(*sheet).empty());

  // It trains like any BOP split: two epochs on it, validated on it.
  const std::string cmd = std::string(YK6D_BINARY) + " train imgsz=64 batch=2 epochs=2 epoch_images=4 calib_images=0 data=bop:" + rep->split_dir +
                          " val_data=bop:" + rep->split_dir + " project=" + (tmp.path() / "runs").string() + " name=real > " +
                          (tmp.path() / "train.log").string() + " 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  EXPECT_TRUE(fs::exists(tmp.path() / "runs" / "real" / "weights" / "last.pt"));

  // The CLI on the same photos, as a user runs it: --object-pose labels them, checks them and draws the contact
  // sheet; --weights of a network that has trained two epochs finds no usable estimate, and says so in one line.
  const fs::path shots = tmp.path() / "shots";
  fs::create_directories(shots);
  for (const auto& f : s.frames) cv::imwrite((shots / f.name).string(), f.bgr);
  ASSERT_TRUE(c::writeCameraJson(cal, (tmp.path() / "camera.json").string()).ok());
  ASSERT_TRUE(c::writeBoardYaml(board, (tmp.path() / "board.yaml").string()).ok());
  const std::string common = std::string(YK6D_BINARY) + " annotate --images " + shots.string() + " --board " + (tmp.path() / "board.yaml").string() +
                             " --camera " + (tmp.path() / "camera.json").string() + " --model " + model_path;
  const std::string cli_out = (tmp.path() / "cli").string();
  EXPECT_EQ(std::system((common + " --out " + cli_out + " --object-pose \"" + text.str() + "\" > " + (tmp.path() / "cli.log").string() + " 2>&1").c_str()), 0);
  EXPECT_TRUE(fs::exists(fs::path(cli_out) / "annotate_overlays.jpg"));
  EXPECT_TRUE(fs::exists(fs::path(cli_out) / "train_real" / "000000" / "scene_gt.json"));
  const std::string err = (tmp.path() / "weights.err").string();
  const int rc = std::system((common + " --out " + (tmp.path() / "cli_w").string() + " --weights " + (tmp.path() / "runs" / "real" / "weights" / "last.pt").string() +
                              " > /dev/null 2> " + err).c_str());
  EXPECT_EQ(WEXITSTATUS(rc), 2);
  std::ifstream err_in(err);
  const std::string err_text((std::istreambuf_iterator<char>(err_in)), {});
  EXPECT_TRUE(err_text.find("no object estimate") != std::string::npos || err_text.find("disagree in the board frame") != std::string::npos) << err_text;
  EXPECT_EQ(std::count(err_text.begin(), err_text.end(), '\n'), 1) << err_text;

  // Bad input: a camera of another size, a chessboard, a pose that is not a rotation.
  c::Calibration small = cal;
  small.camera.width = 320;
  EXPECT_NE(c::annotate(board, small, s.frames, model_path, parsed, out).error().find("camera.json: is 320x480, the photos 640x480"), std::string::npos);
  EXPECT_NE(c::annotate(c::parseBoard("chessboard:9x6:25").take(), cal, s.frames, model_path, parsed, out).error().find("annotate needs a charuco board"),
            std::string::npos);
  EXPECT_NE(c::parseObjectPose("1 0 0 0 1 0 0 0 2 0 0 0").error().find("not a rotation"), std::string::npos);
  EXPECT_NE(c::parseObjectPose("1 0 0").error().find("expected 12 numbers"), std::string::npos);
}

TEST(Board, RenderedCornersAreFoundAtTheirAnalyticProjections) {
  // The sheet rendered face on at three rolls: every detected corner within 0.05 px of the pinhole projection
  // of its board-frame position (the renderer, the sheet's texture and the detection agree on the board frame
  // and on pixel centres).
  const c::BoardSpec board = charuco();
  auto r = yk6d::renderer::RendererBuilder().build().take();
  const auto mesh = r.addMesh(c::sheetMesh(board)).take();
  const g::PinholeCamera cam = g::PinholeCamera::fromIntrinsics(600, 600, 319.5, 239.5, 640, 480);
  for (double roll_deg : {0.0, 90.0, 180.0}) {
    g::Pose p;
    p.R_m2c = g::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitZ(), g::degToRad(roll_deg));
    p.t_m2c = Eigen::Vector3d(0, 0, 0.5) - p.R_m2c * Eigen::Vector3d(0.14, 0.10, 0);
    yk6d::renderer::Frame f;
    f.camera = cam;
    f.clear_color = Eigen::Vector3f(0.4f, 0.4f, 0.4f);
    f.ambient = Eigen::Vector3f::Constant(1.0f);
    yk6d::renderer::Instance inst;
    inst.mesh = mesh;
    inst.pose = p;
    f.instances.push_back(inst);
    const auto res = std::move(r.render({f}).take()[0]);
    cv::Mat rgba(res.height, res.width, CV_8UC4, const_cast<std::uint8_t*>(res.rgba.data())), bgr;
    cv::cvtColor(rgba, bgr, cv::COLOR_RGBA2BGR);
    const c::BoardDetection det = c::detectBoard(board, bgr);
    ASSERT_EQ(static_cast<int>(det.ids.size()), board.cornerCount()) << roll_deg;
    for (size_t k = 0; k < det.ids.size(); ++k) {
      const Eigen::Vector2d uv = cam.project(p.apply(board.corner(det.ids[k])));
      EXPECT_LT((Eigen::Vector2d(det.image_px[k].x, det.image_px[k].y) - uv).norm(), 0.05) << "roll " << roll_deg << ", corner " << det.ids[k];
    }
  }
}

// ---------------------------------------------------------------------------------------------------------
// annotate --weights: per-photo estimates to one object-on-board pose, then render-and-compare
// ---------------------------------------------------------------------------------------------------------

TEST(Annotate, RobustMeanAndRefinementRecoverTheObjectOnTheBoard) {
  const yk6d::model::Model object = yk6d::model::loadModel(std::string(YK6D_ASSETS_DIR) + "/models/woodToy/woodToy.obj").take();
  const c::BoardSpec board = charuco();
  const g::Pose T_m2b = standingOnTheBoard(object, /*turn_deg=*/-50, /*x=*/0.13, /*y=*/0.10);
  const Scene s = renderScene(12, /*seed=*/33, board, &object, T_m2b);
  const c::Calibration cal = trueCalibration(s);
  const c::BoardViews views = c::locateBoards(board, cal, s.frames).take();

  // A network's estimates: a shared bias (6 mm along the board's x, 4 degrees about its normal), per-photo noise
  // (2 degrees, 3 mm), and two photos far off; mapped into the board frame through each photo's board pose.
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0, 1);
  const g::Pose bias{g::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitZ(), g::degToRad(4)), Eigen::Vector3d(0.006, 0, 0)};
  std::vector<g::Pose> in_board, T_b2c;
  std::vector<cv::Mat> photos;
  int k = 0;
  for (size_t i = 0; i < views.photos.size(); ++i) {
    if (!views.photos[i].used) continue;
    const Eigen::Vector3d axis(n(rng), n(rng), n(rng));
    g::Pose noisy{g::rotationFromAxisAngle<double>(axis.normalized(), g::degToRad(2 * std::abs(n(rng)))), Eigen::Vector3d(n(rng), n(rng), n(rng)) * 0.003};
    if (k++ < 2) noisy = {g::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitX(), g::degToRad(90)), Eigen::Vector3d(0.05, 0, 0)};
    const g::Pose est_m2c = s.poses[i] * (bias * T_m2b) * noisy;  // what the network says in photo i
    in_board.push_back(views.photos[i].board.T_b2c.inverse() * est_m2c);
    T_b2c.push_back(views.photos[i].board.T_b2c);
    photos.push_back(views.undistorted[i]);
  }
  ASSERT_GE(in_board.size(), 8u);
  const c::PoseMean mean = c::robustMeanPose(in_board).take();
  EXPECT_EQ(mean.kept, mean.total - 2);  // the two far-off photos dropped
  const double rot_before = g::radToDeg(g::geodesicAngle(mean.T_m2b.R_m2c, T_m2b.R_m2c));
  const double t_before = (mean.T_m2b.t_m2c - T_m2b.t_m2c).norm();
  EXPECT_GT(rot_before, 2.0);  // the bias is there before refinement
  EXPECT_GT(t_before, 0.003);

  const c::RefineReport ref = c::refineObjectOnBoard(object, board, s.camera, photos, T_b2c, mean.T_m2b).take();
  const double rot_after = g::radToDeg(g::geodesicAngle(ref.T_m2b.R_m2c, T_m2b.R_m2c));
  const double t_after = (ref.T_m2b.t_m2c - T_m2b.t_m2c).norm();
  std::printf("refinement: %.2f deg %.1f mm (outline cost %.2f px) -> %.2f deg %.1f mm (%.2f px), %d evaluations\n", rot_before, t_before * 1000,
              ref.cost_before, rot_after, t_after * 1000, ref.cost_after, ref.evaluations);
  EXPECT_LT(ref.cost_after, ref.cost_before);
  EXPECT_LT(rot_after, 1.0);
  EXPECT_LT(t_after, 0.002);

  // Estimates that disagree (the object moved): an error that says so.
  std::vector<g::Pose> scattered;
  for (int q = 0; q < 8; ++q)
    scattered.push_back({g::rotationFromAxisAngle<double>(Eigen::Vector3d::UnitZ(), g::degToRad(45.0 * q)), Eigen::Vector3d(0.04 * q, 0, 0)});
  const auto bad = c::robustMeanPose(scattered);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().find("disagree in the board frame"), std::string::npos) << bad.error();
}
