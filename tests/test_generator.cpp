// Generator: determinism, shards, resume after SIGKILL, and labels checked against the files on disk.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <signal.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <future>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>
#include <thread>

#include "yk6d/generator/augment.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/generator/bop_source.hpp"
#include "yk6d/generator/check_labels.hpp"
#include "yk6d/generator/config.hpp"
#include "yk6d/generator/backgrounds.hpp"
#include "yk6d/generator/generator.hpp"
#include "yk6d/generator/pipeline.hpp"
#include "yk6d/generator/shard.hpp"
#include "yk6d/geometry/keypoints.hpp"
#include "yk6d/model/assets.hpp"
#include "yk6d/model/model.hpp"
#include "yk6d/model/simplify.hpp"
#include "yk6d/renderer/renderer.hpp"
#include "temp_dir.hpp"

using namespace yk6d;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Small, fast settings: 3 scenes of 5 images at 320x240.
const std::vector<std::string> kArgs = {"width=320", "height=240", "fx=286.2", "fy=286.8", "cx=162.6", "cy=121.0",
                                        "images_per_scene=5", "distractors=[tetrapak,iphone]", "inplane_rotation=20"};
constexpr int kCount = 13;

fs::path tempDir(const std::string& name) {
  fs::path p = yk6d::test::removeAtExit(fs::temp_directory_path() / ("yk6d_test_gen_" + std::to_string(::getpid()) + "_" + name));
  fs::remove_all(p);
  return p;
}

// Runs the CLI; returns its exit status.
int runCli(const std::vector<std::string>& args) {
  std::string cmd = std::string(YK6D_BINARY);
  for (const auto& a : args) cmd += " '" + a + "'";
  cmd += " > /dev/null 2>&1";
  return WEXITSTATUS(std::system(cmd.c_str()));
}

std::vector<std::string> generateArgs(const fs::path& out, const std::vector<std::string>& extra = {}) {
  std::vector<std::string> a = {"generate", "--out", out.string(), "--count", std::to_string(kCount), "--seed", "7"};
  a.insert(a.end(), kArgs.begin(), kArgs.end());
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

std::string readFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// Relative path -> contents of every file under root except the settings file.
std::map<std::string, std::string> tree(const fs::path& root) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file()) out[fs::relative(e.path(), root).string()] = readFile(e.path());
  return out;
}

// The reference dataset, generated once per test process and removed at exit.
const fs::path& reference() {
  struct Ref {
    fs::path dir = tempDir("ref");
    Ref() { EXPECT_EQ(runCli(generateArgs(dir, {"threads=1"})), 0); }
    ~Ref() { fs::remove_all(dir); }
  };
  static Ref ref;
  return ref.dir;
}

}  // namespace

TEST(Generator, IdenticalWhateverTheThreadCount) {
  const fs::path d = tempDir("threads2");
  ASSERT_EQ(runCli(generateArgs(d, {"threads=2"})), 0);
  auto a = tree(reference()), b = tree(d);
  a.erase("yk6d_generate.yaml");  // records threads=1 vs threads=2
  b.erase("yk6d_generate.yaml");
  ASSERT_EQ(a.size(), b.size());
  ASSERT_GT(a.size(), static_cast<size_t>(kCount * 4));
  for (const auto& [path, bytes] : a) {
    ASSERT_TRUE(b.count(path)) << path;
    EXPECT_TRUE(b[path] == bytes) << path << " differs";
  }
  fs::remove_all(d);
}

TEST(Generator, ShardsAreDisjointAndComplete) {
  const fs::path s0 = tempDir("shard0"), s1 = tempDir("shard1");
  ASSERT_EQ(runCli(generateArgs(s0, {"threads=1", "--shard", "0/2"})), 0);
  ASSERT_EQ(runCli(generateArgs(s1, {"threads=1", "--shard", "1/2"})), 0);
  const fs::path split = "train_synt";
  std::set<std::string> scenes0, scenes1;
  for (const auto& e : fs::directory_iterator(s0 / split)) scenes0.insert(e.path().filename());
  for (const auto& e : fs::directory_iterator(s1 / split)) scenes1.insert(e.path().filename());
  EXPECT_EQ(scenes0, (std::set<std::string>{"000000", "000002"}));
  EXPECT_EQ(scenes1, (std::set<std::string>{"000001"}));
  // Merging by copying scene folders gives the unsharded dataset.
  auto ref = tree(reference() / split);
  auto t0 = tree(s0 / split), t1 = tree(s1 / split);
  size_t n = 0;
  for (auto* t : {&t0, &t1})
    for (const auto& [path, bytes] : *t) {
      ASSERT_TRUE(ref.count(path)) << path;
      EXPECT_TRUE(ref[path] == bytes) << path;
      ++n;
    }
  EXPECT_EQ(n, ref.size());
  // A shard resumed after a kill removes the temporaries left in its own scenes only: the other shards of the
  // job may be writing theirs into the same folder.
  const fs::path own = s0 / split / "000000" / "rgb" / "000001.jpg.tmp.4242.7", other = s0 / split / "000001" / "000003.png.tmp.4243.7";
  fs::create_directories(other.parent_path());
  std::ofstream(own) << "half";
  std::ofstream(other) << "live";
  ASSERT_EQ(runCli(generateArgs(s0, {"threads=1", "--shard", "0/2"})), 0);
  EXPECT_FALSE(fs::exists(own));
  EXPECT_TRUE(fs::exists(other));
  fs::remove_all(s0);
  fs::remove_all(s1);
}

// --shard auto over fake scheduler environments: each row's variables, --shards, and the shard (or the error).
TEST(Shard, AutoMapsEachSchedulersVariables) {
  using Env = std::map<std::string, std::string>;
  struct Row {
    const char* what;
    Env env;
    std::string spec;
    int shards;
    int index, count;      // expected, when error is empty
    std::string error;     // expected substring of the error
  };
  const std::vector<Row> rows = {
      {"explicit I/N", {}, "2/4", 0, 2, 4, ""},
      {"explicit I/N ignores the scheduler", {{"SLURM_ARRAY_TASK_ID", "1"}, {"SLURM_ARRAY_TASK_COUNT", "4"}}, "3/4", 0, 3, 4, ""},
      {"explicit I/N against --shards", {}, "1/4", 3, 0, 0, "disagree"},
      {"bad I/N", {}, "4/4", 0, 0, 0, "expected I/N"},
      {"Slurm --array=0-3", {{"SLURM_ARRAY_TASK_ID", "2"}, {"SLURM_ARRAY_TASK_COUNT", "4"}, {"SLURM_ARRAY_TASK_MIN", "0"}}, "auto", 0, 2, 4, ""},
      {"Slurm --array=1-4 (offset by MIN)", {{"SLURM_ARRAY_TASK_ID", "4"}, {"SLURM_ARRAY_TASK_COUNT", "4"}, {"SLURM_ARRAY_TASK_MIN", "1"}}, "auto", 0, 3, 4, ""},
      {"Slurm --array=0-6:2 (STEP)",
       {{"SLURM_ARRAY_TASK_ID", "6"}, {"SLURM_ARRAY_TASK_COUNT", "4"}, {"SLURM_ARRAY_TASK_MIN", "0"}, {"SLURM_ARRAY_TASK_STEP", "2"}}, "auto", 0, 3, 4, ""},
      {"Slurm without MIN and STEP", {{"SLURM_ARRAY_TASK_ID", "0"}, {"SLURM_ARRAY_TASK_COUNT", "1"}}, "auto", 0, 0, 1, ""},
      {"Slurm, --shards agrees", {{"SLURM_ARRAY_TASK_ID", "1"}, {"SLURM_ARRAY_TASK_COUNT", "2"}}, "auto", 2, 1, 2, ""},
      {"Slurm, --shards disagrees", {{"SLURM_ARRAY_TASK_ID", "1"}, {"SLURM_ARRAY_TASK_COUNT", "2"}}, "auto", 3, 0, 0, "but --shards is 3"},
      {"Slurm --array=0,2,5 (not contiguous)", {{"SLURM_ARRAY_TASK_ID", "5"}, {"SLURM_ARRAY_TASK_COUNT", "3"}}, "auto", 0, 0, 0, "not below the count 3"},
      {"Slurm ID off the STEP",
       {{"SLURM_ARRAY_TASK_ID", "3"}, {"SLURM_ARRAY_TASK_COUNT", "4"}, {"SLURM_ARRAY_TASK_STEP", "2"}}, "auto", 0, 0, 0, "multiple of STEP 2"},
      {"Slurm without COUNT", {{"SLURM_ARRAY_TASK_ID", "1"}}, "auto", 0, 0, 0, "SLURM_ARRAY_TASK_COUNT is not set"},
      {"Slurm, a non-number", {{"SLURM_ARRAY_TASK_ID", "1x"}, {"SLURM_ARRAY_TASK_COUNT", "4"}}, "auto", 0, 0, 0, "SLURM_ARRAY_TASK_ID='1x' is not a whole number"},
      {"Slurm, negative", {{"SLURM_ARRAY_TASK_ID", "-1"}, {"SLURM_ARRAY_TASK_COUNT", "4"}}, "auto", 0, 0, 0, "is not a whole number"},
      {"Kubernetes Indexed Job", {{"JOB_COMPLETION_INDEX", "5"}}, "auto", 8, 5, 8, ""},
      {"Kubernetes without --shards", {{"JOB_COMPLETION_INDEX", "5"}}, "auto", 0, 0, 0, "not --shards N"},
      {"Kubernetes index past --shards", {{"JOB_COMPLETION_INDEX", "8"}}, "auto", 8, 0, 0, "shard 8 is not below the count 8"},
      {"Slurm array wins over a Kubernetes index",
       {{"SLURM_ARRAY_TASK_ID", "1"}, {"SLURM_ARRAY_TASK_COUNT", "2"}, {"JOB_COMPLETION_INDEX", "0"}}, "auto", 0, 1, 2, ""},
      {"srun's task id alone is not a shard", {{"SLURM_PROCID", "1"}, {"SLURM_NTASKS", "4"}}, "auto", 0, 0, 0, "no scheduler variables"},
      {"nothing set", {}, "auto", 0, 0, 0, "no scheduler variables"},
  };
  for (const Row& row : rows) {
    const generator::EnvLookup env = [&](const std::string& name) -> std::optional<std::string> {
      auto it = row.env.find(name);
      if (it == row.env.end()) return std::nullopt;
      return it->second;
    };
    const auto r = generator::resolveShard(row.spec, row.shards, env);
    if (row.error.empty()) {
      ASSERT_TRUE(r.ok()) << row.what << ": " << r.error();
      EXPECT_EQ(r.value().index, row.index) << row.what;
      EXPECT_EQ(r.value().count, row.count) << row.what;
      EXPECT_FALSE(r.value().source.empty()) << row.what;
    } else {
      ASSERT_FALSE(r.ok()) << row.what;
      EXPECT_NE(r.error().find(row.error), std::string::npos) << row.what << ": " << r.error();
      EXPECT_EQ(r.error().find('\n'), std::string::npos) << row.what;
    }
  }
}

// The CLI reads the real environment: a Slurm array task writes exactly what --shard I/N writes.
TEST(Shard, AutoFromSlurmVariablesWritesThatShard) {
  const fs::path d = tempDir("shard_auto");
  ::setenv("SLURM_ARRAY_TASK_ID", "2", 1);
  ::setenv("SLURM_ARRAY_TASK_MIN", "1", 1);
  ::setenv("SLURM_ARRAY_TASK_COUNT", "2", 1);
  const int rc = runCli(generateArgs(d, {"threads=1", "--shard", "auto"}));
  ::unsetenv("SLURM_ARRAY_TASK_ID");
  ::unsetenv("SLURM_ARRAY_TASK_MIN");
  ::unsetenv("SLURM_ARRAY_TASK_COUNT");
  ASSERT_EQ(rc, 0);
  std::set<std::string> scenes;
  for (const auto& e : fs::directory_iterator(d / "train_synt")) scenes.insert(e.path().filename());
  EXPECT_EQ(scenes, (std::set<std::string>{"000001"}));  // task 2 of an array 1-2 is shard 1/2
  auto ref = tree(reference() / "train_synt");
  for (const auto& [path, bytes] : tree(d / "train_synt")) EXPECT_TRUE(ref.count(path) && ref[path] == bytes) << path;
  fs::remove_all(d);
}

TEST(Generator, ResumesAfterSigkillToTheIdenticalDataset) {
  const fs::path d = tempDir("killed");
  std::vector<std::string> args = generateArgs(d, {"threads=1"});
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    std::vector<char*> argv;
    std::string bin = YK6D_BINARY;
    argv.push_back(bin.data());
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    freopen("/dev/null", "w", stderr);
    freopen("/dev/null", "w", stdout);
    execv(bin.c_str(), argv.data());
    _exit(127);
  }
  // Kill it once a few images are complete (their label records exist), mid-dataset.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  bool killed = false;
  while (std::chrono::steady_clock::now() < deadline) {
    int records = 0;
    std::error_code ec;
    for (auto it = fs::recursive_directory_iterator(d, ec); it != fs::recursive_directory_iterator(); it.increment(ec))
      records += it->path().parent_path().filename() == ".yk6d_records";
    if (records >= 4) {
      kill(pid, SIGKILL);
      killed = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(killed && WIFSIGNALED(status)) << "the run finished before it could be killed";
  EXPECT_FALSE(fs::exists(d / "train_synt" / "000002" / "scene_gt.json"));
  // A kill between a temporary's open and its rename leaves it (the kill above does so by chance): planted here
  // in a scene and in models/, the resume must remove them.
  fs::create_directories(d / "train_synt" / "000001" / "rgb");
  std::ofstream(d / "train_synt" / "000001" / "rgb" / "000003.jpg.tmp.4242.139882160703168") << "half an image";
  std::ofstream(d / "models" / "models_info.json.tmp.4242.1") << "{";
  ASSERT_EQ(runCli(args), 0);  // same arguments: resume
  auto a = tree(reference()), b = tree(d);
  for (const auto& [path, bytes] : b) EXPECT_TRUE(a.count(path)) << path << " is left after the resume (the uninterrupted run has no such file)";
  for (const auto& [path, bytes] : a) {
    ASSERT_TRUE(b.count(path)) << path;
    EXPECT_TRUE(b[path] == bytes) << path << " differs after resume";
  }
  // Other settings on the same folder are refused rather than mixed in.
  EXPECT_EQ(runCli(generateArgs(d, {"threads=1", "d_max=1.5"})), 2);
  fs::remove_all(d);
}

TEST(Generator, LabelsAgreeWithTheFilesOnDisk) {
  const fs::path root = reference();
  const json models = json::parse(readFile(root / "models" / "models_info.json"));
  const json& m = models["1"];
  geometry::Box3 box;
  box.min = Eigen::Vector3d(m["min_x"], m["min_y"], m["min_z"]) * 1e-3;
  box.max = box.min + Eigen::Vector3d(m["size_x"], m["size_y"], m["size_z"]) * 1e-3;
  const auto kps_model = geometry::modelKeypoints(box);
  const json camera = json::parse(readFile(root / "camera.json"));
  int checked_kps = 0, occluded = 0, instances = 0;
  for (const char* scene_name : {"000000", "000001", "000002"}) {
    const fs::path scene = root / "train_synt" / scene_name;
    const json gt = json::parse(readFile(scene / "scene_gt.json"));
    const json info = json::parse(readFile(scene / "scene_gt_info.json"));
    const json kp = json::parse(readFile(scene / "scene_gt_kp.json"));
    const json cams = json::parse(readFile(scene / "scene_camera.json"));
    ASSERT_EQ(gt.size(), info.size());
    ASSERT_EQ(gt.size(), kp.size());
    for (const auto& [im, gts] : gt.items()) {
      const int im_id = std::stoi(im);
      char stem[16];
      std::snprintf(stem, sizeof stem, "%06d", im_id);
      const double depth_scale = cams[im]["depth_scale"];
      const cv::Mat depth = cv::imread((scene / "depth" / (std::string(stem) + ".png")).string(), cv::IMREAD_UNCHANGED);
      ASSERT_EQ(depth.type(), CV_16U);
      Eigen::Matrix3d K;
      for (int i = 0; i < 9; ++i) K(i / 3, i % 3) = cams[im]["cam_K"][i];
      const auto cam = geometry::PinholeCamera::fromIntrinsics(K(0, 0), K(1, 1), K(0, 2), K(1, 2), camera["width"], camera["height"]);
      for (size_t g = 0; g < gts.size(); ++g) {
        ++instances;
        geometry::Pose pose;
        for (int i = 0; i < 9; ++i) pose.R_m2c(i / 3, i % 3) = gts[g]["cam_R_m2c"][i];
        for (int i = 0; i < 3; ++i) pose.t_m2c[i] = gts[g]["cam_t_m2c"][i].get<double>() * 1e-3;
        char mname[32];
        std::snprintf(mname, sizeof mname, "%06d_%06zu.png", im_id, g);
        const cv::Mat mask = cv::imread((scene / "mask" / mname).string(), cv::IMREAD_GRAYSCALE);
        const cv::Mat visib = cv::imread((scene / "mask_visib" / mname).string(), cv::IMREAD_GRAYSCALE);
        ASSERT_FALSE(mask.empty());
        const json& in = info[im][g];
        // px_count_all holds the silhouette beyond the border too (bop_toolkit's): more than the mask only
        // where the mask reaches the border (Generator.TruncatedTargets… checks how much more).
        const cv::Rect bm = cv::boundingRect(mask);
        const bool at_border = bm.x == 0 || bm.y == 0 || bm.x + bm.width == mask.cols || bm.y + bm.height == mask.rows;
        if (at_border) EXPECT_GE(in["px_count_all"].get<int>(), cv::countNonZero(mask));
        else EXPECT_EQ(in["px_count_all"].get<int>(), cv::countNonZero(mask));
        EXPECT_EQ(in["px_count_visib"].get<int>(), cv::countNonZero(visib));
        EXPECT_EQ(cv::countNonZero(visib & ~mask), 0) << "visible pixels outside the amodal mask";
        const cv::Rect bv = cv::boundingRect(visib);
        if (bv.area() > 0) {
          EXPECT_EQ(in["bbox_visib"], json::array({bv.x, bv.y, bv.width - 1, bv.height - 1}));  // bop_toolkit's w
        }
        if (cv::countNonZero(mask) > 0) {
          EXPECT_NEAR(in["visib_fract"].get<double>(), static_cast<double>(cv::countNonZero(visib)) / in["px_count_all"].get<int>(), 1e-9);
        }
        // Keypoints: the GT pose projected through K (a second code path: JSON numbers, not generator state).
        const auto expect = geometry::projectKeypoints(kps_model, pose, cam);
        const auto kps_cam = geometry::keypointsInCamera(kps_model, pose);
        const json& pts = kp[im][g]["kp"];
        ASSERT_EQ(pts.size(), 9u);
        for (int k = 0; k < 9; ++k) {
          const Eigen::Vector2d uv(pts[k][0], pts[k][1]);
          EXPECT_LT((uv - expect[k]).norm(), 1e-6) << "keypoint " << k;
          const int vis = pts[k][2];
          const int u = static_cast<int>(std::floor(uv.x() + 0.5)), v = static_cast<int>(std::floor(uv.y() + 0.5));
          if (u < 0 || v < 0 || u >= depth.cols || v >= depth.rows) {
            EXPECT_EQ(vis, 0);
            continue;
          }
          // Visibility from the written depth PNG (0.1 mm steps, so keep away from the 10 mm boundary).
          const double d = depth.at<std::uint16_t>(v, u) * depth_scale * 1e-3;
          const double z = kps_cam[k].z();
          if (std::abs(d - (z - 0.01)) < 1e-3) continue;
          EXPECT_EQ(vis, (d > 0 && d < z - 0.01) ? 1 : 2) << "keypoint " << k << " depth " << d << " z " << z;
          occluded += vis == 1;
          ++checked_kps;
        }
      }
    }
  }
  EXPECT_EQ(instances, kCount);
  EXPECT_GT(checked_kps, 60);
  EXPECT_GT(occluded, 0) << "no occluded keypoint at all: the check would not catch a wrong flag";
}

TEST(Generator, StreamYieldsExactlyTheWrittenSamples) {
  auto cfg = generator::loadConfig("", kArgs).take();
  cfg.threads = 2;
  auto g = std::make_shared<generator::Generator>(generator::Generator::create(cfg, /*seed=*/7).take());
  generator::Stream stream(g, 0, kCount, /*workers=*/2, /*capacity=*/4);
  const json gt = json::parse(readFile(reference() / "train_synt" / "000001" / "scene_gt.json"));
  int n = 0;
  while (auto s = stream.next()) {
    EXPECT_EQ(s->index, n);
    ASSERT_EQ(s->instances.size(), 1u);
    if (s->scene_id == 1) {
      const json& e = gt[std::to_string(s->im_id)][0];
      for (int i = 0; i < 3; ++i) EXPECT_NEAR(s->instances[0].pose.t_m2c[i] * 1e3, e["cam_t_m2c"][i].get<double>(), 1e-9);
    }
    ++n;
  }
  EXPECT_EQ(n, kCount);
}

// `nice`: the stream's own threads (producer, workers, and the renderer's, which Vulkan starts) run at that nice,
// the caller's thread keeps its own, and the samples are those of nice 0, pixel for pixel.
TEST(Generator, NiceLowersOnlyTheStreamsThreads) {
  auto threadNices = [] {
    std::map<std::string, int> out;  // "tid name" -> nice
    for (const auto& e : fs::directory_iterator("/proc/self/task")) {
      const std::string tid = e.path().filename().string();
      errno = 0;
      const int n = ::getpriority(PRIO_PROCESS, static_cast<id_t>(std::stoi(tid)));
      if (errno != 0) continue;  // ended meanwhile
      std::string name;
      std::getline(std::ifstream(e.path() / "comm"), name);
      out[tid + " " + name] = n;
    }
    return out;
  };
  const int own = ::getpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)));
  const int nice = std::min(19, own + 7);  // above whatever nice the test runs at
  if (nice == own) GTEST_SKIP() << "the test already runs at nice 19";
  auto cfg = generator::loadConfig("", kArgs).take();
  cfg.renderers = 1;
  auto plain = generator::Generator::create(cfg, /*seed=*/7).take();
  cfg.nice = nice;
  auto g = std::make_shared<generator::Generator>(generator::Generator::create(cfg, /*seed=*/7).take());
  std::map<std::string, int> during;
  {
    // More images than are taken, and a bound of 2: the producer and its workers are alive when the threads are listed.
    generator::Stream stream(g, 0, 32, /*workers=*/2, /*capacity=*/2);
    for (int i = 0; i < 4; ++i) {
      const auto s = stream.next();
      ASSERT_TRUE(s.has_value());
      const auto ref = plain.generate({i}).take();
      EXPECT_EQ(cv::norm(s->rgb, ref[0].rgb, cv::NORM_INF), 0.0) << "image " << i;
      if (i == 1) during = threadNices();
    }
  }
  EXPECT_EQ(::getpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid))), own);
  int lowered = 0, renderer_threads = 0;
  for (const auto& [thread, n] : during) {
    lowered += n == nice;
    if (thread.find("llvmpipe") != std::string::npos && n == nice) ++renderer_threads;
  }
  EXPECT_GE(lowered, 3) << "producer and two workers";
  if (g->deviceName().find("llvmpipe") != std::string::npos) {
    EXPECT_GE(renderer_threads, 1) << "lavapipe's rasteriser thread";
  }
  EXPECT_FALSE(generator::loadConfig("", {"nice=20"}).ok());
}

// Two Streams on one Generator (one renderer) at once, each consumed on its own thread: the renderer takes turns,
// and every sample equals the one a lone generate() call renders, pixel for pixel.
TEST(Generator, TwoStreamsOnOneGeneratorTakeTurns) {
  auto cfg = generator::loadConfig("", kArgs).take();
  cfg.threads = 2;
  cfg.renderers = 1;
  auto g = std::make_shared<generator::Generator>(generator::Generator::create(cfg, /*seed=*/7).take());
  constexpr int kEach = 6;
  std::vector<generator::Sample> a, b;
  {
    generator::Stream sa(g, 0, kEach, /*workers=*/1, /*capacity=*/2), sb(g, kEach, kEach, /*workers=*/1, /*capacity=*/2);
    std::thread ta([&] { while (auto s = sa.next()) a.push_back(std::move(*s)); });
    std::thread tb([&] { while (auto s = sb.next()) b.push_back(std::move(*s)); });
    ta.join();
    tb.join();
  }
  ASSERT_EQ(a.size(), static_cast<size_t>(kEach));
  ASSERT_EQ(b.size(), static_cast<size_t>(kEach));
  for (int i = 0; i < 2 * kEach; ++i) {
    const generator::Sample& s = i < kEach ? a[static_cast<size_t>(i)] : b[static_cast<size_t>(i - kEach)];
    EXPECT_EQ(s.index, i);
    const auto ref = g->generate({i}).take();
    EXPECT_EQ(cv::norm(s.rgb, ref[0].rgb, cv::NORM_INF), 0.0) << "image " << i;
  }
}

// d_min / d_max left at 0 (the default): the largest target spans kAutoSpanMax of the shorter image side at d_min
// and the smallest kAutoSpanMin at d_max, for three cameras and three object sizes; a given bound stays, and
// the rendered targets' depths fall inside the resolved range.
TEST(Generator, AutomaticDepthRangeFitsTheObjectToTheImage) {
  struct Camera {
    int w, h;
    double f;
  };
  for (const Camera& c : {Camera{640, 480, 572.4}, Camera{320, 240, 286.2}, Camera{1280, 720, 910.0}}) {
    for (double size : {0.05, 0.2, 0.6}) {
      std::vector<std::string> o = {"width=" + std::to_string(c.w), "height=" + std::to_string(c.h), "fx=" + std::to_string(c.f),
                                    "fy=" + std::to_string(c.f), "cx=" + std::to_string(0.5 * c.w - 0.5), "cy=" + std::to_string(0.5 * c.h - 0.5),
                                    "target_size=" + std::to_string(size), "distractors_per_image=0", "renderers=1"};
      auto cfg = generator::loadConfig("", o).take();
      EXPECT_EQ(cfg.d_min, 0);
      EXPECT_EQ(cfg.d_max, 0);
      auto g = generator::Generator::create(cfg, 1).take();
      const double short_side = std::min(c.w, c.h);
      const double span_near = c.f * size / g.config().d_min / short_side, span_far = c.f * size / g.config().d_max / short_side;
      EXPECT_NEAR(span_near, generator::kAutoSpanMax, 1e-6) << c.w << "x" << c.h << ", " << size << " m";
      EXPECT_NEAR(span_far, generator::kAutoSpanMin, 1e-6) << c.w << "x" << c.h << ", " << size << " m";
      if (c.w == 320 && size == 0.2) {
        const auto samples = g.generate({0, 1, 2, 3, 4, 5}).take();
        for (const auto& smp : samples)
          for (const auto& inst : smp.instances) {
            EXPECT_GE(inst.pose.t_m2c.z(), g.config().d_min - 1e-9);
            EXPECT_LE(inst.pose.t_m2c.z(), g.config().d_max + 1e-9);
          }
      }
    }
  }
  // Two targets 4x apart in size: the bounds follow their geometric mean (the full 2.4x range), not a crossed pair.
  {
    generator::GeneratorConfig two;
    ASSERT_TRUE(generator::resolveDepthRange(two, {0.05, 0.2}).ok());
    const double mean = std::sqrt(0.05 * 0.2), f = 0.5 * (two.fx + two.fy);
    EXPECT_NEAR(two.d_min, f * mean / (generator::kAutoSpanMax * 480), 1e-9);
    EXPECT_NEAR(two.d_max / two.d_min, generator::kAutoSpanMax / generator::kAutoSpanMin, 1e-9);
    generator::GeneratorConfig near_sizes;  // 1.5x apart: the extremes still leave a 1.6x range
    ASSERT_TRUE(generator::resolveDepthRange(near_sizes, {0.1, 0.15}).ok());
    EXPECT_NEAR(f * 0.15 / near_sizes.d_min / 480, generator::kAutoSpanMax, 1e-9);
    EXPECT_NEAR(f * 0.1 / near_sizes.d_max / 480, generator::kAutoSpanMin, 1e-9);
  }
  // A given bound stays; one beyond the automatic other bound is an error naming both.
  auto cfg = generator::loadConfig("", {"d_min=0.3", "target_size=0.2", "distractors_per_image=0", "renderers=1"}).take();
  auto g = generator::Generator::create(cfg, 1).take();
  EXPECT_EQ(g.config().d_min, 0.3);
  EXPECT_NEAR(572.4114 * 0.2 / g.config().d_max, generator::kAutoSpanMin * 480, 0.2);
  cfg = generator::loadConfig("", {"d_min=9", "target_size=0.2", "distractors_per_image=0", "renderers=1"}).take();
  auto bad = generator::Generator::create(cfg, 1);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().find("d_min 9 m is not below d_max"), std::string::npos) << bad.error();
}

TEST(Generator, BadConfigIsAClearError) {
  EXPECT_FALSE(generator::loadConfig("", {"d_min=1.0", "d_max=0.5"}).ok());
  EXPECT_FALSE(generator::loadConfig("", {"no_such_key=1"}).ok());
  EXPECT_FALSE(generator::loadConfig("/nonexistent/config.yaml").ok());
  auto cfg = generator::loadConfig("", {"objects=[no_such_object]"}).take();
  auto g = generator::Generator::create(cfg, 0);
  ASSERT_FALSE(g.ok());
  EXPECT_NE(g.error().find("no_such_object"), std::string::npos) << g.error();
  const fs::path empty = tempDir("empty_bg");
  fs::create_directories(empty);
  cfg = generator::loadConfig("", {"backgrounds=" + empty.string()}).take();
  auto g2 = generator::Generator::create(cfg, 0);
  ASSERT_FALSE(g2.ok());
  EXPECT_NE(g2.error().find("no images"), std::string::npos) << g2.error();
  // An unreadable image among good ones is skipped with a warning and counted.
  std::ofstream(empty / "broken.jpg") << "not a jpeg";
  fs::copy_file(fs::path(YK6D_ASSETS_DIR) / "backgrounds" / "opencv_fruits.jpg", empty / "good.jpg");
  cfg = generator::loadConfig("", {"backgrounds=" + empty.string(), "width=160", "height=120", "distractors_per_image=0"}).take();
  auto g3 = generator::Generator::create(cfg, 0).take();
  auto samples = g3.generate({0, 1, 2, 3, 4, 5, 6, 7}).take();
  EXPECT_EQ(samples.size(), 8u);
  EXPECT_EQ(g3.stats().unreadable_backgrounds.load(), 1);
  fs::remove_all(empty);
}

// A closed cube of side 2 (file units), outward faces: the distractor tests' mesh.
constexpr const char* kCubeObj =
    "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n"
    "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";

// Packages ship MTLs that name texture files they lack: as a distractor such a model is clutter all the same
// (drawn in its material's colour, with a warning); as a target it is an error naming the file.
TEST(Generator, ADistractorWithoutItsTextureFileStillLoadsAndRenders) {
  const fs::path dir = tempDir("distractor_tex");
  fs::create_directories(dir);
  std::ofstream(dir / "box.mtl") << "newmtl red\nKd 0.9 0.1 0.1\nmap_Kd lost.jpg\n";
  std::ofstream(dir / "box.obj") << "mtllib box.mtl\nusemtl red\n" << kCubeObj;
  const std::string mesh = (dir / "box.obj").string() + ":cm";
  auto cfg = generator::loadConfig("", {"distractors=[" + mesh + "]", "distractors_per_image=1", "width=160", "height=120",
                                        "renderers=1"})
                 .take();
  auto g = generator::Generator::create(cfg, 0);
  ASSERT_TRUE(g.ok()) << g.error();
  const auto samples = g->generate({0, 1}).take();
  EXPECT_EQ(samples.size(), 2u);
  cfg = generator::loadConfig("", {"objects=[" + mesh + "]", "distractors=[]", "distractors_per_image=0", "width=160", "height=120"}).take();
  auto as_target = generator::Generator::create(cfg, 0);
  ASSERT_FALSE(as_target.ok());
  EXPECT_NE(as_target.error().find("lost.jpg"), std::string::npos) << as_target.error();
  EXPECT_NE(as_target.error().find("texture file not found"), std::string::npos) << as_target.error();
  fs::remove_all(dir);
}

// An in-plane turn of a rendered scene turns the scene, not the image: parts beyond the border that the turn
// brings in are rendered, so check-labels (a second path: it re-renders each pose) agrees on every mask.
// As an image warp, 14 of these instances failed.
TEST(Generator, InPlaneTurnsOfRenderedScenesPassCheckLabels) {
  const fs::path dir = tempDir("inplane_check");
  std::vector<std::string> args = {"generate", "--out", dir.string(), "--count", "24", "--seed", "5"};
  args.insert(args.end(), kArgs.begin(), kArgs.end());
  args.insert(args.end(), {"inplane_rotation=90", "margin=0.0"});
  ASSERT_EQ(runCli(args), 0);
  auto rep = generator::checkLabels(dir.string());
  ASSERT_TRUE(rep.ok()) << rep.error();
  EXPECT_GE(rep->instances, 24);
  EXPECT_EQ(rep->failed_instances, 0) << generator::formatReport(*rep, {});
  EXPECT_TRUE(rep->passed);
  fs::remove_all(dir);
}

// distractor_assets: every model of a pack joins the training images' clutter, the targets excepted; validation
// and calibration (heldOutConfig) keep the plain pool.
TEST(Generator, DistractorAssetsAddAPacksModelsButTheTargets) {
  const fs::path pack = tempDir("distractor_pack");
  fs::create_directories(pack / "models" / "cube");
  std::ofstream(pack / "models" / "cube" / "cube.obj") << kCubeObj;
  std::ofstream(pack / "models" / "models.json") << R"([{"name": "cube", "path": "models/cube/cube.obj", "unit": "cm"}])";
  const std::vector<std::string> small = {"width=160", "height=120", "renderers=1", "distractors=[]", "distractors_per_image=2",
                                          "distractor_assets=" + pack.string()};
  // woodToy as the target: the cube is the whole pool.
  auto cfg = generator::loadConfig("", small).take();
  auto g = generator::Generator::create(cfg, 0);
  ASSERT_TRUE(g.ok()) << g.error();
  for (const auto& r : g->render({0, 1}).take()) {
    ASSERT_EQ(r.spec.distractors.size(), 2u);  // an empty pool would place none
    EXPECT_GT(cv::countNonZero(r.ids > 1), 0) << "the pack's cubes are drawn";
  }
  // woodToy named with a unit is still left out of a pack that holds a copy of it (a cache copies the bundled
  // models): the pack's other 7 models are the pool, after the configured distractors.
  const fs::path copy = tempDir("distractor_pack_copy");
  fs::create_directories(copy);
  fs::copy(fs::path(YK6D_ASSETS_DIR) / "models", copy / "models", fs::copy_options::recursive);
  auto with_copy = generator::loadConfig("", {"width=160", "height=120", "renderers=1", "distractors=[tetrapak]",
                                              "objects=[woodToy:mm]", "distractor_assets=" + copy.string()})
                       .take();
  auto gc = generator::Generator::create(with_copy, 0);
  ASSERT_TRUE(gc.ok()) << gc.error();
  std::vector<std::string> names;
  for (const auto& d : gc->distractors()) names.push_back(d.name);
  EXPECT_EQ(names.size(), 8u);
  EXPECT_EQ(names.front(), "tetrapak");
  EXPECT_EQ(std::count(names.begin(), names.end(), "woodToy"), 0);
  EXPECT_EQ(std::count(names.begin(), names.end(), "tetrapak"), 2);  // the configured one and the pack's copy
  fs::remove_all(copy);
  // The cube as the target, by path: a pack of targets only is no clutter, and says so.
  std::vector<std::string> own = small;
  own.push_back("objects=[" + (pack / "models" / "cube" / "cube.obj").string() + ":cm]");
  auto only_targets = generator::Generator::create(generator::loadConfig("", own).take(), 0);
  ASSERT_FALSE(only_targets.ok());
  EXPECT_NE(only_targets.error().find("no model besides the targets"), std::string::npos) << only_targets.error();
  // A folder that is no pack is an error naming the key.
  std::vector<std::string> none = small;
  none.back() = "distractor_assets=" + (pack / "models").string();
  auto no_pack = generator::Generator::create(generator::loadConfig("", none).take(), 0);
  ASSERT_FALSE(no_pack.ok());
  EXPECT_NE(no_pack.error().find("distractor_assets"), std::string::npos) << no_pack.error();
  // Without the pack (and no distractors) the config itself is refused.
  EXPECT_FALSE(generator::loadConfig("", {"distractors=[]", "distractors_per_image=2"}).ok());
  fs::remove_all(pack);
}

// target_size: each target scaled to that diameter about its box centre, so the labels' keypoints are the
// scaled box's corners (projected here by hand: u = fx x / z + cx); distractors keep their own sizing.
TEST(Generator, TargetSizeScalesTheTargetsAndTheirLabels) {
  const auto plain = model::loadModel(std::string(YK6D_ASSETS_DIR) + "/models/woodToy/woodToy.obj").take();
  auto cfg = generator::loadConfig("", {"target_size=0.1", "width=160", "height=120", "fx=143.1", "fy=143.4", "cx=79.5", "cy=59.5",
                                        "d_min=0.3", "d_max=0.5", "distractors_per_image=1", "renderers=1"})
                 .take();
  auto g = generator::Generator::create(cfg, 3).take();
  ASSERT_EQ(g.targets().size(), 1u);
  const double k = 0.1 / plain.diameter;
  EXPECT_NEAR(g.targets()[0].diameter, 0.1, 1e-9);
  EXPECT_LT((g.targets()[0].box.size() - k * plain.box.size()).cwiseAbs().maxCoeff(), 1e-7);
  int checked = 0;
  for (const auto& smp : g.generate({0, 1, 2, 3}).take())
    for (const auto& inst : smp.instances) {
      const geometry::Box3& b = g.targets()[0].box;
      for (int c = 0; c < 8; ++c) {  // the 8 corners (keypoint 8 is the centre)
        const Eigen::Vector3d p_model = geometry::modelKeypoints(b)[static_cast<size_t>(c)];
        ASSERT_TRUE(((p_model - b.min).cwiseAbs().array() < 1e-12 || (p_model - b.max).cwiseAbs().array() < 1e-12).all());
        const Eigen::Vector3d p_cam = inst.pose.R_m2c * p_model + inst.pose.t_m2c;
        const Eigen::Vector2d uv(143.1 * p_cam.x() / p_cam.z() + 79.5, 143.4 * p_cam.y() / p_cam.z() + 59.5);
        EXPECT_LT((inst.keypoints[static_cast<size_t>(c)].uv - uv).norm(), 1e-6);
      }
      ++checked;
    }
  EXPECT_EQ(checked, 4);
  EXPECT_FALSE(generator::loadConfig("", {"target_size=-1"}).ok());
}

TEST(Generator, SimplifiedDistractorsKeepTheirShape) {
  // kitchenaid (50k triangles) aimed at 6000; the error bound (2% of the extent) may stop it earlier. Its 3D box
  // stays within 2% of the diameter.
  const auto m = model::loadModel(std::string(YK6D_ASSETS_DIR) + "/models/kitchenaid/kitchenaid.obj").take();
  const model::Mesh s = model::simplified(m.mesh, 6000);
  EXPECT_LT(s.triangleCount(), m.mesh.triangleCount() / 4);
  EXPECT_GT(s.triangleCount(), 1000u);
  std::vector<Eigen::Vector3d> pts;
  for (auto i : s.indices) pts.push_back(s.positions[i].cast<double>());
  const auto box = geometry::Box3::fromPoints(pts);
  EXPECT_LT((box.min - m.box.min).norm(), 0.02 * m.diameter);
  EXPECT_LT((box.max - m.box.max).norm(), 0.02 * m.diameter);
  // Small meshes are left alone.
  EXPECT_EQ(model::simplified(m.mesh, 100000).indices, m.mesh.indices);
}

TEST(Generator, StreamReportsARenderErrorInsteadOfHanging) {
  // Backgrounds are decoded lazily: a photo that goes bad after start-up makes rendering fail mid-stream.
  const fs::path dir = tempDir("bad_later");
  fs::create_directories(dir);
  fs::copy_file(fs::path(YK6D_ASSETS_DIR) / "backgrounds" / "opencv_fruits.jpg", dir / "only.jpg");
  auto cfg = generator::loadConfig("", {"backgrounds=" + dir.string(), "width=160", "height=120", "distractors_per_image=0"}).take();
  auto g = std::make_shared<generator::Generator>(generator::Generator::create(cfg, 0).take());
  std::ofstream(dir / "only.jpg", std::ios::trunc) << "broken";
  auto result = std::async(std::launch::async, [g] {
    generator::Stream stream(g, 0, 64, /*workers=*/2, /*capacity=*/4);
    try {
      while (stream.next()) {
      }
    } catch (const Failure& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  });
  if (result.wait_for(std::chrono::seconds(60)) != std::future_status::ready) {
    ADD_FAILURE() << "stream hung after a render error";
    std::_Exit(1);  // the stuck threads cannot be joined
  }
  const std::string err = result.get();
  EXPECT_NE(err.find("none of the 1 images can be decoded"), std::string::npos) << err;
  fs::remove_all(dir);
}

TEST(SceneSampler, ViewSphereKeepsAzimuthAndElevationInRange) {
  // The camera direction in the model frame is -(row 2 of R_m2c) = (cos el sin az, sin el, cos el cos az).
  auto viewAngles = [](const geometry::Pose& p) {
    const Eigen::Vector3d d = -p.R_m2c.row(2).transpose();
    return std::pair<double, double>{std::atan2(d.x(), d.z()) * 180 / M_PI, std::asin(std::clamp(d.y(), -1.0, 1.0)) * 180 / M_PI};
  };
  generator::GeneratorConfig cfg;
  cfg.rotation = "view_sphere";
  cfg.elevation_min = 10;
  cfg.elevation_max = 80;
  cfg.azimuth_min = -90;
  cfg.azimuth_max = 90;
  cfg.distractors_per_image = 0;
  ASSERT_TRUE(cfg.validate().ok());
  const generator::SceneSampler narrow(cfg, 1, 1, {});
  double az_lo = 1e9, az_hi = -1e9;
  for (std::uint64_t i = 0; i < 300; ++i) {
    const auto [az, el] = viewAngles(narrow.sample(i * 7919 + 1).targets.at(0).pose);
    EXPECT_GE(az, -90 - 1e-6);
    EXPECT_LE(az, 90 + 1e-6);
    EXPECT_GE(el, 10 - 1e-6);
    EXPECT_LE(el, 80 + 1e-6);
    az_lo = std::min(az_lo, az);
    az_hi = std::max(az_hi, az);
  }
  EXPECT_LT(az_lo, -60);  // the whole range is used
  EXPECT_GT(az_hi, 60);
  cfg.azimuth_min = -180;
  cfg.azimuth_max = 180;
  const generator::SceneSampler full(cfg, 1, 1, {});
  int behind = 0;
  for (std::uint64_t i = 0; i < 300; ++i) behind += std::abs(viewAngles(full.sample(i * 7919 + 1).targets.at(0).pose).first) > 90;
  EXPECT_GT(behind, 100);
  cfg.azimuth_min = 100;
  cfg.azimuth_max = 50;
  EXPECT_FALSE(cfg.validate().ok());
}

// The `views` presets (configs/generate.yaml documents their ranges): every sampled pose falls inside its
// preset's elevation, azimuth and roll, and handheld covers the whole roll circle evenly (a histogram).
TEST(SceneSampler, ViewPresetsStayInTheirDocumentedRanges) {
  struct View {
    double az, el, roll;  // degrees; roll about the viewing ray from the level camera (x in the model's x-z plane)
  };
  auto viewOf = [](const geometry::Pose& p) {
    const Eigen::Vector3d x_row = p.R_m2c.row(0).transpose(), z_cam = p.R_m2c.row(2).transpose();
    const Eigen::Vector3d d = -z_cam;  // object to camera, model frame
    const Eigen::Vector3d up = std::abs(z_cam.y()) > 0.999 ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitY();
    const Eigen::Vector3d level_x = z_cam.cross(up).normalized(), level_y = z_cam.cross(level_x);
    return View{std::atan2(d.x(), d.z()) * 180 / M_PI, std::asin(std::clamp(d.y(), -1.0, 1.0)) * 180 / M_PI,
                std::atan2(-x_row.dot(level_y), x_row.dot(level_x)) * 180 / M_PI};
  };
  auto sampler = [](const std::string& views) {
    auto cfg = generator::loadConfig("", {"views=" + views, "distractors_per_image=0"});
    EXPECT_TRUE(cfg.ok()) << cfg.error();
    return generator::SceneSampler(cfg.value(), 1, 1, {});
  };
  constexpr int kDraws = 2400;
  const auto upright = sampler("upright");
  double roll_hi = 0;
  for (int i = 0; i < kDraws; ++i) {
    const View v = viewOf(upright.sample(static_cast<std::uint64_t>(i) * 7919 + 3).targets.at(0).pose);
    EXPECT_GE(v.el, 10 - 1e-6);
    EXPECT_LE(v.el, 80 + 1e-6);
    EXPECT_LE(std::abs(v.roll), 30 + 1e-6);
    roll_hi = std::max(roll_hi, std::abs(v.roll));
  }
  EXPECT_GT(roll_hi, 28);
  const auto handheld = sampler("handheld");
  std::array<int, 12> roll_bins{};  // 30 degrees each
  int steep = 0;
  for (int i = 0; i < kDraws; ++i) {
    const geometry::Pose p = handheld.sample(static_cast<std::uint64_t>(i) * 7919 + 5).targets.at(0).pose;
    const View v = viewOf(p);
    EXPECT_GE(-p.R_m2c(2, 2), -1e-9) << "handheld: the camera in front of the +z face";
    EXPECT_LE(std::abs(v.az), 90 + 1e-6);
    steep += std::abs(v.el) > 60;
    ++roll_bins[static_cast<size_t>(std::clamp(static_cast<int>((v.roll + 180) / 30), 0, 11))];
  }
  for (int n : roll_bins) EXPECT_NEAR(n, kDraws / 12.0, 0.3 * kDraws / 12.0) << "handheld rolls unevenly";
  EXPECT_GT(steep, kDraws / 12);  // area-uniform: sin(60 deg) leaves 13% beyond +-60
  const auto any = sampler("any");
  int behind = 0;
  for (int i = 0; i < kDraws; ++i) behind += any.sample(static_cast<std::uint64_t>(i) * 7919 + 7).targets.at(0).pose.R_m2c(2, 2) > 0;
  EXPECT_NEAR(behind, kDraws / 2.0, 0.06 * kDraws);
  // custom keeps the keys as given; an unknown preset is an error naming the key.
  auto custom = generator::loadConfig("", {"views=custom", "rotation=view_sphere", "elevation_min=20"});
  ASSERT_TRUE(custom.ok());
  EXPECT_EQ(custom.value().elevation_min, 20);
  auto bad = generator::loadConfig("", {"views=sideways"});
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().find("views: unknown preset 'sideways'"), std::string::npos) << bad.error();
}

// targets_per_image 0: as many instances as fit kAutoCover of the image, one covering its box's largest face
// at the geometric-mean depth. Hand-computed: the demo's woodToy covers 6.9% (5 fit), a 26 x 19 cm board held
// at 0.22-0.48 m covers 50% (1), a 10 cm cube at 0.5-1 m in 640 x 480 f 572 covers 2.1% (capped at 5); a given
// count stays.
TEST(Generator, AutomaticTargetCountFollowsTheCoveredShare) {
  generator::GeneratorConfig demo;
  demo.width = 320, demo.height = 240, demo.fx = 286.2, demo.fy = 286.8, demo.d_min = 0.25, demo.d_max = 0.55, demo.targets_per_image = 0;
  const double woodtoy = generator::resolveTargetsPerImage(demo, {Eigen::Vector3d(0.0765, 0.1165, 0.0596)});
  EXPECT_NEAR(woodtoy, 0.1165 * 0.0765 * std::pow(286.5 / std::sqrt(0.25 * 0.55), 2) / (320 * 240), 1e-9);
  EXPECT_EQ(demo.targets_per_image, 5);
  generator::GeneratorConfig board = demo;
  board.d_min = 0.22, board.d_max = 0.48, board.targets_per_image = 0;
  EXPECT_GT(generator::resolveTargetsPerImage(board, {Eigen::Vector3d(0.26, 0.002, 0.19)}), 0.35);
  EXPECT_EQ(board.targets_per_image, 1);
  generator::GeneratorConfig mid = demo;  // two targets: the larger decides (12.2% -> 2)
  mid.targets_per_image = 0;
  const double cover = generator::resolveTargetsPerImage(mid, {Eigen::Vector3d(0.05, 0.05, 0.05), Eigen::Vector3d(0.1, 0.14, 0.12)});
  EXPECT_NEAR(cover, 0.14 * 0.12 * std::pow(286.5 / std::sqrt(0.25 * 0.55), 2) / (320 * 240), 1e-9);
  EXPECT_EQ(mid.targets_per_image, static_cast<int>(generator::kAutoCover / cover));
  generator::GeneratorConfig given = demo;
  given.targets_per_image = 3;
  generator::resolveTargetsPerImage(given, {Eigen::Vector3d(0.26, 0.002, 0.19)});
  EXPECT_EQ(given.targets_per_image, 3);
  EXPECT_FALSE(generator::loadConfig("", {"targets_per_image=-1"}).ok());
}

// handheld faces a board's largest face: view_axis auto turns the 3D box's thinnest axis to the sphere's front,
// so a card lying in the x-z plane (thin along y, as fetched catalogue models are) is seen face on, never edge
// on only; an explicit view_axis names the face, and a bad one is an error naming the key.
TEST(SceneSampler, HandheldFacesTheThinnestAxis) {
  auto cfg = generator::loadConfig("", {"views=handheld", "distractors_per_image=0"}).take();
  const Eigen::Vector3d card(0.21, 0.004, 0.11);  // metres: thin along y
  const Eigen::Matrix3d front = generator::viewFront(cfg, card);
  EXPECT_LT((front * Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
  const generator::SceneSampler sampler(cfg, 1, 1, {}, {}, 0, {front});  // rotations only: the depth range stays unused
  int face_on = 0;
  constexpr int kDraws = 1200;
  for (int i = 0; i < kDraws; ++i) {
    const geometry::Pose p = sampler.sample(static_cast<std::uint64_t>(i) * 104729 + 11).targets.at(0).pose;
    const Eigen::Vector3d to_cam = -p.R_m2c.row(2).transpose();  // -z_cam in the model frame: towards the camera
    EXPECT_GE(to_cam.y(), -1e-9) << "the camera in front of the card's +y face";
    face_on += to_cam.y() > 0.5;  // within 60 degrees of the face's normal
  }
  EXPECT_GT(face_on, kDraws / 3);  // area-uniform on the half-sphere: half the draws within 60 degrees of the pole
  // Other presets keep +z; an explicit axis wins; -z is a half turn.
  auto upright = generator::loadConfig("", {"views=upright"}).take();
  EXPECT_LT((generator::viewFront(upright, card) - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  auto named = generator::loadConfig("", {"views=handheld", "view_axis=-x"}).take();
  EXPECT_LT((generator::viewFront(named, card) * -Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
  auto back = generator::loadConfig("", {"views=handheld", "view_axis=-z"}).take();
  EXPECT_LT((generator::viewFront(back, card) * -Eigen::Vector3d::UnitZ() - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
  auto bad = generator::loadConfig("", {"view_axis=up"});
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().find("view_axis"), std::string::npos) << bad.error();
}

TEST(SceneSampler, NegativesDropTheTargetsAndKeepTheRestOfTheScene) {
  generator::GeneratorConfig cfg;
  cfg.targets_per_image = 2;
  cfg.distractors = {"a", "b"};
  const generator::SceneSampler plain(cfg, 1, 3, {0.1, 0.2});
  cfg.negatives = 0.3;
  const generator::SceneSampler some(cfg, 1, 3, {0.1, 0.2});
  int negatives = 0;
  const int n = 2000;
  for (int i = 0; i < n; ++i) {
    const auto a = plain.sample(generator::imageSeed(1, i)), b = some.sample(generator::imageSeed(1, i));
    ASSERT_EQ(a.targets.size(), 2u);
    if (b.targets.empty()) ++negatives;
    else ASSERT_LT((a.targets[1].pose.t_m2c - b.targets[1].pose.t_m2c).norm(), 1e-15);  // the same draws
    ASSERT_EQ(a.distractors.size(), b.distractors.size());
    for (size_t d = 0; d < a.distractors.size(); ++d) ASSERT_LT((a.distractors[d].pose.t_m2c - b.distractors[d].pose.t_m2c).norm(), 1e-15);
    ASSERT_EQ(a.background.photo, b.background.photo);
  }
  EXPECT_NEAR(negatives / static_cast<double>(n), 0.3, 0.035);  // 3.4 sigma of a binomial(2000, 0.3)
  cfg.negatives = 1.5;
  EXPECT_FALSE(cfg.validate().ok());
  cfg.negatives = -0.1;
  EXPECT_FALSE(cfg.validate().ok());
}

// background_procedural: a fraction of the scenes over a procedural texture; everything else drawn as without it.
TEST(SceneSampler, ProceduralBackgroundsKeepTheRestOfTheScene) {
  generator::GeneratorConfig cfg;
  const generator::SceneSampler plain(cfg, 1, 5, {});
  cfg.background_procedural = 0.25;
  const generator::SceneSampler some(cfg, 1, 5, {});
  int procedural = 0;
  std::set<std::uint64_t> seeds;
  const int n = 2000;
  for (int i = 0; i < n; ++i) {
    const auto a = plain.sample(generator::imageSeed(3, i)), b = some.sample(generator::imageSeed(3, i));
    ASSERT_EQ(a.background.procedural, 0u);
    ASSERT_LT((a.targets[0].pose.t_m2c - b.targets[0].pose.t_m2c).norm(), 1e-15);
    ASSERT_EQ(a.background.photo, b.background.photo);
    ASSERT_EQ(a.augment.noise_seed, b.augment.noise_seed);
    if (b.background.procedural != 0) {
      ++procedural;
      seeds.insert(b.background.procedural);
    }
  }
  EXPECT_NEAR(procedural / static_cast<double>(n), 0.25, 0.033);  // 3.4 sigma of a binomial(2000, 0.25)
  EXPECT_EQ(seeds.size(), static_cast<size_t>(procedural)) << "textures repeat";
  for (const char* bad : {"background_procedural=-0.1", "background_procedural=1.5"}) {
    auto r = generator::loadConfig("", {bad});
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_NE(r.error().find("background_procedural: must be in [0, 1]"), std::string::npos) << r.error();
  }
}

namespace {
// What a draw made last leaves alone: the targets, the first `n` distractors, the background and the noise.
void expectSameSceneUpTo(const generator::SceneSpec& a, const generator::SceneSpec& b, size_t n) {
  ASSERT_LT((a.targets[0].pose.t_m2c - b.targets[0].pose.t_m2c).norm(), 1e-15);
  for (size_t d = 0; d < n; ++d) {
    ASSERT_EQ(a.distractors[d].object, b.distractors[d].object);
    ASSERT_LT((a.distractors[d].pose.t_m2c - b.distractors[d].pose.t_m2c).norm(), 1e-15);
  }
  ASSERT_EQ(a.background.photo, b.background.photo);
  ASSERT_EQ(a.augment.noise_seed, b.augment.noise_seed);
}
}  // namespace

// distractor_primitives: extra distractors numbered after the models, sized to distractor_size_min/max by
// their own diameters, and drawn after everything else (the rest of the scene is as without them).
TEST(SceneSampler, PrimitiveDistractorsComeLastAndKeepTheRestOfTheScene) {
  generator::GeneratorConfig cfg;
  cfg.distractors = {"a", "b"};
  const std::vector<double> primitive_diameters = {0.1, 0.3, 0.05};
  const generator::SceneSampler plain(cfg, 1, 4, {0.1, 0.2}, primitive_diameters);
  cfg.distractor_primitives = 3;
  const generator::SceneSampler some(cfg, 1, 4, {0.1, 0.2}, primitive_diameters);
  std::set<int> used;
  for (int i = 0; i < 500; ++i) {
    const auto a = plain.sample(generator::imageSeed(2, i)), b = some.sample(generator::imageSeed(2, i));
    ASSERT_EQ(a.distractors.size(), 2u);
    ASSERT_EQ(b.distractors.size(), 5u);
    expectSameSceneUpTo(a, b, 2);
    for (size_t d = 2; d < 5; ++d) {
      const auto& o = b.distractors[d];
      ASSERT_GE(o.object, 2);
      ASSERT_LT(o.object, 5);
      used.insert(o.object);
      const double diameter = o.scale * primitive_diameters[static_cast<size_t>(o.object - 2)];
      EXPECT_GE(diameter, cfg.distractor_size_min - 1e-12);
      EXPECT_LE(diameter, cfg.distractor_size_max + 1e-12);
      EXPECT_GE(o.pose.t_m2c.z(), cfg.distractor_d_min - 1e-12);
      EXPECT_LE(o.pose.t_m2c.z(), cfg.distractor_d_max + 1e-12);
    }
  }
  EXPECT_EQ(used.size(), 3u);
  for (const char* bad : {"distractor_primitives=-1", "distractor_primitives=65", "primitive_pool=0"}) {
    auto r = generator::loadConfig("", {bad});
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_NE(r.error().find(std::string(bad).substr(0, std::string(bad).find('='))), std::string::npos) << r.error();
  }
}

// Rendered: the primitives show in the instance ids after the target, textured (not one flat colour); the
// target is the same object in the same pose, only hidden where a primitive covers it, and the background
// away from them is unchanged. Second path: the same config and seed without primitives.
TEST(Generator, PrimitiveDistractorsAreRenderedTextured) {
  auto args = kArgs;
  for (const char* a : {"distractors_per_image=0", "distractor_primitives=4", "distractor_d_min=0.25", "distractor_d_max=0.6"})
    args.push_back(a);
  auto cfg = generator::loadConfig("", args).take();
  auto with = generator::Generator::create(cfg, /*seed=*/9).take();
  cfg.distractor_primitives = 0;
  auto without = generator::Generator::create(cfg, /*seed=*/9).take();
  const std::vector<std::int64_t> indices = {0, 1, 2, 3, 4, 5};
  const auto a = with.render(indices).take(), b = without.render(indices).take();
  int textured = 0, hiding = 0;
  for (size_t i = 0; i < indices.size(); ++i) {
    SCOPED_TRACE("image " + std::to_string(i));
    ASSERT_EQ(a[i].spec.targets.size(), 1u);
    ASSERT_EQ(a[i].spec.distractors.size(), 4u);
    ASSERT_TRUE(b[i].spec.distractors.empty());
    ASSERT_LT((a[i].spec.targets[0].pose.t_m2c - b[i].spec.targets[0].pose.t_m2c).norm(), 1e-15);
    const cv::Mat target_a = a[i].ids == 1, target_b = b[i].ids == 1, primitives = a[i].ids > 1;
    EXPECT_EQ(cv::countNonZero(target_a & ~target_b), 0) << "target pixels that only the primitives' image has";
    hiding += cv::countNonZero(target_b & ~target_a) > 0;
    if (cv::countNonZero(primitives) > 200) {
      cv::Scalar mean, sd;
      cv::meanStdDev(a[i].rgb, mean, sd, primitives);
      textured += sd[0] + sd[1] + sd[2] > 15;
    }
    cv::Mat background = (a[i].ids == 0) & (b[i].ids == 0);
    cv::erode(background, background, cv::Mat(), {-1, -1}, 2);
    ASSERT_GT(cv::countNonZero(background), 1000);
    cv::Mat diff;
    cv::absdiff(a[i].rgb, b[i].rgb, diff);
    cv::cvtColor(diff, diff, cv::COLOR_BGR2GRAY);
    double max_diff = 0;
    cv::minMaxLoc(diff, nullptr, &max_diff, nullptr, nullptr, background);
    EXPECT_LE(max_diff, 0.0);
  }
  EXPECT_GE(textured, 3) << "primitives look flat";
  EXPECT_GE(hiding, 1) << "no primitive covered a target: the mask check above tested nothing";
}

// decoys: numbered after the models and the primitives, drawn last, at the targets' depths, margin and real size.
TEST(SceneSampler, DecoysArePlacedLikeTargetsAfterEverythingElse) {
  generator::GeneratorConfig cfg;
  cfg.d_min = 0.4;  // a resolved range, as the generator hands its sampler (0 = automatic is resolved before)
  cfg.d_max = 1.2;
  cfg.distractors = {"a", "b"};
  cfg.distractor_primitives = 1;
  const std::vector<double> primitive_diameters = {0.1, 0.3, 0.05};
  const generator::SceneSampler plain(cfg, 1, 4, {0.1, 0.2}, primitive_diameters, /*n_decoys=*/2);
  cfg.decoys = 3;
  const generator::SceneSampler some(cfg, 1, 4, {0.1, 0.2}, primitive_diameters, /*n_decoys=*/2);
  std::set<int> used;
  for (int i = 0; i < 300; ++i) {
    const auto a = plain.sample(generator::imageSeed(4, i)), b = some.sample(generator::imageSeed(4, i));
    ASSERT_EQ(a.distractors.size(), 3u);
    ASSERT_EQ(b.distractors.size(), 6u);
    expectSameSceneUpTo(a, b, 3);
    for (size_t d = 3; d < 6; ++d) {
      const auto& o = b.distractors[d];
      ASSERT_GE(o.object, 5);  // after 2 models and a pool of 3 primitives
      ASSERT_LT(o.object, 7);
      used.insert(o.object);
      EXPECT_EQ(o.scale, 1.0);
      EXPECT_GE(o.pose.t_m2c.z(), cfg.d_min - 1e-12);
      EXPECT_LE(o.pose.t_m2c.z(), cfg.d_max + 1e-12);
      const Eigen::Vector2d uv = b.camera.project(o.pose.t_m2c);
      EXPECT_GE(uv.x(), cfg.margin * cfg.width - 0.5 - 1e-6);
      EXPECT_LE(uv.x(), (1 - cfg.margin) * cfg.width - 0.5 + 1e-6);
    }
  }
  EXPECT_EQ(used.size(), 2u);
  for (const char* bad : {"decoys=-1", "decoys=17"}) {
    auto r = generator::loadConfig("", {bad});
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_NE(r.error().find("decoys"), std::string::npos) << r.error();
  }
}

// Rendered: a decoy has the target's shape (its pixels lie inside the target's projected 3D box at the decoy's
// pose, and fill a good part of it) in another skin, and is no label: the samples carry the targets only, in the
// same poses as without decoys.
TEST(Generator, DecoysHaveTheTargetsShapeAndNoLabel) {
  auto args = kArgs;
  for (const char* a : {"distractors_per_image=0", "decoys=2"}) args.push_back(a);
  auto cfg = generator::loadConfig("", args).take();
  auto with = generator::Generator::create(cfg, /*seed=*/9).take();
  cfg.decoys = 0;
  auto without = generator::Generator::create(cfg, /*seed=*/9).take();
  const std::vector<std::int64_t> indices = {0, 1, 2, 3, 4, 5};
  const auto a = with.render(indices).take();
  const auto sa = with.generate(indices).take(), sb = without.generate(indices).take();
  const model::Model target = model::loadModelByNameOrPath(cfg.objects[0]).take();
  int seen = 0, skins_differ = 0, filled = 0;
  for (size_t i = 0; i < indices.size(); ++i) {
    SCOPED_TRACE("image " + std::to_string(i));
    ASSERT_EQ(a[i].spec.distractors.size(), 2u);
    ASSERT_EQ(sa[i].instances.size(), sb[i].instances.size());
    for (size_t k = 0; k < sa[i].instances.size(); ++k)
      EXPECT_LT((sa[i].instances[k].pose.t_m2c - sb[i].instances[k].pose.t_m2c).norm(), 1e-12);
    const cv::Mat target_px = a[i].ids == 1;
    for (int d = 0; d < 2; ++d) {
      const auto& o = a[i].spec.distractors[static_cast<size_t>(d)];
      const cv::Mat px = a[i].ids == (2 + d);
      const int n = cv::countNonZero(px);
      if (n < 300) continue;  // hidden or cut off
      std::vector<cv::Point2f> corners;
      for (int c = 0; c < 8; ++c) {
        const Eigen::Vector2d uv = a[i].spec.camera.project(o.pose.apply(target.box.corner(c)));
        corners.emplace_back(static_cast<float>(uv.x()), static_cast<float>(uv.y()));
      }
      std::vector<cv::Point2f> hull;
      cv::convexHull(corners, hull);
      std::vector<cv::Point> nz;
      cv::findNonZero(px, nz);
      int outside = 0;
      for (const auto& p : nz) outside += cv::pointPolygonTest(hull, cv::Point2f(p), /*measureDist=*/true) < -1.5;
      EXPECT_EQ(outside, 0) << "decoy pixels beyond the target's box at the decoy's pose";
      ++seen;
      // Whole in the image and in front of the target: it fills a good part of that box, as the target would.
      cv::Mat hull_mask = cv::Mat::zeros(px.size(), CV_8U);
      std::vector<cv::Point> hull_i;
      for (const auto& p : hull) hull_i.emplace_back(cvRound(p.x), cvRound(p.y));
      cv::fillConvexPoly(hull_mask, hull_i, 255);
      const bool whole = std::all_of(hull.begin(), hull.end(), [&](const cv::Point2f& p) {
        return p.x >= 0 && p.y >= 0 && p.x <= px.cols - 1 && p.y <= px.rows - 1;
      });
      if (whole && cv::countNonZero(target_px & hull_mask) == 0) {
        EXPECT_GT(n, 0.25 * cv::contourArea(hull)) << "a decoy much smaller than the target";
        ++filled;
      }
      if (cv::countNonZero(target_px) > 300) {
        cv::Scalar mt, st, md, sd;
        cv::meanStdDev(a[i].rgb, mt, st, target_px);
        cv::meanStdDev(a[i].rgb, md, sd, px);
        skins_differ += std::abs(mt[0] - md[0]) + std::abs(mt[1] - md[1]) + std::abs(mt[2] - md[2]) > 30;
      }
    }
  }
  EXPECT_GE(seen, 3) << "too few decoys in sight: the shape check tested little";
  EXPECT_GE(filled, 1) << "no decoy whole in sight: the size check tested nothing";
  EXPECT_GE(skins_differ, 1) << "every decoy looks like the target";
}

// The texture is a function of its seed, differs between seeds, and is not flat: each 40 x 40 tile has edges or
// colour changes (a flat image would teach nothing about clutter).
TEST(Backgrounds, ProceduralTextureIsDeterministicAndVaried) {
  const cv::Mat a = generator::proceduralBackground(11, 320, 240), b = generator::proceduralBackground(11, 320, 240);
  const cv::Mat c = generator::proceduralBackground(12, 320, 240);
  ASSERT_EQ(a.type(), CV_8UC3);
  ASSERT_EQ(a.size(), cv::Size(320, 240));
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(a, c, cv::NORM_L1) / a.total(), 10.0);
  std::vector<double> means;
  for (std::uint64_t seed = 1; seed <= 50; ++seed) {
    const cv::Mat t = generator::proceduralBackground(seed * 7919, 160, 120);
    cv::Scalar mean, sd;
    cv::meanStdDev(t, mean, sd);
    EXPECT_GT(sd[0] + sd[1] + sd[2], 6.0) << "seed " << seed << ": nearly flat";
    means.push_back(mean[0]);
  }
  const double lo = *std::min_element(means.begin(), means.end()), hi = *std::max_element(means.begin(), means.end());
  EXPECT_GT(hi - lo, 40.0) << "50 textures of about one brightness";
}

// A rendered image over a procedural background: outside the objects its pixels are the texture's (the
// augmentations are off here), not a photo's. Second path: the sampler's draw and proceduralBackground by hand.
TEST(Generator, ProceduralBackgroundIsWhatTheImageShowsOutsideTheObjects) {
  auto args = kArgs;
  for (const char* a : {"background_procedural=1", "hsv_h=0", "hsv_s=0", "hsv_v=0", "blur_prob=0", "noise_std=0", "distractors_per_image=0",
                        "inplane_rotation=0"})
    args.push_back(a);
  auto cfg = generator::loadConfig("", args).take();
  auto g = generator::Generator::create(cfg, /*seed=*/5).take();
  const generator::SceneSampler sampler(cfg, static_cast<int>(g.targets().size()), static_cast<int>(g.backgroundFiles().size()), {});
  const auto samples = g.generate({0, 1}).take();
  for (const auto& s : samples) {
    const auto spec = sampler.sample(generator::imageSeed(5, s.index));
    ASSERT_NE(spec.background.procedural, 0u);
    const cv::Mat texture = generator::proceduralBackground(spec.background.procedural, cfg.width, cfg.height);  // BGR, as s.rgb
    cv::Mat outside = s.instances.empty() ? cv::Mat(s.rgb.size(), CV_8U, cv::Scalar(255)) : s.instances[0].mask == 0;
    cv::erode(outside, outside, cv::Mat(), {-1, -1}, 2);  // away from the anti-aliased silhouette
    ASSERT_GT(cv::countNonZero(outside), 1000);
    cv::Mat diff;
    cv::absdiff(s.rgb, texture, diff);
    cv::Mat diff1;
    cv::cvtColor(diff, diff1, cv::COLOR_BGR2GRAY);
    double max_diff = 0;
    cv::minMaxLoc(diff1, nullptr, &max_diff, nullptr, nullptr, outside);
    EXPECT_LE(max_diff, 1.0) << "image " << s.index;
  }
}

// ---------------------------------------------------------------------------------------------- BOP source

namespace {

// Copy of the reference dataset that a test may change.
fs::path copyOfReference(const std::string& name) {
  const fs::path dir = tempDir(name);
  fs::copy(reference(), dir, fs::copy_options::recursive);
  return dir;
}

std::vector<generator::Sample> streamSamples() {
  auto cfg = generator::loadConfig("", kArgs).take();
  auto g = std::make_shared<generator::Generator>(generator::Generator::create(cfg, /*seed=*/7).take());
  generator::Stream stream(g, 0, kCount, /*workers=*/1, /*capacity=*/4);
  std::vector<generator::Sample> out;
  while (auto s = stream.next()) out.push_back(std::move(*s));
  return out;
}

// The BOP source gives back the stream's targets: keypoints, visibility, boxes, sigma, R.
void expectSameTargets(const generator::BopSource& src, const std::vector<generator::Sample>& stream) {
  ASSERT_EQ(src.size(), stream.size());
  int kps = 0, occluded = 0;
  for (size_t i = 0; i < stream.size(); ++i) {
    const generator::Sample got = src.load(i).take();
    const generator::Sample& want = stream[i];
    EXPECT_EQ(got.scene_id, want.scene_id);
    EXPECT_EQ(got.im_id, want.im_id);
    EXPECT_LT((got.camera.K - want.camera.K).norm(), 1e-9);
    ASSERT_EQ(got.instances.size(), want.instances.size());
    for (size_t k = 0; k < want.instances.size(); ++k) {
      const auto& a = got.instances[k];
      const auto& b = want.instances[k];
      EXPECT_EQ(a.obj_id, b.obj_id);
      EXPECT_LT((a.pose.R_m2c - b.pose.R_m2c).norm(), 1e-9);
      EXPECT_LT((a.pose.t_m2c - b.pose.t_m2c).norm(), 1e-9);
      EXPECT_EQ(a.bbox_obj.x, b.bbox_obj.x);
      EXPECT_EQ(a.bbox_obj.w, b.bbox_obj.w);
      EXPECT_EQ(a.bbox_visib.x, b.bbox_visib.x);
      EXPECT_EQ(a.bbox_visib.y, b.bbox_visib.y);
      EXPECT_EQ(a.bbox_visib.w, b.bbox_visib.w);
      EXPECT_EQ(a.bbox_visib.h, b.bbox_visib.h);
      EXPECT_EQ(a.px_count_visib, b.px_count_visib);
      EXPECT_NEAR(a.visib_fract, b.visib_fract, 1e-12);
      for (int q = 0; q < geometry::kNumKeypoints; ++q) {
        EXPECT_LT((a.keypoints[q].uv - b.keypoints[q].uv).norm(), 1e-4) << "image " << i << " keypoint " << q;
        EXPECT_EQ(a.keypoints[q].visibility, b.keypoints[q].visibility) << "image " << i << " keypoint " << q;
        EXPECT_NEAR(a.keypoints[q].z, b.keypoints[q].z, 1e-9);
        occluded += b.keypoints[q].visibility == generator::KeypointVisibility::Occluded;
        ++kps;
      }
    }
  }
  EXPECT_GT(occluded, 0) << "no occluded keypoint: the comparison would not catch a wrong rule";
  EXPECT_EQ(kps, kCount * geometry::kNumKeypoints);
}

}  // namespace

// Targets across the image border: px_count_all, visib_fract and bbox_obj count the whole silhouette, as
// bop_toolkit's calc_gt_info does. Second path: the written model (PLY, mm) and pose rendered alone on its
// canvas of 3 x 3 images, where the generator renders the tiles around the image one by one.
TEST(Generator, TruncatedTargetsCountTheSilhouetteBeyondTheBorder) {
  const fs::path dir = tempDir("truncated");
  // Near and large: most targets cross the border. No augmentation: the labels are exact, not warped.
  ASSERT_EQ(runCli({"generate", "--out", dir.string(), "--count", "12", "--seed", "3", "width=320", "height=240", "fx=286.2",
                    "fy=286.8", "cx=162.6", "cy=121.0", "d_min=0.2", "d_max=0.3", "margin=0.02", "distractors_per_image=1"}),
            0);
  model::LoadOptions lo;
  lo.unit = model::Unit::Millimetre;
  lo.recentre = false;
  lo.load_textures = false;
  const model::Model m = model::loadModel((dir / "models" / "obj_000001.ply").string(), lo).take();
  auto ren = renderer::RendererBuilder().maxFramesInFlight(1).build().take();
  const renderer::MeshHandle mesh = ren.addMesh(m.mesh).take();
  const fs::path scene = dir / "train_synt" / "000000";
  const json gt = json::parse(readFile(scene / "scene_gt.json"));
  const json info = json::parse(readFile(scene / "scene_gt_info.json"));
  const json cams = json::parse(readFile(scene / "scene_camera.json"));
  int truncated = 0, checked = 0;
  for (const auto& [im, gts] : gt.items()) {
    Eigen::Matrix3d K;
    for (int i = 0; i < 9; ++i) K(i / 3, i % 3) = cams[im]["cam_K"][i];
    renderer::Frame f;
    f.camera = geometry::PinholeCamera::fromIntrinsics(K(0, 0), K(1, 1), K(0, 2) + 320, K(1, 2) + 240, 3 * 320, 3 * 240);
    f.read_color = f.read_depth = false;
    for (size_t g = 0; g < gts.size(); ++g) {
      renderer::Instance inst;
      inst.mesh = mesh;
      for (int i = 0; i < 9; ++i) inst.pose.R_m2c(i / 3, i % 3) = gts[g]["cam_R_m2c"][i];
      for (int i = 0; i < 3; ++i) inst.pose.t_m2c[i] = gts[g]["cam_t_m2c"][i].get<double>() * 1e-3;
      f.instances = {inst};
      const auto res = ren.render({f}).take();
      const cv::Mat canvas = cv::Mat(3 * 240, 3 * 320, CV_16U, const_cast<std::uint16_t*>(res[0].ids.data())) != 0;
      const int n_all = cv::countNonZero(canvas), n_in = cv::countNonZero(canvas(cv::Rect(320, 240, 320, 240)));
      const json& in = info[im][g];
      SCOPED_TRACE("image " + im + " gt " + std::to_string(g));
      EXPECT_NEAR(in["px_count_all"].get<int>(), n_all, 2 + n_all / 1000);
      if (in["px_count_visib"].get<int>() > 0) {
        const cv::Rect r = cv::boundingRect(canvas);
        EXPECT_NEAR(in["bbox_obj"][0].get<int>(), r.x - 320, 1);
        EXPECT_NEAR(in["bbox_obj"][1].get<int>(), r.y - 240, 1);
        EXPECT_NEAR(in["bbox_obj"][2].get<int>(), r.width - 1, 1);
        EXPECT_NEAR(in["bbox_obj"][3].get<int>(), r.height - 1, 1);
        EXPECT_NEAR(in["visib_fract"].get<double>(), in["px_count_visib"].get<double>() / n_all, 1e-3);
      } else {
        EXPECT_EQ(in["bbox_obj"], json::array({-1, -1, -1, -1}));  // bop_toolkit: no box without a visible pixel
      }
      truncated += n_all > n_in + 50;
      ++checked;
    }
  }
  EXPECT_EQ(checked, 12);
  EXPECT_GE(truncated, 3) << "too few targets across the border to test anything";
  // Read back as a training source: the part beyond the border is only in scene_gt_info.json, and kept.
  const auto src = generator::BopSource::open((dir / "train_synt").string()).take();
  int read_truncated = 0;
  for (size_t i = 0; i < src.size(); ++i) {
    const generator::Sample smp = src.load(i).take();
    const json& in = info[std::to_string(src.image(i).im_id)];
    for (size_t g = 0; g < smp.instances.size(); ++g) {
      EXPECT_EQ(smp.instances[g].px_count_all, in[g]["px_count_all"].get<int>());
      EXPECT_NEAR(smp.instances[g].visib_fract, in[g]["visib_fract"].get<double>(), 1e-12);
      read_truncated += smp.instances[g].truncation.px_outside > 50;
    }
  }
  EXPECT_EQ(read_truncated, truncated);
  fs::remove_all(dir);
}

namespace {

// A disc of radius r (pixels) at centre c, drawn on bop_toolkit's canvas for a W x H image: the label of an
// unoccluded instance with the part beyond the border on the canvas.
generator::Sample discSample(Eigen::Vector2d c, double r, int W, int H) {
  generator::Sample s;
  s.rgb = cv::Mat(H, W, CV_8UC3, cv::Scalar::all(90));
  s.camera = geometry::PinholeCamera::fromIntrinsics(300, 300, W / 2.0, H / 2.0, W, H);
  generator::InstanceLabel l;
  l.mask_canvas = cv::Mat::zeros(3 * H, 3 * W, CV_8U);
  for (int v = 0; v < 3 * H; ++v)  // the pixels whose centres lie in the disc: pi r^2 of them, up to the rim
    for (int u = 0; u < 3 * W; ++u)
      if ((Eigen::Vector2d(u - W, v - H) - c).squaredNorm() <= r * r) l.mask_canvas.at<std::uint8_t>(v, u) = 255;
  l.mask = l.mask_canvas(cv::Rect(W, H, W, H)).clone();
  l.mask_visib = l.mask.clone();
  if (cv::countNonZero(l.mask_canvas) == cv::countNonZero(l.mask)) l.mask_canvas = cv::Mat();
  generator::updateMaskStatistics(l);
  s.instances.push_back(l);
  return s;
}

}  // namespace

// Warps carry the silhouette beyond the border: its area follows the map (pi r^2 z^2 for a zoom by z, pi r^2
// for a rotation), whether the part outside was there before, is pushed out, or comes back in.
TEST(Labels, WarpsKeepTheSilhouetteBeyondTheBorder) {
  constexpr int W = 160, H = 120;
  constexpr double kPi = 3.14159265358979;
  auto area = [](double r) { return kPi * r * r; };
  // Half out of the right border.
  generator::Sample s = discSample({W - 1.0, 60.0}, 20.0, W, H);
  const generator::InstanceLabel& a = s.instances[0];
  EXPECT_NEAR(a.px_count_all, area(20), 0.02 * area(20));
  EXPECT_NEAR(a.visib_fract, 0.5, 0.03);
  EXPECT_NEAR(a.bbox_obj.x + a.bbox_obj.w, W - 1 + 20, 1);  // beyond the last column
  // A rotation about the principal point keeps the area, while the part in the image changes.
  generator::rotateInPlane(s, 0.5, 0.01);
  EXPECT_NEAR(s.instances[0].px_count_all, area(20), 0.02 * area(20));
  // Zooming out by 2 about the top-left corner brings the whole disc in: nothing left outside.
  generator::zoomImage(s, 0.5, {-0.5, -0.5}, 0.01);
  EXPECT_TRUE(s.instances[0].mask_canvas.empty());
  EXPECT_EQ(s.instances[0].truncation.px_outside, 0);
  EXPECT_NEAR(s.instances[0].px_count_all, area(10), 0.05 * area(10));
  // A disc wholly in the image, zoomed in by 2 about the image centre so that it crosses the border.
  generator::Sample t = discSample({120.0, 60.0}, 10.0, W, H);
  EXPECT_TRUE(t.instances[0].mask_canvas.empty());
  generator::zoomImage(t, 2.0, {W / 2.0 - 0.5, H / 2.0 - 0.5}, 0.01);
  const generator::InstanceLabel& b = t.instances[0];  // centre now (160.5, 60.5), radius 20: over half of it outside
  EXPECT_FALSE(b.mask_canvas.empty());
  EXPECT_NEAR(b.px_count_all, area(20), 0.03 * area(20));
  EXPECT_LT(cv::countNonZero(b.mask), 0.5 * b.px_count_all);
  EXPECT_NEAR(b.bbox_obj.x + b.bbox_obj.w, 160.5 + 20, 1.5);
}

TEST(BopSource, GivesTheStreamsTargetsWithAndWithoutKeypointFiles) {
  const auto stream = streamSamples();
  generator::BopSourceOptions o;
  expectSameTargets(generator::BopSource::open((reference() / "train_synt").string(), o).take(), stream);
  // Without scene_gt_kp.json the keypoints come from the pose and models_info.json, visibility from the depth PNG.
  const fs::path dir = copyOfReference("nokp");
  for (const auto& e : fs::directory_iterator(dir / "train_synt")) fs::remove(e.path() / "scene_gt_kp.json");
  expectSameTargets(generator::BopSource::open((dir / "train_synt").string(), o).take(), stream);
  fs::remove_all(dir);
}

TEST(BopSource, ImagesWithoutTheObjectsAreNegatives) {
  // A dataset written with negatives: its object-free images are kept (as negatives) when asked, else left out.
  const fs::path dir = tempDir("negatives");
  ASSERT_EQ(runCli(generateArgs(dir, {"negatives=0.5", "renderers=1"})), 0);
  const json gt = json::parse(readFile(dir / "train_synt" / "000000" / "scene_gt.json"));
  ASSERT_FALSE(gt.empty());
  generator::BopSourceOptions o;
  o.negatives = true;
  const auto all = generator::BopSource::open((dir / "train_synt").string(), o).take();
  EXPECT_EQ(all.size(), static_cast<size_t>(kCount));
  size_t empty = 0;
  for (size_t i = 0; i < all.size(); ++i) {
    const generator::Sample s = all.load(i).take();
    EXPECT_EQ(s.instances.size(), all.image(i).instances.size());
    empty += s.instances.empty();
  }
  EXPECT_GT(empty, 0u);
  EXPECT_LT(empty, static_cast<size_t>(kCount));
  o.negatives = false;
  EXPECT_EQ(generator::BopSource::open((dir / "train_synt").string(), o).take().size(), kCount - empty);
  fs::remove_all(dir);
}

TEST(BopSource, BackgroundReplacementKeepsLabelsAndObjectPixels) {
  const auto src = generator::BopSource::open((reference() / "train_synt").string()).take();
  auto aug = generator::loadConfig("", {"hsv_h=0", "hsv_s=0", "hsv_v=0", "inplane_rotation=0", "blur_prob=0", "noise_std=0"}).take();
  generator::BackgroundPhotos photos = generator::BackgroundPhotos::open(YK6D_ASSETS_DIR "/backgrounds", 4).take();
  for (size_t i = 0; i < 3; ++i) {
    const generator::Sample plain = src.load(i).take();
    const generator::Sample rep = src.loadAugmented(i, /*image_seed=*/100 + i, aug, /*bg_replace=*/1.0, &photos).take();
    const generator::Sample none = src.loadAugmented(i, 100 + i, aug, /*bg_replace=*/0.0, &photos).take();
    EXPECT_EQ(cv::norm(none.rgb, plain.rgb, cv::NORM_INF), 0) << "no augmentation configured: the image must not change";
    cv::Mat objects = cv::Mat::zeros(plain.rgb.size(), CV_8U);
    for (const auto& l : plain.instances) objects |= l.mask_visib;
    ASSERT_GT(cv::countNonZero(objects), 0);
    EXPECT_EQ(cv::norm(rep.rgb, plain.rgb, cv::NORM_INF, objects), 0) << "object pixels changed";
    cv::Mat diff;
    cv::absdiff(rep.rgb, plain.rgb, diff);
    cv::cvtColor(diff, diff, cv::COLOR_BGR2GRAY);
    const int outside = plain.rgb.rows * plain.rgb.cols - cv::countNonZero(objects);
    EXPECT_GT(cv::countNonZero((diff > 0) & ~objects), outside / 2) << "the background was not replaced";
    ASSERT_EQ(rep.instances.size(), plain.instances.size());
    for (size_t k = 0; k < plain.instances.size(); ++k) {
      const auto& a = rep.instances[k];
      const auto& b = plain.instances[k];
      EXPECT_EQ(cv::norm(a.mask_visib, b.mask_visib, cv::NORM_INF), 0);
      EXPECT_EQ(cv::norm(a.mask, b.mask, cv::NORM_INF), 0);
      EXPECT_EQ((a.pose.R_m2c - b.pose.R_m2c).norm(), 0);
      EXPECT_EQ(a.bbox_visib.w, b.bbox_visib.w);
      for (int q = 0; q < geometry::kNumKeypoints; ++q) {
        EXPECT_EQ(a.keypoints[q].uv, b.keypoints[q].uv);
        EXPECT_EQ(a.keypoints[q].visibility, b.keypoints[q].visibility);
      }
    }
  }
}

TEST(BopSource, InPlaneRotationMovesKeypointsWithThePose) {
  const fs::path dir = copyOfReference("rot");
  for (const auto& e : fs::directory_iterator(dir / "train_synt")) fs::remove(e.path() / "scene_gt_kp.json");
  const auto src = generator::BopSource::open((dir / "train_synt").string()).take();
  auto aug = generator::loadConfig("", {"inplane_rotation=60"}).take();
  const auto kps_model = geometry::modelKeypoints(src.model(1).box);
  int moved = 0;
  for (size_t i = 0; i < src.size(); ++i) {
    const generator::Sample before = src.load(i).take();
    const generator::Sample s = src.loadAugmented(i, /*image_seed=*/i, aug, 0.0, nullptr).take();
    for (size_t k = 0; k < s.instances.size(); ++k) {
      const auto expect = geometry::projectKeypoints(kps_model, s.instances[k].pose, s.camera);
      for (int q = 0; q < geometry::kNumKeypoints; ++q) {
        EXPECT_LT((s.instances[k].keypoints[q].uv - expect[q]).norm(), 1e-6) << "image " << i << " keypoint " << q;
        moved += (s.instances[k].keypoints[q].uv - before.instances[k].keypoints[q].uv).norm() > 1.0;
      }
      EXPECT_NEAR(s.instances[k].pose.t_m2c.z(), before.instances[k].pose.t_m2c.z(), 1e-12) << "R_z keeps the depth";
    }
  }
  EXPECT_GT(moved, kCount * 4) << "the rotation did not move the keypoints";
  fs::remove_all(dir);
}

TEST(BopSource, ZoomMovesKeypointsWithTheIntrinsics) {
  // Zoom changes K only: keypoints re-projected from the unchanged pose through K' are the moved keypoints,
  // and the depth at a keypoint's new pixel is what it was at the old one.
  const auto src = generator::BopSource::open((reference() / "train_synt").string()).take();
  auto aug = generator::loadConfig("", {"zoom=0.6", "hsv_h=0", "hsv_s=0", "hsv_v=0", "blur_prob=0", "noise_std=0"}).take();
  const auto kps_model = geometry::modelKeypoints(src.model(1).box);
  int moved = 0, zoomed = 0, inside_both = 0, same_visibility = 0;
  for (size_t i = 0; i < src.size(); ++i) {
    const generator::Sample before = src.load(i).take();
    const generator::Sample s = src.loadAugmented(i, /*image_seed=*/i, aug, 0.0, nullptr).take();
    const double z = s.camera.K(0, 0) / before.camera.K(0, 0);
    EXPECT_NEAR(s.camera.K(1, 1) / before.camera.K(1, 1), z, 1e-12);
    EXPECT_GE(z, 1 / 1.6 - 1e-12);
    EXPECT_LE(z, 1.6 + 1e-12);
    zoomed += std::abs(z - 1) > 0.05;
    for (size_t k = 0; k < s.instances.size(); ++k) {
      EXPECT_EQ((s.instances[k].pose.R_m2c - before.instances[k].pose.R_m2c).norm(), 0);
      EXPECT_EQ((s.instances[k].pose.t_m2c - before.instances[k].pose.t_m2c).norm(), 0);
      const auto expect = geometry::projectKeypoints(kps_model, s.instances[k].pose, s.camera);
      for (int q = 0; q < geometry::kNumKeypoints; ++q) {
        const auto& kp = s.instances[k].keypoints[q];
        EXPECT_LT((kp.uv - expect[q]).norm(), 1e-6) << "image " << i << " keypoint " << q;
        moved += (kp.uv - before.instances[k].keypoints[q].uv).norm() > 1.0;
        // The depth moved with the image: a keypoint inside both images keeps its occlusion (up to resampling).
        const auto was = before.instances[k].keypoints[q].visibility;
        if (kp.visibility != generator::KeypointVisibility::Outside && was != generator::KeypointVisibility::Outside) {
          ++inside_both;
          same_visibility += kp.visibility == was;
        }
      }
      if (z < 1 && before.instances[k].px_count_visib > 100) {  // zooming out keeps every pixel in the image
        EXPECT_NEAR(static_cast<double>(s.instances[k].px_count_visib) / before.instances[k].px_count_visib, z * z, 0.25 * z * z + 0.1);
      }
    }
  }
  EXPECT_GT(zoomed, kCount / 2) << "zoom=0.6 hardly zoomed";
  ASSERT_GT(inside_both, kCount * 4);
  EXPECT_GE(same_visibility, 0.9 * inside_both);
  EXPECT_GT(moved, kCount * 4) << "the zoom did not move the keypoints";
}

TEST(BopSource, BadInputNamesTheFile) {
  const fs::path dir = copyOfReference("bad");
  const std::string split = (dir / "train_synt").string();
  // An object without a model.
  generator::BopSourceOptions o;
  o.objects = {99};
  auto r = generator::BopSource::open(split, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().find("models_info.json"), std::string::npos) << r.error();
  EXPECT_NE(r.error().find("99"), std::string::npos) << r.error();
  // An image list naming an image the split does not have, and a malformed one.
  std::ofstream(dir / "list.txt") << "0 1\n7 3\n";
  o.objects.clear();
  o.images = (dir / "list.txt").string();
  r = generator::BopSource::open(split, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().find("list.txt"), std::string::npos) << r.error();
  EXPECT_NE(r.error().find("scene 7 image 3"), std::string::npos) << r.error();
  std::ofstream(dir / "list.txt") << "0 x\n";
  r = generator::BopSource::open(split, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().find("list.txt:1"), std::string::npos) << r.error();
  o.images.clear();
  // A mask of the wrong size, an image that cannot be decoded.
  const fs::path scene = dir / "train_synt" / "000000";
  cv::imwrite((scene / "mask_visib" / "000001_000000.png").string(), cv::Mat::zeros(10, 10, CV_8U));
  std::ofstream(scene / "rgb" / "000002.jpg") << "not a jpeg";
  auto src = generator::BopSource::open(split, o).take();
  auto bad_mask = src.load(1);
  ASSERT_FALSE(bad_mask.ok());
  EXPECT_NE(bad_mask.error().find("000001_000000.png"), std::string::npos) << bad_mask.error();
  EXPECT_NE(bad_mask.error().find("10x10"), std::string::npos) << bad_mask.error();
  auto bad_image = src.load(2);
  ASSERT_FALSE(bad_image.ok());
  EXPECT_NE(bad_image.error().find("000002.jpg"), std::string::npos) << bad_image.error();
  EXPECT_TRUE(src.load(3).ok());
  // A scene without scene_camera.json, or without scene_gt.json.
  fs::remove(dir / "train_synt" / "000001" / "scene_camera.json");
  r = generator::BopSource::open(split, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().find("000001/scene_camera.json"), std::string::npos) << r.error();
  fs::remove(dir / "train_synt" / "000001" / "scene_gt.json");
  r = generator::BopSource::open(split, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().find("000001/scene_gt.json"), std::string::npos) << r.error();
  for (const std::string& e : {r.error(), bad_mask.error(), bad_image.error()}) EXPECT_EQ(e.find('\n'), std::string::npos);
  fs::remove_all(dir);
}

// The struct's defaults and the bundled configs/generate.yaml (which loadConfig reads first) agree key by key:
// a program that fills GeneratorConfig{} by hand renders what `yk6d generate` renders.
TEST(GeneratorConfig, StructDefaultsEqualTheBundledYaml) {
  const std::string from_struct = generator::toYaml(generator::GeneratorConfig{}), from_yaml = generator::toYaml(generator::loadConfig("").take());
  std::istringstream a(from_struct), b(from_yaml);
  std::string la, lb;
  int line = 0;
  while (std::getline(a, la) && std::getline(b, lb)) {
    ++line;
    EXPECT_EQ(la, lb) << "line " << line;
  }
  EXPECT_EQ(from_struct.size(), from_yaml.size());
}
