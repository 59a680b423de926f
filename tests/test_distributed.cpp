// Data-parallel training (distributed.hpp): the environment each scheduler sets, each rank's share of the
// draws, and two real ranks on localhost (yk6d launch, Gloo) against one rank with the whole batch.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <sys/wait.h>
#include <unistd.h>

#include <opencv2/core.hpp>

#include "yk6d/generator/generator.hpp"
#include "yk6d/trainer/weights/checkpoint.hpp"
#include "yk6d/trainer/weights/load_net.hpp"
#include "yk6d/trainer/training/distributed.hpp"
#include "yk6d/trainer/training/sources.hpp"
#include "temp_dir.hpp"

namespace fs = std::filesystem;
using namespace yk6d;
using namespace yk6d::trainer;

namespace {

generator::EnvLookup fakeEnv(std::map<std::string, std::string> vars) {
  return [vars = std::move(vars)](const std::string& name) -> std::optional<std::string> {
    const auto it = vars.find(name);
    if (it == vars.end()) return std::nullopt;
    return it->second;
  };
}

fs::path tempDir(const std::string& name) {
  const fs::path p = yk6d::test::removeAtExit(fs::temp_directory_path() / ("yk6d_test_distributed_" + name + "_" + std::to_string(::getpid())));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

struct Ran {
  int status = -1;  // exit status (-1: killed by a signal)
  std::string log;  // stdout and stderr
};
// Runs a shell command with its output in `log`.
Ran runLogged(const std::string& command, const fs::path& log) {
  const int rc = std::system((command + " > " + log.string() + " 2>&1").c_str());
  std::stringstream text;
  text << std::ifstream(log).rdbuf();
  return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, text.str()};
}

std::vector<double> readNumbers(const fs::path& p) {
  std::ifstream in(p);
  std::vector<double> v;
  for (double x; in >> x;) v.push_back(x);
  return v;
}

}  // namespace

TEST(DistEnv, MapsTorchrunAndSlurmVariables) {
  struct Row {
    std::map<std::string, std::string> env;
    int rank, world, local;
    std::string addr;
    int port;
    std::string error;  // non-empty: expected in the error
  };
  const std::vector<Row> rows = {
      {{}, 0, 1, 0, "", 29500, ""},
      {{{"WORLD_SIZE", "1"}}, 0, 1, 0, "", 29500, ""},
      {{{"WORLD_SIZE", "2"}, {"RANK", "1"}, {"LOCAL_RANK", "0"}, {"MASTER_ADDR", "node7"}, {"MASTER_PORT", "1234"}}, 1, 2, 0, "node7", 1234, ""},
      {{{"WORLD_SIZE", "4"}, {"RANK", "3"}, {"MASTER_ADDR", "10.0.0.1"}}, 3, 4, 3, "10.0.0.1", 29500, ""},  // LOCAL_RANK = RANK, port 29500
      // torchrun's variables win over Slurm's.
      {{{"WORLD_SIZE", "2"}, {"RANK", "0"}, {"MASTER_ADDR", "a"}, {"SLURM_STEP_ID", "0"}, {"SLURM_NTASKS", "8"}, {"SLURM_PROCID", "5"}}, 0, 2, 0, "a", 29500, ""},
      // An srun step.
      {{{"SLURM_STEP_ID", "0"}, {"SLURM_NTASKS", "4"}, {"SLURM_PROCID", "3"}, {"SLURM_LOCALID", "1"}, {"MASTER_ADDR", "n1"}, {"MASTER_PORT", "29600"}}, 3, 4, 1, "n1", 29600, ""},
      // A batch script outside srun is one process, whatever SLURM_NTASKS says.
      {{{"SLURM_NTASKS", "4"}, {"SLURM_PROCID", "0"}}, 0, 1, 0, "", 29500, ""},
      {{{"WORLD_SIZE", "2"}, {"RANK", "0"}}, 0, 0, 0, "", 0, "WORLD_SIZE=2 but MASTER_ADDR is not set"},
      {{{"SLURM_STEP_ID", "0"}, {"SLURM_NTASKS", "2"}, {"SLURM_PROCID", "1"}}, 0, 0, 0, "", 0, "SLURM_NTASKS=2 but MASTER_ADDR is not set"},
      {{{"WORLD_SIZE", "2"}, {"MASTER_ADDR", "a"}}, 0, 0, 0, "", 0, "RANK is not set"},
      {{{"WORLD_SIZE", "2"}, {"RANK", "2"}, {"MASTER_ADDR", "a"}}, 0, 0, 0, "", 0, "RANK='2' is not a whole number in 0..1 (below WORLD_SIZE)"},
      {{{"WORLD_SIZE", "two"}}, 0, 0, 0, "", 0, "WORLD_SIZE='two' is not a whole number in 1..65536"},
      {{{"WORLD_SIZE", "0"}}, 0, 0, 0, "", 0, "WORLD_SIZE='0' is not a whole number"},
      {{{"WORLD_SIZE", "2"}, {"RANK", "1x"}, {"MASTER_ADDR", "a"}}, 0, 0, 0, "", 0, "RANK='1x'"},
      {{{"WORLD_SIZE", "2"}, {"RANK", "1"}, {"MASTER_ADDR", "a"}, {"MASTER_PORT", "0"}}, 0, 0, 0, "", 0, "MASTER_PORT='0' is not a whole number in 1..65535"},
      {{{"WORLD_SIZE", "2"}, {"RANK", "1"}, {"MASTER_ADDR", ""}}, 0, 0, 0, "", 0, "MASTER_ADDR is not set"},
  };
  for (const auto& row : rows) {
    std::string trace;
    for (const auto& [k, v] : row.env) trace += k + "=" + v + " ";
    SCOPED_TRACE(trace);
    const auto r = resolveDistEnv(fakeEnv(row.env));
    if (!row.error.empty()) {
      ASSERT_FALSE(r.ok());
      EXPECT_NE(r.error().find(row.error), std::string::npos) << r.error();
      EXPECT_EQ(r.error().find('\n'), std::string::npos);
      continue;
    }
    ASSERT_TRUE(r.ok()) << r.error();
    EXPECT_EQ(r->rank, row.rank);
    EXPECT_EQ(r->world_size, row.world);
    EXPECT_EQ(r->local_rank, row.local);
    EXPECT_EQ(r->master_addr, row.addr);
    EXPECT_EQ(r->master_port, row.port);
  }
}

// Rank r of W with batch b takes global draws g with (g / b) % W == r, and renders only those: each rank's
// samples are, pixel for pixel, the single run's images at those indices.
TEST(DataParallel, RankSharesSplitTheSingleRunsBatches) {
  auto gc = generator::loadConfig("", {"width=96", "height=72", "fx=90", "fy=90", "cx=48", "cy=36", "d_min=0.3", "d_max=0.5",
                                       "distractors_per_image=0", "renderers=1"})
                .take();
  // One generator (one renderer) per mix, as one per process: a renderer takes one stream at a time.
  auto partOf = [&] {
    MixPart part;
    part.stream = std::make_shared<generator::Generator>(generator::Generator::create(gc, 5).take());
    part.name = "stream";
    return part;
  };
  MixOptions one;
  one.seed = 5;
  std::vector<generator::Sample> all;
  {
    SampleMix single({partOf()}, 0, one);
    for (int i = 0; i < 12; ++i) all.push_back(single.next());
  }
  for (int i = 0; i < 12; ++i) ASSERT_EQ(all[static_cast<size_t>(i)].index, i);
  const int world = 3, batch = 2;
  std::vector<int> seen(12, 0);
  for (int rank = 0; rank < world; ++rank) {
    SCOPED_TRACE("rank " + std::to_string(rank));
    MixOptions mo = one;
    mo.share = RankShare{rank, world, batch};
    // Resumed at global step 1 (W x b draws done), as a resumed run starts.
    SampleMix mix({partOf()}, world * batch, mo);
    for (int k = 0; k < 2; ++k) {
      const generator::Sample s = mix.next();
      const std::int64_t expect = world * batch * (1 + k / batch) + rank * batch + k % batch;
      ASSERT_EQ(s.index, expect);
      ++seen[static_cast<size_t>(s.index)];
      EXPECT_EQ(cv::norm(s.rgb, all[static_cast<size_t>(s.index)].rgb, cv::NORM_INF), 0.0);
    }
  }
  for (int i = 0; i < 12; ++i) EXPECT_EQ(seen[static_cast<size_t>(i)], i >= 6 && i < 12 ? 1 : 0) << i;
}

// Two ranks x batch 2 against one rank x batch 4 on the same images: the same loss at every step (relative
// 1e-4) and the same final weights (1e-5). BatchNorm runs on its running statistics (freeze_bn) so that it does
// not see per-rank batches, and SGD keeps float rounding from being amplified the way Adam's normalisation would.
// Only rank 0 writes.
TEST(DataParallel, TwoRanksMatchOneRankWithTheWholeBatch) {
  if (!distributedAvailable()) GTEST_SKIP() << "built without ProcessGroupGloo (libgloo-dev)";
  const fs::path dir = tempDir("equal");
  const std::string common =
      " imgsz=128 val_images=0 workers=1 warmup_epochs=0 epochs=2 epoch_images=8 freeze_bn=true optimizer=SGD lr0=0.01 ema=false"
      " gen.width=160 gen.height=120 gen.fx=143.1 gen.fy=143.4 gen.cx=80.1 gen.cy=60.0 gen.d_min=0.3 gen.d_max=0.5"
      " gen.distractors_per_image=0 gen.renderers=1 calib_images=8 project=" + dir.string();
  // yk6d with each step's loss written to dir/STEPS.txt.
  auto yk6d = [&](const std::string& steps) { return "YK6D_STEP_LOSSES=" + (dir / (steps + ".txt")).string() + " " + YK6D_BINARY; };
  const Ran two = runLogged(yk6d("two") + " launch --nproc 2 -- train batch=2 threads=1 name=two" + common, dir / "two.log");
  ASSERT_EQ(two.status, 0) << two.log;
  const Ran one = runLogged(yk6d("one") + " train batch=4 threads=2 name=one" + common, dir / "one.log");
  ASSERT_EQ(one.status, 0) << one.log;

  const std::vector<double> l2 = readNumbers(dir / "two.txt"), l1 = readNumbers(dir / "one.txt");
  ASSERT_EQ(l1.size(), 4u);  // 2 epochs x 8 images / 4 per step
  ASSERT_EQ(l2.size(), l1.size()) << "rank 0 logs each global step once";
  for (size_t i = 0; i < l1.size(); ++i) EXPECT_NEAR(l2[i], l1[i], 1e-4 * std::abs(l1[i])) << "step " << i;

  auto paramsOf = [](const fs::path& pt) {
    LoadedNet ln = loadNet(pt.string()).take();
    std::vector<torch::Tensor> p;
    for (const auto& t : ln.net->parameters()) p.push_back(t.detach().clone());
    return p;
  };
  // last.pt's EMA-free "model" weights: with ema=false best.pt holds them too.
  const auto p2 = paramsOf(dir / "two" / "weights" / "best.pt"), p1 = paramsOf(dir / "one" / "weights" / "best.pt");
  const auto p0 = paramsOf(dir / "one" / "weights" / "init.pt");
  ASSERT_EQ(p1.size(), p2.size());
  double max_diff = 0, moved = 0;
  for (size_t i = 0; i < p1.size(); ++i) {
    max_diff = std::max(max_diff, (p1[i] - p2[i]).abs().max().item<double>());
    moved = std::max(moved, (p1[i] - p0[i]).abs().max().item<double>());
  }
  EXPECT_LT(max_diff, 1e-5);
  EXPECT_GT(moved, 1e-3) << "the weights did not change: the comparison would prove nothing";
  // Another run's step losses (NAME.txt) and final weights (NAME/weights/best.pt) against the one-rank run's.
  auto expectLikeOneRank = [&](const std::string& name) {
    const std::vector<double> l = readNumbers(dir / (name + ".txt"));
    ASSERT_EQ(l.size(), l1.size()) << name;
    for (size_t i = 0; i < l1.size(); ++i) EXPECT_NEAR(l[i], l1[i], 1e-4 * std::abs(l1[i])) << name << " step " << i;
    const auto p = paramsOf(dir / name / "weights" / "best.pt");
    double diff = 0;
    for (size_t i = 0; i < p1.size(); ++i) diff = std::max(diff, (p1[i] - p[i]).abs().max().item<double>());
    EXPECT_LT(diff, 1e-5) << name;
  };

  // Rank 0 wrote one run folder; rank 1 nothing (no second run folder, no files elsewhere in the project).
  std::vector<std::string> runs;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_directory()) runs.push_back(e.path().filename().string());
  std::sort(runs.begin(), runs.end());
  EXPECT_EQ(runs, (std::vector<std::string>{"one", "two"}));
  EXPECT_NE(two.log.find("batch 2 per rank x 2 ranks = 4 (data-parallel"), std::string::npos) << two.log;
  EXPECT_EQ(two.log.find("error"), std::string::npos) << two.log;

  // The gradients summed in 1 MiB buckets while backward runs (dist_bucket_mb=1: a dozen buckets, some of them
  // with gradients that never arrive on a rank without positives): the same steps.
  const Ran bucketed =
      runLogged(yk6d("bucketed") + " launch --nproc 2 -- train batch=2 threads=1 name=bucketed dist_bucket_mb=1" + common, dir / "bucketed.log");
  ASSERT_EQ(bucketed.status, 0) << bucketed.log;
  EXPECT_NE(bucketed.log.find("the part backward did not hide"), std::string::npos) << bucketed.log;
  expectLikeOneRank("bucketed");
  fs::remove_all(dir / "bucketed");

  // --resume on another world size: two ranks stop after epoch 1 (time limit), one rank resumes with the global
  // batch the checkpoint was trained with (4 = 1 x 4, not train_args' 2) and ends where the one-rank run ended.
  const Ran cut = runLogged(yk6d("cut") + " launch --nproc 2 -- train batch=2 threads=1 name=cut time=0.00001" + common, dir / "cut.log");
  ASSERT_EQ(cut.status, 0) << cut.log;
  ASSERT_EQ(readNumbers(dir / "cut.txt").size(), 2u) << "stopped after epoch 1";
  const std::string last = (dir / "cut" / "weights" / "last.pt").string();
  const Ran resumed = runLogged(yk6d("cut") + " train --resume " + last + " threads=2", dir / "resumed.log");
  ASSERT_EQ(resumed.status, 0) << resumed.log;
  EXPECT_NE(resumed.log.find("resume: batch 4 per rank x 1 rank = 4"), std::string::npos) << resumed.log;
  expectLikeOneRank("cut");
  // Three ranks cannot share a global batch of 4: every rank refuses before training, naming the checkpoint.
  const Ran three = runLogged(std::string(YK6D_BINARY) + " launch --nproc 3 -- train --resume " + last + " threads=1", dir / "three.log");
  EXPECT_NE(three.status, 0);
  EXPECT_NE(three.log.find(last + ": trained with a global batch of 4, which 3 ranks cannot share equally"), std::string::npos) << three.log;
}
