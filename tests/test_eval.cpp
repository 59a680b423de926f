// Evaluation: hand-computed ADD and ADD-S cases on a small generated BOP split, and malformed results files.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <filesystem>
#include <fstream>

#include "yk6d/eval/evaluate.hpp"
#include "yk6d/eval/verify.hpp"
#include "yk6d/generator/bop.hpp"
#include "yk6d/geometry/box.hpp"
#include "yk6d/geometry/metrics.hpp"
#include "yk6d/geometry/pose.hpp"
#include "yk6d/model/primitives.hpp"
#include "temp_dir.hpp"

using namespace yk6d;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

fs::path tempDir(const std::string& name) {
  fs::path p = yk6d::test::removeAtExit(fs::temp_directory_path() / ("yk6d_test_eval_" + std::to_string(::getpid()) + "_" + name));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

std::string readFile(const fs::path& p) {
  std::ifstream in(p);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// woodToy (obj 1, no symmetry) and mamadeira (obj 2, continuous symmetry about its y axis), 8 images.
struct Dataset {
  fs::path dir = tempDir("data");
  json models_info;
  std::vector<json> gts;  // per scene_gt entry: {scene, im, obj_id, R (9), t (mm)}
  Dataset() {
    const std::string cmd = std::string(YK6D_BINARY) + " generate --out " + dir.string() +
                            " --count 8 width=160 height=120 fx=143 fy=143 cx=80 cy=60 distractors_per_image=0"
                            " targets_per_image=2 objects=[woodToy,mamadeira] > /dev/null 2>&1";
    EXPECT_EQ(std::system(cmd.c_str()), 0);
    models_info = json::parse(readFile(dir / "models" / "models_info.json"));
    const json gt = json::parse(readFile(dir / "train_synt" / "000000" / "scene_gt.json"));
    for (const auto& [im, list] : gt.items())
      for (const auto& e : list) gts.push_back({{"im", std::stoi(im)}, {"obj_id", e["obj_id"]}, {"R", e["cam_R_m2c"]}, {"t", e["cam_t_m2c"]}});
  }
  ~Dataset() { fs::remove_all(dir); }
};

Dataset& data() {
  static Dataset d;
  return d;
}

int gtCount(int obj_id) {
  int n = 0;
  for (const auto& g : data().gts) n += g["obj_id"].get<int>() == obj_id;
  return n;
}

// Writes a results CSV: every GT pose changed by `edit(R_m2c, t_mm, obj_id)`.
fs::path writeResults(const std::string& name, const std::function<void(Eigen::Matrix3d&, Eigen::Vector3d&, int)>& edit,
                      bool skip_obj2 = false) {
  const fs::path p = tempDir("csv") / (name + ".csv");
  std::ofstream out(p);
  out << "scene_id,im_id,obj_id,score,R,t,time\n";
  for (const auto& g : data().gts) {
    const int obj = g["obj_id"];
    if (skip_obj2 && obj == 2) continue;
    Eigen::Matrix3d R;
    for (int i = 0; i < 9; ++i) R(i / 3, i % 3) = g["R"][i];
    Eigen::Vector3d t(g["t"][0], g["t"][1], g["t"][2]);
    edit(R, t, obj);
    out << "0," << g["im"].get<int>() << "," << obj << ",1.0,";
    out.precision(17);
    for (int i = 0; i < 9; ++i) out << (i ? " " : "") << R(i / 3, i % 3);
    out << "," << t.x() << " " << t.y() << " " << t.z() << ",0.01\n";
  }
  return p;
}

eval::EvalReport score(const fs::path& csv) {
  return eval::evaluate(data().dir.string(), eval::readBopResultsCsv(csv.string()).take()).take();
}

}  // namespace

TEST(Eval, ExactPosesScorePerfectly) {
  const auto r = score(writeResults("exact", [](Eigen::Matrix3d&, Eigen::Vector3d&, int) {}));
  ASSERT_EQ(r.objects.size(), 2u);
  EXPECT_EQ(gtCount(1) + gtCount(2), 16);  // 8 images x 2 targets
  for (const auto& o : r.objects) {
    EXPECT_EQ(o.count, gtCount(o.obj_id));
    EXPECT_DOUBLE_EQ(o.add_s_01d, 1.0);
    EXPECT_DOUBLE_EQ(o.proj2d_5px, 1.0);
    EXPECT_DOUBLE_EQ(o.cm5deg5, 1.0);
    EXPECT_NEAR(o.rot_err_med_deg, 0.0, 1e-5);
    EXPECT_NEAR(o.trans_err_med_mm, 0.0, 1e-6);
  }
  EXPECT_EQ(r.missing, 0);
}

TEST(Eval, TranslationOffsetsGiveAddEqualToTheOffset) {
  // A pure translation moves every model point by |dt|, so ADD = |dt| exactly: 0.09 d passes, 0.11 d fails.
  // ADD-S (the symmetric bottle) is at most ADD, so for it only the passing case is certain.
  const double d1 = data().models_info["1"]["diameter"];
  const double d2 = data().models_info["2"]["diameter"];
  auto offset = [&](double frac) {
    return [=](Eigen::Matrix3d&, Eigen::Vector3d& t, int obj) { t.x() += frac * (obj == 1 ? d1 : d2); };
  };
  const auto pass = score(writeResults("near", offset(0.09)));
  const auto fail = score(writeResults("far", offset(0.11)));
  for (size_t i = 0; i < 2; ++i) {
    const double d = pass.objects[i].obj_id == 1 ? d1 : d2;
    EXPECT_DOUBLE_EQ(pass.objects[i].add_s_01d, 1.0);
    if (fail.objects[i].obj_id == 1) {
      EXPECT_DOUBLE_EQ(fail.objects[i].add_s_01d, 0.0);
    }
    EXPECT_NEAR(pass.objects[i].trans_err_med_mm, 0.09 * d, 1e-6);
    EXPECT_NEAR(fail.objects[i].trans_err_med_mm, 0.11 * d, 1e-6);
    EXPECT_NEAR(pass.objects[i].rot_err_med_deg, 0.0, 1e-5);
  }
}

TEST(Eval, SymmetricObjectUsesAddS) {
  // Turning both objects 90 deg about their model y axis: the bottle (symmetric about y) still matches under
  // ADD-S and every figure modulo symmetry; the wooden toy matches under none.
  const auto r = score(writeResults("turned", [](Eigen::Matrix3d& R, Eigen::Vector3d&, int) {
    R = R * Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  }));
  for (const auto& o : r.objects) {
    if (o.obj_id == 2) {
      EXPECT_DOUBLE_EQ(o.add_s_01d, 1.0) << "ADD-S should forgive a turn about the symmetry axis";
      EXPECT_NEAR(o.rot_err_med_deg, 0.0, 1e-4) << "the rotation error is taken modulo symmetry";
      EXPECT_DOUBLE_EQ(o.cm5deg5, 1.0);
      EXPECT_DOUBLE_EQ(o.proj2d_5px, 1.0) << "2D: the smallest mean projection distance over the symmetries";
      EXPECT_GT(o.mssd_recall, 0.99);
      EXPECT_GT(o.mspd_recall, 0.99);
    } else {
      EXPECT_NEAR(o.rot_err_med_deg, 90.0, 1e-4);
      EXPECT_DOUBLE_EQ(o.add_s_01d, 0.0) << "ADD must not forgive it for an asymmetric object";
      EXPECT_DOUBLE_EQ(o.cm5deg5, 0.0);
      EXPECT_LT(o.mssd_recall, 0.5);
    }
  }
}

// A cube declared in models.json with a discrete symmetry (quarter turns about z): the generated dataset's
// models_info.json lists the three turns, and a pose turned by 90 degrees about z scores perfect, modulo symmetry,
// while 45 degrees does not. A 4 x 2 x 2 box declared the same is warned about, naming the distance.
TEST(Eval, DeclaredDiscreteSymmetryForgivesItsTurns) {
  const fs::path assets = tempDir("cube_assets");
  fs::create_directories(assets / "models" / "cube");
  fs::create_directories(assets / "models" / "slab");
  const std::string cube_obj =
      "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n"
      "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";
  std::ofstream(assets / "models" / "cube" / "cube.obj") << cube_obj;
  std::ofstream(assets / "models" / "slab" / "slab.obj") << "v -2 -1 -1\nv 2 -1 -1\nv 2 1 -1\nv -2 1 -1\nv -2 -1 1\nv 2 -1 1\nv 2 1 1\nv -2 1 1\n"
                                                          << cube_obj.substr(cube_obj.find("f "));
  std::ofstream(assets / "models" / "models.json")
      << R"([{"name": "cube", "path": "models/cube/cube.obj", "native_unit": "cm", "symmetry_type": "discrete", "symmetry_axis": "Z", "symmetry_order": 4},
             {"name": "slab", "path": "models/slab/slab.obj", "native_unit": "cm", "symmetry_type": "discrete", "symmetry_axis": "Z", "symmetry_order": 4}])";
  const fs::path dir = tempDir("cube_data");
  const std::string base = std::string(YK6D_BINARY) + " generate --count 6 width=160 height=120 fx=143 fy=143 cx=80 cy=60 distractors_per_image=0 assets=" +
                           assets.string() + " backgrounds=" + std::string(YK6D_ASSETS_DIR) + "/backgrounds";
  const fs::path log = yk6d::test::removeAtExit(dir.string() + ".log");
  ASSERT_EQ(std::system((base + " --out " + dir.string() + " objects=[cube] > /dev/null 2> " + log.string()).c_str()), 0) << readFile(log);
  EXPECT_EQ(readFile(log).find("declared symmetry"), std::string::npos) << "an exact symmetry is not warned about: " << readFile(log);
  const json info = json::parse(readFile(dir / "models" / "models_info.json"));
  ASSERT_TRUE(info["1"].contains("symmetries_discrete"));
  EXPECT_EQ(info["1"]["symmetries_discrete"].size(), 3u);
  const json gt = json::parse(readFile(dir / "train_synt" / "000000" / "scene_gt.json"));
  auto results = [&](double turn_deg) {
    const fs::path p = yk6d::test::removeAtExit(dir.string() + "_turned.csv");
    std::ofstream out(p);
    out << "scene_id,im_id,obj_id,score,R,t,time\n";
    out.precision(17);
    for (const auto& [im, list] : gt.items())
      for (const auto& e : list) {
        Eigen::Matrix3d R;
        for (int i = 0; i < 9; ++i) R(i / 3, i % 3) = e["cam_R_m2c"][i];
        R = R * Eigen::AngleAxisd(turn_deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
        out << "0," << im << ",1,1.0,";
        for (int i = 0; i < 9; ++i) out << (i ? " " : "") << R(i / 3, i % 3);
        out << "," << e["cam_t_m2c"][0].get<double>() << " " << e["cam_t_m2c"][1].get<double>() << " " << e["cam_t_m2c"][2].get<double>() << ",0.01\n";
      }
    out.close();
    return eval::evaluate(dir.string(), eval::readBopResultsCsv(p.string()).take()).take();
  };
  const auto quarter = results(90), eighth = results(45);
  ASSERT_EQ(quarter.objects.size(), 1u);
  EXPECT_DOUBLE_EQ(quarter.objects[0].add_s_01d, 1.0);
  EXPECT_NEAR(quarter.objects[0].rot_err_med_deg, 0.0, 1e-4) << "modulo the declared quarter turns";
  EXPECT_GT(quarter.objects[0].mssd_recall, 0.99);
  EXPECT_NEAR(eighth.objects[0].rot_err_med_deg, 45.0, 1e-4);
  EXPECT_LT(eighth.objects[0].mssd_recall, 0.9);
  // The slab is not symmetric under a quarter turn about z: a warning naming the distance, and the data still made.
  const fs::path slab = tempDir("slab_data");
  ASSERT_EQ(std::system((base + " --out " + slab.string() + " objects=[slab] > /dev/null 2> " + log.string()).c_str()), 0) << readFile(log);
  const std::string warned = readFile(log);
  EXPECT_NE(warned.find("a declared symmetry moves the model by"), std::string::npos) << warned;
  EXPECT_NE(warned.find("mm on average"), std::string::npos) << warned;
  // A discrete declaration without its order is an error naming the model.
  std::ofstream(assets / "models" / "models.json")
      << R"([{"name": "cube", "path": "models/cube/cube.obj", "native_unit": "cm", "symmetry_type": "discrete", "symmetry_axis": "Z"}])";
  EXPECT_NE(std::system((base + " --out " + yk6d::test::removeAtExit(dir.string() + "_bad").string() + " objects=[cube] > /dev/null 2> " + log.string()).c_str()), 0);
  EXPECT_NE(readFile(log).find("model 'cube': discrete symmetry needs symmetry_order"), std::string::npos) << readFile(log);
  for (const fs::path& p : {assets, dir, slab}) fs::remove_all(p);
}

// The box depth's support points from a BOP models folder: vertices of the model, the extreme ones among them
// (the largest x of the set is the model's largest x); a missing model is an error naming its file.
TEST(Eval, SupportPointsAreTheModelsExtremeVertices) {
  const std::string models_dir = (data().dir / "models").string();
  const auto infos = generator::bop::readModelsInfo(models_dir + "/models_info.json").take();
  const auto sm = eval::loadScoringModel(models_dir, 1, infos.at(1)).take();
  const auto support = eval::loadSupportPoints(models_dir, 1, infos.at(1)).take();
  ASSERT_FALSE(support.empty());
  EXPECT_LT(support.size(), sm.points().size());
  double max_x_all = -1e9, max_x_support = -1e9;
  for (const auto& p : sm.points()) max_x_all = std::max(max_x_all, p.x());
  for (const auto& s : support) {
    max_x_support = std::max(max_x_support, s.x());
    const bool is_vertex = std::any_of(sm.points().begin(), sm.points().end(), [&](const Eigen::Vector3d& p) { return (p - s).norm() < 1e-12; });
    EXPECT_TRUE(is_vertex) << s.transpose();
  }
  EXPECT_DOUBLE_EQ(max_x_support, max_x_all);
  const auto missing = eval::loadSupportPoints(models_dir, 99, infos.at(1));
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().find("obj_000099.ply"), std::string::npos) << missing.error();
}

// Render-and-compare tells a flat object's pose from its planar twin, which the picture alone tells apart only by
// perspective: on 16 renders of the bundled phone seen by hand, the true poses are kept and their twins replaced,
// all but a few (near face-on, where the two nearly coincide). The models are the assets the set was made from.
TEST(Verify, RenderAndCompareTellsAFlatObjectFromItsPlanarTwin) {
  const fs::path dir = tempDir("twins");
  const std::string cmd = std::string(YK6D_BINARY) + " generate --out " + dir.string() +
                          " --count 16 --seed 3 width=320 height=240 fx=286 fy=286 cx=160 cy=120 objects=[iphone] views=handheld"
                          " distractors_per_image=0 targets_per_image=1 > /dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  const auto models = eval::datasetModels(dir.string()).take();
  ASSERT_EQ(models.size(), 1u);
  const int axis = geometry::thinBoxAxis(models.at(1).box);
  ASSERT_GE(axis, 0) << "the phone is flat";
  std::vector<eval::PoseEstimate> truth, twins;
  const auto reader = generator::bop::Reader::open((dir / "train_synt").string()).take();
  for (const auto& img : reader.scene(0).take())
    for (const auto& g : img.instances) {
      eval::PoseEstimate e;
      e.scene_id = img.scene_id, e.im_id = img.im_id, e.obj_id = g.obj_id, e.pose = g.pose;
      truth.push_back(e);
      e.pose.R_m2c = geometry::planarTwin(g.pose.R_m2c, g.pose.t_m2c, axis);
      twins.push_back(e);
    }
  ASSERT_EQ(truth.size(), 16u);
  const std::vector<eval::PoseEstimate> gt = truth;
  const int truth_replaced = eval::verifyPlanarTwins((dir / "train_synt").string(), models, truth).take();
  const int twins_replaced = eval::verifyPlanarTwins((dir / "train_synt").string(), models, twins).take();
  EXPECT_LE(truth_replaced, 3) << "true poses replaced by their twin";
  EXPECT_GE(twins_replaced, 13) << "twins kept";
  // The replaced twins are the true poses again (the twin of the twin).
  int back = 0;
  for (size_t i = 0; i < twins.size(); ++i) back += geometry::rotationErrorRad(twins[i].pose, gt[i].pose) < 1e-6;
  EXPECT_EQ(back, twins_replaced);
  // A non-flat object's estimates are left alone.
  std::map<int, model::Model> chunky;
  chunky.emplace(1, model::makePrimitive(model::Primitive::Box, Eigen::Vector3d(0.05, 0.05, 0.05)));
  EXPECT_EQ(eval::verifyPlanarTwins((dir / "train_synt").string(), chunky, twins).take(), 0);
}

TEST(Eval, MissingEstimatesCountAsWrongAndJsonHasTheKeys) {
  const auto r = score(writeResults("partial", [](Eigen::Matrix3d&, Eigen::Vector3d&, int) {}, /*skip_obj2=*/true));
  EXPECT_EQ(r.missing, gtCount(2));
  for (const auto& o : r.objects) EXPECT_DOUBLE_EQ(o.add_s_01d, o.obj_id == 1 ? 1.0 : 0.0);
  EXPECT_DOUBLE_EQ(r.mean.add_s_01d, 0.5);
  const json j = json::parse(eval::reportJson(r));
  for (const char* k : {"obj_id", "name", "count", "add_s_01d", "proj2d_5px", "cm5deg5", "rot_err_med_deg", "trans_err_med_mm"})
    EXPECT_TRUE(j["objects"][0].contains(k)) << k;
  for (const char* k : {"add_s_01d", "proj2d_5px", "cm5deg5", "rot_err_med_deg", "trans_err_med_mm"}) EXPECT_TRUE(j["mean"].contains(k)) << k;
}

// What writeBopResultsCsv writes, readBopResultsCsv reads back: ids, score, time, and the pose in metres to
// the 9 digits written (t in mm in the file).
TEST(Eval, ResultsCsvRoundTrips) {
  std::vector<eval::PoseEstimate> est(2);
  est[0].scene_id = 3;
  est[0].im_id = 17;
  est[0].obj_id = 5;
  est[0].score = 0.8125;
  est[0].time_s = 0.031;
  est[0].pose.R_m2c = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  est[0].pose.t_m2c = {0.0123456, -0.045678, 0.6543219};
  est[1].obj_id = 1;
  est[1].score = 0.25;
  const fs::path p = tempDir("roundtrip") / "results.csv";
  ASSERT_TRUE(eval::writeBopResultsCsv(p.string(), est).ok());
  const auto back = eval::readBopResultsCsv(p.string()).take();
  ASSERT_EQ(back.size(), est.size());
  for (size_t i = 0; i < est.size(); ++i) {
    EXPECT_EQ(back[i].scene_id, est[i].scene_id);
    EXPECT_EQ(back[i].im_id, est[i].im_id);
    EXPECT_EQ(back[i].obj_id, est[i].obj_id);
    EXPECT_DOUBLE_EQ(back[i].score, est[i].score);
    EXPECT_NEAR(back[i].time_s, est[i].time_s, 1e-12);
    EXPECT_LT((back[i].pose.R_m2c - est[i].pose.R_m2c).norm(), 1e-8);
    EXPECT_LT((back[i].pose.t_m2c - est[i].pose.t_m2c).norm(), 1e-9);
  }
}

TEST(Eval, MalformedResultsNameTheLine) {
  const fs::path p = tempDir("bad") / "bad.csv";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"0,0,1,1.0,1 0 0 0 1 0 0 0 1,0 0 500\n", "7 fields"},
      {"0,0,1,1.0,1 0 0 0 1 0 0 0,0 0 500,0.1\n", "R must be 9"},
      {"0,0,1,1.0,1 0 0 0 1 0 0 0 1,0 0,0.1\n", "t must be 3"},
      {"0,x,1,1.0,1 0 0 0 1 0 0 0 1,0 0 500,0.1\n", "integers"},
      {"0,0,1,nan,1 0 0 0 1 0 0 0 1,0 0 500,0.1\n", "score"},
  };
  for (const auto& [row, why] : cases) {
    std::ofstream(p) << "scene_id,im_id,obj_id,score,R,t,time\n" << row;
    auto r = eval::readBopResultsCsv(p.string());
    ASSERT_FALSE(r.ok()) << row;
    EXPECT_NE(r.error().find(p.string() + ":2"), std::string::npos) << r.error();
    EXPECT_NE(r.error().find(why), std::string::npos) << r.error();
  }
  EXPECT_FALSE(eval::readBopResultsCsv("/nonexistent/results.csv").ok());
  auto no_data = eval::evaluate("/nonexistent/dataset", {});
  ASSERT_FALSE(no_data.ok());
  EXPECT_NE(no_data.error().find("/nonexistent/dataset"), std::string::npos);
}

// ---- false positives, score calibration, object-free photos (issue 15) ------------------------------------

namespace {

// A 10 cm cube (no symmetry) seen by a 160 x 120 camera; poses 0.5 m in front of it.
struct FpScene {
  static eval::ScoringModel makeCube() {
    std::vector<Eigen::Vector3d> pts;
    for (int c = 0; c < 8; ++c) pts.emplace_back((c & 1) ? 0.05 : -0.05, (c & 2) ? 0.05 : -0.05, (c & 4) ? 0.05 : -0.05);
    return eval::ScoringModel("cube", pts, 0.1 * std::sqrt(3.0), {});
  }
  eval::ScoringModel cube = makeCube();
  geometry::PinholeCamera cam = geometry::PinholeCamera::fromIntrinsics(143, 143, 80, 60, 160, 120);
  std::map<int, const eval::ScoringModel*> models{{1, &cube}, {2, &cube}};
  static geometry::Pose at(double x, double y) {
    geometry::Pose p;
    p.t_m2c = {x, y, 0.5};
    return p;
  }
  eval::GtPose gt(int im, int obj, double x, double y) const {
    eval::GtPose g;
    g.im_id = im;
    g.obj_id = obj;
    g.pose = at(x, y);
    g.camera = cam;
    return g;
  }
  static eval::PoseEstimate est(int im, int obj, double score, double x, double y) {
    eval::PoseEstimate e;
    e.im_id = im;
    e.obj_id = obj;
    e.score = score;
    e.pose = at(x, y);
    return e;
  }
};

}  // namespace

TEST(FalsePositives, CountsUnmatchedWrongClassAndImagesWithoutObjects) {
  FpScene s;
  // Image 0 shows object 1 at the centre; image 1 shows nothing; image 2 shows object 1 on the left.
  const std::vector<eval::GtPose> gts = {s.gt(0, 1, 0, 0), s.gt(2, 1, -0.1, 0)};
  const std::vector<eval::PoseEstimate> ests = {
      FpScene::est(0, 1, 0.9, 0.005, 0),  // matches the GT (box IoU ~0.9): true positive
      FpScene::est(0, 1, 0.8, 0, 0),      // the same GT again, already taken: false positive (a duplicate)
      FpScene::est(0, 2, 0.7, 0, 0),      // right place, wrong class: false positive
      FpScene::est(0, 1, 0.6, 0.15, 0),   // no overlap: false positive
      FpScene::est(0, 1, 0.1, 0.2, 0),    // below conf: not counted
      FpScene::est(1, 1, 0.5, 0, 0),      // an image without objects: false positive
      FpScene::est(2, 1, 0.95, -0.1, 0),  // true positive
      FpScene::est(3, 1, 0.99, 0, 0),     // an image not scored: ignored
  };
  const auto st = eval::countFalsePositives(gts, ests, {{0, 0}, {0, 1}, {0, 2}}, s.models, /*conf=*/0.25);
  EXPECT_EQ(st.images, 3);
  EXPECT_EQ(st.detections, 6);
  EXPECT_EQ(st.false_positives, 4);
  EXPECT_EQ(st.images_with_fp, 2);
  EXPECT_DOUBLE_EQ(st.perImage(), 4.0 / 3.0);
  // The duplicate is the lower-scoring one: with the 0.9 estimate gone, the 0.8 one is the true positive.
  std::vector<eval::PoseEstimate> fewer(ests.begin() + 1, ests.end());
  EXPECT_EQ(eval::countFalsePositives(gts, fewer, {{0, 0}, {0, 1}, {0, 2}}, s.models, 0.25).false_positives, 3);
  // Above every score: nothing is counted.
  const auto none = eval::countFalsePositives(gts, ests, {{0, 0}, {0, 1}, {0, 2}}, s.models, 1.0);
  EXPECT_EQ(none.detections, 0);
  EXPECT_EQ(none.false_positives, 0);
}

TEST(FalsePositives, CalibrationKeepsTheAskedShareOfTrueDetections) {
  FpScene s;
  // 100 images, each with one object found at score (i + 1) / 100, and a stray detection at 0.3 on every 10th.
  std::vector<eval::GtPose> gts;
  std::vector<eval::PoseEstimate> ests;
  std::vector<std::pair<int, int>> images;
  for (int i = 0; i < 100; ++i) {
    gts.push_back(s.gt(i, 1, 0, 0));
    ests.push_back(FpScene::est(i, 1, (i + 1) / 100.0, 0, 0));
    if (i % 10 == 0) ests.push_back(FpScene::est(i, 1, 0.3, 0.15, 0.1));
    images.emplace_back(0, i);
  }
  const auto c99 = eval::calibrateScores(gts, gts, ests, images, s.models, 0.99);
  EXPECT_EQ(c99.true_detections, 100);
  EXPECT_DOUBLE_EQ(c99.threshold, 0.02);  // 99 of the 100 scores are >= 0.02
  EXPECT_EQ(c99.at_threshold.false_positives, 10);
  const auto c50 = eval::calibrateScores(gts, gts, ests, images, s.models, 0.5);
  EXPECT_DOUBLE_EQ(c50.threshold, 0.51);  // 50 scores are >= 0.51
  EXPECT_EQ(c50.at_threshold.false_positives, 0);
  EXPECT_EQ(c50.at_threshold.detections, 50);
  // Two estimates on one GT: the higher score is the true detection, the other a false positive.
  const std::vector<eval::PoseEstimate> dup = {FpScene::est(0, 1, 0.8, 0.004, 0), FpScene::est(0, 1, 0.9, 0, 0.004)};
  const auto cd = eval::calibrateScores({gts[0]}, {gts[0]}, dup, {{0, 0}}, s.models, 1.0);
  EXPECT_EQ(cd.true_detections, 1);
  EXPECT_DOUBLE_EQ(cd.threshold, 0.9);
  EXPECT_EQ(cd.at_threshold.false_positives, 0);  // the 0.8 one is below the threshold
  EXPECT_EQ(eval::countFalsePositives({gts[0]}, dup, {{0, 0}}, s.models, 0.5).false_positives, 1);
  // A barely visible instance (not to be kept found) does not lower the threshold, and finding it is no false positive.
  const std::vector<eval::GtPose> two = {s.gt(0, 1, 0, 0), s.gt(0, 1, 0.15, 0)};
  const std::vector<eval::PoseEstimate> found = {FpScene::est(0, 1, 0.9, 0, 0), FpScene::est(0, 1, 0.2, 0.15, 0)};
  const auto cv = eval::calibrateScores({two[0]}, two, found, {{0, 0}}, s.models, 1.0);
  EXPECT_DOUBLE_EQ(cv.threshold, 0.9);
  EXPECT_EQ(eval::countFalsePositives(two, found, {{0, 0}}, s.models, 0.1).false_positives, 0);
}

TEST(FalsePositives, NegativeFractionIsTheHandCount) {
  const auto n = eval::negativeStats("photos", {"photos/a.jpg", "photos/b.png", "photos/c.jpg", "photos/d.jpg", "photos/e.jpg"},
                                        {0.0, 0.1, 0.24, 0.25, 0.9}, 0.25);
  EXPECT_EQ(n.images, 5);
  EXPECT_EQ(n.images_with_detection, 2);
  EXPECT_DOUBLE_EQ(n.fraction(), 0.4);
  // The two that fire, highest first, by file name.
  const auto firing = n.firing();
  ASSERT_EQ(firing.size(), 2u);
  EXPECT_EQ(firing[0].first, "e.jpg");
  EXPECT_DOUBLE_EQ(firing[0].second, 0.9);
  EXPECT_EQ(firing[1].first, "d.jpg");
  EXPECT_NE(eval::formatNegatives(n).find("firing: e.jpg 0.900, d.jpg 0.250"), std::string::npos) << eval::formatNegatives(n);
  eval::EvalReport r;
  r.negatives = n;
  const json j = json::parse(eval::reportJson(r));
  EXPECT_FALSE(j.contains("objects"));
  EXPECT_DOUBLE_EQ(j["false_positives"]["negatives"]["fraction"].get<double>(), 0.4);
  EXPECT_EQ(j["false_positives"]["negatives"]["max_score_histogram"][2].get<int>(), 2);  // 0.24 and 0.25 in [0.2, 0.3)
  ASSERT_EQ(j["false_positives"]["negatives"]["firing"].size(), 2u);
  EXPECT_EQ(j["false_positives"]["negatives"]["firing"][1]["image"].get<std::string>(), "d.jpg");
  // Nothing firing: no list in the text, an empty one in the JSON.
  const auto quiet = eval::negativeStats("photos", {"a.jpg"}, {0.1}, 0.25);
  EXPECT_EQ(eval::formatNegatives(quiet).find("firing"), std::string::npos);
  r.negatives = quiet;
  EXPECT_TRUE(json::parse(eval::reportJson(r))["false_positives"]["negatives"]["firing"].empty());
  EXPECT_THROW(eval::negativeStats("photos", {"a.jpg"}, {0.1, 0.2}, 0.25), std::invalid_argument);
  // A long file name is printed whole.
  const std::string long_name(300, 'x');
  const auto wide = eval::negativeStats("photos", {"photos/" + long_name + ".jpg"}, {0.5}, 0.25);
  EXPECT_NE(eval::formatNegatives(wide).find("firing: " + long_name + ".jpg 0.500\n"), std::string::npos) << eval::formatNegatives(wide);
}

TEST(FalsePositives, EvaluateCountsThemOnASplit) {
  // Exact poses: no false positive; every estimate also copied 20 cm to the side: one false positive each.
  const auto exact = eval::readBopResultsCsv(writeResults("fp_exact", [](Eigen::Matrix3d&, Eigen::Vector3d&, int) {}).string()).take();
  auto moved = eval::readBopResultsCsv(writeResults("fp_moved", [](Eigen::Matrix3d&, Eigen::Vector3d& t, int) { t.x() += 200; }).string()).take();
  for (auto& e : moved) e.score = 0.5;  // below the exact ones: they take the GT first
  std::vector<eval::PoseEstimate> both = exact;
  both.insert(both.end(), moved.begin(), moved.end());
  eval::EvalOptions eo;
  eo.fp_conf = 0.25;
  const auto r0 = eval::evaluate(data().dir.string(), exact, eo).take();
  ASSERT_TRUE(r0.false_positives.has_value());
  EXPECT_EQ(r0.false_positives->images, 8);
  EXPECT_EQ(r0.false_positives->false_positives, 0);
  const auto r1 = eval::evaluate(data().dir.string(), both, eo).take();
  EXPECT_EQ(r1.false_positives->detections, 32);
  EXPECT_EQ(r1.false_positives->false_positives, 16);
  EXPECT_DOUBLE_EQ(r1.mean.add_s_01d, r0.mean.add_s_01d);  // pose figures take the best estimate per GT either way
  // Without fp_conf nothing is counted and the JSON is as before.
  EXPECT_FALSE(eval::evaluate(data().dir.string(), exact).take().false_positives.has_value());
}

TEST(FalsePositives, EvaluateCalibratesOnInstancesVisibleEnough) {
  // Exact estimates scored by their instance's visib_fract: the 99% score is the lowest visib_fract among the
  // instances the calibration keeps found (fewer than 100 here), i.e. among those at least calib_visib visible.
  const fs::path dir = tempDir("occluded");
  const std::string cmd = std::string(YK6D_BINARY) + " generate --out " + dir.string() +
                          " --count 8 --seed 3 width=160 height=120 fx=143 fy=143 cx=80 cy=60 targets_per_image=3"
                          " distractors_per_image=3 d_min=0.5 d_max=0.6 renderers=1 > /dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  const json gt = json::parse(readFile(dir / "train_synt" / "000000" / "scene_gt.json"));
  const json info = json::parse(readFile(dir / "train_synt" / "000000" / "scene_gt_info.json"));
  std::vector<eval::PoseEstimate> estimates;
  std::vector<double> visib;
  for (const auto& [im, list] : gt.items())
    for (size_t k = 0; k < list.size(); ++k) {
      eval::PoseEstimate e;
      e.im_id = std::stoi(im);
      e.obj_id = list[k]["obj_id"];
      for (int i = 0; i < 9; ++i) e.pose.R_m2c(i / 3, i % 3) = list[k]["cam_R_m2c"][i];
      for (int i = 0; i < 3; ++i) e.pose.t_m2c[i] = list[k]["cam_t_m2c"][i].get<double>() * 1e-3;
      e.score = info[im][k]["visib_fract"];
      visib.push_back(e.score);
      estimates.push_back(e);
    }
  auto lowestFrom = [&](double v_min) {
    double lo = 2;
    for (double v : visib)
      if (v >= v_min) lo = std::min(lo, v);
    return lo;
  };
  ASSERT_LT(lowestFrom(0.0), 0.5) << "no instance under half visible: the test would not tell the settings apart";
  eval::EvalOptions eo;
  eo.fp_conf = 0.25;
  for (double cv : {0.0, 0.5}) {
    eo.calib_visib = cv;
    const auto r = eval::evaluate(dir.string(), estimates, eo).take();
    ASSERT_TRUE(r.calibration.has_value());
    EXPECT_NEAR(r.calibration->threshold, lowestFrom(cv), 1e-9) << "calib_visib " << cv;
  }
  fs::remove_all(dir);
}
