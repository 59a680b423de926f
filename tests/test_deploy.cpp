// The embedding API (yk6d/yk6d.hpp) and `yk6d predict` on videos. A tiny checkpoint is trained by the CLI;
// then PoseEstimator is checked against a second path, the CLI's predict (BOP results CSV), on the same
// images and on a video's frames.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <yk6d/yk6d.hpp>

#include "yk6d/core/csv.hpp"
#include "temp_dir.hpp"

namespace fs = std::filesystem;

namespace {

const std::string kBin = YK6D_BINARY;
const std::string kCamera = "143.1,143.4,80,60,160,120";  // the generated images' intrinsics (fx,fy,cx,cy,w,h)

Eigen::Matrix3d cameraK() {
  Eigen::Matrix3d K;
  K << 143.1, 0, 80, 0, 143.4, 60, 0, 0, 1;
  return K;
}

// Runs the CLI; returns its exit code, stderr in `err`.
int run(const std::string& args, std::string* err = nullptr) {
  const fs::path err_file = fs::temp_directory_path() / ("yk6d_test_deploy_err_" + std::to_string(::getpid()));
  const int rc = std::system((kBin + " " + args + " >/dev/null 2>" + err_file.string()).c_str());
  if (err) {
    std::ifstream in(err_file);
    err->assign(std::istreambuf_iterator<char>(in), {});
  }
  fs::remove(err_file);
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

struct Row {
  int obj_id = 0;
  double score = 0;
  Eigen::Matrix3d R;
  Eigen::Vector3d t_m;
};

// BOP results CSV rows by (scene_id, im_id), in file order.
std::map<std::pair<int, int>, std::vector<Row>> readResults(const fs::path& path) {
  std::map<std::pair<int, int>, std::vector<Row>> out;
  const auto rows = yk6d::csv::readFile(path.string()).take();
  for (size_t i = 1; i < rows.size(); ++i) {  // row 0: the header
    const auto& f = rows[i].cells;
    Row r;
    r.obj_id = std::stoi(f.at(2));
    r.score = std::stod(f.at(3));
    std::istringstream R(f.at(4)), t(f.at(5));
    for (int k = 0; k < 9; ++k) R >> r.R(k / 3, k % 3);
    for (int k = 0; k < 3; ++k) t >> r.t_m[k];
    r.t_m /= 1000.0;
    out[{std::stoi(f.at(0)), std::stoi(f.at(1))}].push_back(r);
  }
  return out;
}

void expectSame(const std::vector<yk6d::ObjectPose>& api, const std::vector<Row>& cli) {
  ASSERT_EQ(api.size(), cli.size());
  for (size_t i = 0; i < api.size(); ++i) {
    SCOPED_TRACE("pose " + std::to_string(i));
    EXPECT_EQ(api[i].obj_id, cli[i].obj_id);
    EXPECT_NEAR(api[i].score, cli[i].score, 1e-7);
    EXPECT_LT((api[i].R_m2c - cli[i].R).norm(), 1e-6);
    EXPECT_LT((api[i].t_m2c - cli[i].t_m).norm(), 1e-8);
  }
}

class Deploy : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = yk6d::test::removeAtExit(fs::temp_directory_path() / ("yk6d_test_deploy_" + std::to_string(::getpid())));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    const std::string gen = " width=160 height=120 fx=143.1 fy=143.4 cx=80 cy=60 d_min=0.3 d_max=0.5 renderers=1";
    std::string err;
    ASSERT_EQ(run("train imgsz=64 batch=2 epochs=1 epoch_images=2 val_images=1 project=" + (dir_ / "runs").string() +
                      " name=tiny calib_images=8 gen.width=160 gen.height=120 gen.fx=143.1 gen.fy=143.4 gen.cx=80 gen.cy=60 gen.d_min=0.3 gen.d_max=0.5 gen.renderers=1",
                  &err),
              0)
        << err;
    ASSERT_EQ(run("generate --out " + (dir_ / "data").string() + " --count 3 --seed 5" + gen, &err), 0) << err;
    for (const auto& e : fs::recursive_directory_iterator(dir_ / "data"))
      if (e.path().parent_path().filename() == "rgb") images_.push_back(e.path().string());
    std::sort(images_.begin(), images_.end());
    ASSERT_EQ(images_.size(), 3u);
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }

  static std::string weights() { return (dir_ / "runs" / "tiny" / "weights" / "best.pt").string(); }
  static yk6d::PoseEstimator estimator() {
    yk6d::EstimatorOptions o;
    o.conf = 0;  // every candidate (up to max_det): many poses to compare
    return yk6d::PoseEstimator::load(weights(), o);
  }

  static fs::path dir_;
  static std::vector<std::string> images_;
};
fs::path Deploy::dir_;
std::vector<std::string> Deploy::images_;

TEST_F(Deploy, EstimatorMatchesPredictOnImages) {
  std::string err;
  ASSERT_EQ(run("predict --weights " + weights() + " --source " + images_[0] + " " + images_[1] + " " + images_[2] + " --camera " + kCamera +
                    " --conf 0 --save-csv --project " + (dir_ / "pred").string() + " --name img",
                &err),
            0)
      << err;
  const auto cli = readResults(dir_ / "pred" / "img" / "results.csv");
  const auto est = estimator();
  EXPECT_EQ(est.conf(), 0);
  EXPECT_EQ(est.imgsz(), 64);
  ASSERT_EQ(est.objects().size(), 1u);
  for (int i = 0; i < 3; ++i) {
    SCOPED_TRACE(images_[static_cast<size_t>(i)]);
    const cv::Mat bgr = cv::imread(images_[static_cast<size_t>(i)], cv::IMREAD_COLOR);
    const auto poses = est.estimate(bgr, cameraK());
    ASSERT_FALSE(poses.empty());
    for (size_t k = 1; k < poses.size(); ++k) EXPECT_GE(poses[k - 1].score, poses[k].score);
    EXPECT_EQ(poses[0].name, est.objects()[0].second);
    expectSame(poses, cli.at({0, i}));
    // The same K as an OpenCV matrix, and the image with an alpha channel, give the same poses.
    cv::Mat bgra;
    cv::cvtColor(bgr, bgra, cv::COLOR_BGR2BGRA);
    const auto again = est.estimate(bgra, cv::Matx33d(143.1, 0, 80, 0, 143.4, 60, 0, 0, 1));
    ASSERT_EQ(again.size(), poses.size());
    EXPECT_EQ(again[0].t_m2c, poses[0].t_m2c);
  }
}

TEST_F(Deploy, BadInputIsAClearError) {
  try {
    (void)yk6d::PoseEstimator::load((dir_ / "missing.pt").string());
    ADD_FAILURE() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("missing.pt"), std::string::npos) << e.what();
  }
  const auto est = estimator();
  EXPECT_THROW((void)est.estimate(cv::Mat(), cameraK()), std::invalid_argument);
  Eigen::Matrix3d bad = cameraK();
  bad(0, 0) = 0;
  EXPECT_THROW((void)est.estimate(cv::Mat(120, 160, CV_8UC3, cv::Scalar::all(0)), bad), std::invalid_argument);
  bad = cameraK();
  bad(2, 2) = 2;
  EXPECT_THROW((void)est.estimate(cv::Mat(120, 160, CV_8UC3, cv::Scalar::all(0)), bad), std::invalid_argument);
  EXPECT_THROW((void)est.estimate(cv::Mat(120, 160, CV_32FC3, cv::Scalar::all(0)), cameraK()), std::invalid_argument);

  std::string err;
  EXPECT_EQ(run("predict --weights " + weights() + " --source " + (dir_ / "nosuch.mp4").string() + " --camera " + kCamera, &err), 2);
  EXPECT_NE(err.find("nosuch.mp4"), std::string::npos) << err;
  const fs::path junk = dir_ / "junk.avi";
  std::ofstream(junk) << "not a video";
  EXPECT_EQ(run("predict --weights " + weights() + " --source " + junk.string() + " --camera " + kCamera, &err), 2);
  EXPECT_NE(err.find("junk.avi"), std::string::npos) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 2) << "the threshold line and one error line: " << err;
  // A camera that does not exist.
  EXPECT_EQ(run("predict --weights " + weights() + " --source 57 --camera " + kCamera, &err), 2);
  EXPECT_NE(err.find("57: cannot open this camera"), std::string::npos) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 2) << err;
}

TEST_F(Deploy, VideoGivesOneJsonLinePerFrameAndAnAnnotatedVideo) {
  const fs::path video = dir_ / "clip.avi";
  {
    cv::VideoWriter w(video.string(), cv::CAP_OPENCV_MJPEG, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 5, cv::Size(160, 120));
    ASSERT_TRUE(w.isOpened());
    for (const auto& p : images_) w.write(cv::imread(p, cv::IMREAD_COLOR));
  }
  std::string err;
  const fs::path out = dir_ / "pred" / "video";
  ASSERT_EQ(run("predict --weights " + weights() + " --source " + video.string() + " --camera " + kCamera + " --conf 0 --save-csv --project " +
                    (dir_ / "pred").string() + " --name video",
                &err),
            0)
      << err;
  for (const auto& e : fs::directory_iterator(out)) EXPECT_EQ(e.path().string().find(".partial"), std::string::npos) << e.path();

  // One JSON line per frame, numbered, with the poses of that frame.
  std::ifstream jl(out / "clip.jsonl");
  std::string line;
  std::vector<nlohmann::json> lines;
  while (std::getline(jl, line)) lines.push_back(nlohmann::json::parse(line));
  ASSERT_EQ(lines.size(), 3u);
  const auto cli = readResults(out / "results.csv");
  const auto est = estimator();
  cv::VideoCapture cap(video.string());
  for (int i = 0; i < 3; ++i) {
    SCOPED_TRACE("frame " + std::to_string(i));
    EXPECT_EQ(lines[static_cast<size_t>(i)]["frame"].get<int>(), i);
    cv::Mat frame;
    ASSERT_TRUE(cap.read(frame));
    const auto poses = est.estimate(frame, cameraK());  // the frame as decoded, not the PNG (MJPG is lossy)
    expectSame(poses, cli.at({1, i}));  // the first video is scene 1
    const auto& jp = lines[static_cast<size_t>(i)]["poses"];
    ASSERT_EQ(jp.size(), poses.size());
    EXPECT_NEAR(jp[0]["t_m2c"][2].get<double>(), poses[0].t_m2c.z(), 1e-9);
    EXPECT_EQ(jp[0]["obj_id"].get<int>(), poses[0].obj_id);
  }

  // The annotated video has the source's frames and size.
  cv::VideoCapture annotated((out / "clip.mp4").string());
  ASSERT_TRUE(annotated.isOpened());
  int frames = 0;
  cv::Mat f;
  while (annotated.read(f)) {
    EXPECT_EQ(f.size(), cv::Size(160, 120));
    ++frames;
  }
  EXPECT_EQ(frames, 3);

  // --max-frames stops early.
  ASSERT_EQ(run("predict --weights " + weights() + " --source " + video.string() + " --camera " + kCamera + " --max-frames 2 --project " +
                    (dir_ / "pred").string() + " --name two",
                &err),
            0)
      << err;
  std::ifstream two(dir_ / "pred" / "two" / "clip.jsonl");
  int n = 0;
  while (std::getline(two, line)) ++n;
  EXPECT_EQ(n, 2);

  // --no-save: the poses only (the JSON lines, the same as above), no video.
  ASSERT_EQ(run("predict --weights " + weights() + " --source " + video.string() + " --camera " + kCamera + " --conf 0 --no-save --project " +
                    (dir_ / "pred").string() + " --name poses",
                &err),
            0)
      << err;
  EXPECT_FALSE(fs::exists(dir_ / "pred" / "poses" / "clip.mp4"));
  std::ifstream poses_only(dir_ / "pred" / "poses" / "clip.jsonl");
  std::vector<nlohmann::json> plain;
  while (std::getline(poses_only, line)) plain.push_back(nlohmann::json::parse(line));
  ASSERT_EQ(plain.size(), lines.size());
  for (size_t i = 0; i < plain.size(); ++i) EXPECT_EQ(plain[i]["poses"], lines[i]["poses"]) << "frame " << i;
}

}  // namespace
