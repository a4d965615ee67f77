// Runs the hislam_eval executable (path from the HISLAM_EVAL_EXECUTABLE compile definition) like a user
// would.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "tests/test_util/scratch_dir.h"
#include "common/eval/trajectory_metrics.h"
#include "common/io/image_codec.h"
#include "common/io/ply_io.h"
#include "common/io/trajectory_io.h"

namespace hislam {
namespace {

std::filesystem::path TestDir() {
  const std::filesystem::path dir = hislam::testing::ScratchDir("hislam_eval_cli_test");
  std::filesystem::create_directories(dir);
  return dir;
}

struct RunResult {
  int exit_code = -1;
  std::string out, err;
};

std::string Slurp(const std::filesystem::path& path) {
  std::ifstream file(path);
  std::stringstream buffer;
  buffer << file.rdbuf();
  return buffer.str();
}

RunResult RunEval(const std::string& arguments) {
  const std::filesystem::path out = TestDir() / "stdout.txt", err = TestDir() / "stderr.txt";
  const std::string command = std::string("'") + HISLAM_EVAL_EXECUTABLE + "' " + arguments + " >'" +
                              out.string() + "' 2>'" + err.string() + "'";
  const int status = std::system(command.c_str());
  RunResult result;
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  result.out = Slurp(out);
  result.err = Slurp(err);
  return result;
}

// `key value` lines -> map (the mesh line holds several pairs).
std::map<std::string, double> ParseKeyValues(const std::string& text) {
  std::map<std::string, double> values;
  std::istringstream stream(text);
  std::string key, value;
  while (stream >> key >> value) values[key] = std::strtod(value.c_str(), nullptr);
  return values;
}

Trajectory Helix(int n, double scale, const Eigen::Vector3d& offset, double wobble) {
  Trajectory trajectory;
  for (int i = 0; i < n; ++i) {
    const double t = 0.1 * i;
    const Eigen::Vector3d p(std::cos(t), std::sin(t), 0.2 * t + wobble * std::sin(7.0 * t));
    trajectory.push_back({1341847980000000000 + i * 100000000LL,
                          Se3d(So3d::Exp(Eigen::Vector3d(0, 0, t)), scale * p + offset)});
  }
  return trajectory;
}

TEST(EvalCliTest, PrintsAteMatchingTheLibrary) {
  const std::string gt = (TestDir() / "gt.txt").string(), est = (TestDir() / "est.txt").string();
  const Trajectory reference = Helix(60, 1.0, Eigen::Vector3d::Zero(), 0.0);
  const Trajectory estimate = Helix(60, 0.3, Eigen::Vector3d(1, 2, 3), 0.02);
  ASSERT_TRUE(WriteTumTrajectory(gt, reference).ok());
  ASSERT_TRUE(WriteTumTrajectory(est, estimate).ok());
  const std::string json = (TestDir() / "ate.json").string();
  const RunResult run = RunEval("ate --gt '" + gt + "' --est '" + est + "' --json '" + json + "'");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  const std::map<std::string, double> values = ParseKeyValues(run.out);
  ASSERT_EQ(values.count("ate_rmse_m"), 1u) << run.out;
  const absl::StatusOr<TrajectoryEvaluation> expected = EvaluateTumFiles(gt, est);
  ASSERT_TRUE(expected.ok()) << expected.status();
  EXPECT_GT(expected->ate_m.rmse, 1e-3);
  EXPECT_DOUBLE_EQ(values.at("ate_rmse_m"), expected->ate_m.rmse);
  EXPECT_DOUBLE_EQ(values.at("ate_median_m"), expected->ate_m.median);
  EXPECT_DOUBLE_EQ(values.at("scale"), expected->scale());
  EXPECT_DOUBLE_EQ(values.at("rpe_trans_rmse_m"), expected->rpe_translation_m.rmse);
  EXPECT_EQ(values.at("matched"), 60);
  for (const char* key : {"ate_mean_m", "ate_std_m", "ate_min_m", "ate_max_m"}) {
    EXPECT_EQ(values.count(key), 1u) << key;
  }
  const std::string json_text = Slurp(json);
  EXPECT_NE(json_text.find("\"matched\": 60"), std::string::npos) << json_text;
  EXPECT_NE(json_text.find("\"alignment\": \"sim3\""), std::string::npos);

  // --align none leaves the 0.3 scale in: a much larger error.
  const RunResult unaligned = RunEval("ate --gt '" + gt + "' --est '" + est + "' --align none");
  ASSERT_EQ(unaligned.exit_code, 0) << unaligned.err;
  EXPECT_GT(ParseKeyValues(unaligned.out).at("ate_rmse_m"), 1.0);
  EXPECT_EQ(ParseKeyValues(unaligned.out).at("scale"), 1.0);
}

TEST(EvalCliTest, FailsWithClearMessagesOnBadInput) {
  const std::string gt = (TestDir() / "gt_ok.txt").string();
  ASSERT_TRUE(WriteTumTrajectory(gt, Helix(10, 1.0, Eigen::Vector3d::Zero(), 0.0)).ok());
  RunResult run = RunEval("ate --gt '" + gt + "' --est /nonexistent/est.txt");
  EXPECT_NE(run.exit_code, 0);
  EXPECT_NE(run.err.find("/nonexistent/est.txt"), std::string::npos) << run.err;

  const std::string malformed = (TestDir() / "malformed.txt").string();
  std::ofstream(malformed) << "# header\n1.0 0 0 0 0 0 0 1\n2.0 0 0 zero 0 0 0 1\n";
  run = RunEval("ate --gt '" + gt + "' --est '" + malformed + "'");
  EXPECT_NE(run.exit_code, 0);
  EXPECT_NE(run.err.find("malformed.txt:3"), std::string::npos) << run.err;

  run = RunEval("ate --gt '" + gt + "' --est '" + gt + "' --align affine");
  EXPECT_NE(run.exit_code, 0);
  EXPECT_NE(run.err.find("affine"), std::string::npos) << run.err;

  run = RunEval("ate --gt '" + gt + "' --est '" + gt + "' --max-dt -1");
  EXPECT_NE(run.exit_code, 0);

  run = RunEval("");  // no subcommand
  EXPECT_NE(run.exit_code, 0);
}

TEST(EvalCliTest, RunsMeshAndDepthSubcommands) {
  TriangleMesh square;
  square.vertices = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  square.faces = {{0, 1, 2}, {0, 2, 3}};
  TriangleMesh lifted = square;
  for (auto& v : lifted.vertices) v.z() = 0.02f;
  const std::string est = (TestDir() / "est.ply").string(), gt = (TestDir() / "gt.ply").string();
  ASSERT_TRUE(WritePly(est, lifted).ok());
  ASSERT_TRUE(WritePly(gt, square).ok());
  RunResult run = RunEval("mesh --est '" + est + "' --gt '" + gt + "' --samples 20000 --seed 3");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  std::map<std::string, double> values = ParseKeyValues(run.out);
  ASSERT_EQ(values.count("acc_cm"), 1u) << run.out;
  EXPECT_GE(values.at("acc_cm"), 2.0 - 1e-3);
  EXPECT_LT(values.at("acc_cm"), 2.2);
  EXPECT_NEAR(values.at("fscore"), 100.0, 1e-9);
  // A transform that lowers the estimate by 2 cm removes the gap.
  const std::string transform = (TestDir() / "t.txt").string();
  std::ofstream(transform) << "1 0 0 0\n0 1 0 0\n0 0 1 -0.02\n0 0 0 1\n";
  run = RunEval("mesh --est '" + est + "' --gt '" + gt + "' --samples 20000 --transform '" + transform + "'");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_LT(ParseKeyValues(run.out).at("acc_cm"), 0.8);
  run = RunEval("mesh --est /nonexistent.ply --gt '" + gt + "'");
  EXPECT_NE(run.exit_code, 0);
  EXPECT_NE(run.err.find("/nonexistent.ply"), std::string::npos) << run.err;
  // Completion on the observed ground truth needs a dataset with depth and poses; a missing one is named.
  run = RunEval("mesh --est '" + est + "' --gt '" + gt +
                "' --samples 2000 --observed-from /nonexistent_dataset");
  EXPECT_NE(run.exit_code, 0);
  EXPECT_NE(run.err.find("/nonexistent_dataset"), std::string::npos) << run.err;

  const std::filesystem::path est_dir = TestDir() / "depth_est", gt_dir = TestDir() / "depth_gt";
  std::filesystem::create_directories(est_dir);
  std::filesystem::create_directories(gt_dir);
  Gray16Image depth;
  depth.width = 8;
  depth.height = 6;
  depth.pixels.assign(48, 13107);  // 2 m at 6553.5 units/m
  ASSERT_TRUE(WriteGray16Png((gt_dir / "0.png").string(), depth).ok());
  depth.pixels.assign(48, 13107 + 131);  // 131 / 6553.5 m = 1.99893 cm deeper
  ASSERT_TRUE(WriteGray16Png((est_dir / "0.png").string(), depth).ok());
  run = RunEval("depth --est '" + est_dir.string() + "' --gt '" + gt_dir.string() + "'");
  ASSERT_EQ(run.exit_code, 0) << run.err;
  values = ParseKeyValues(run.out);
  EXPECT_NEAR(values.at("depth_l1_cm"), 100.0 * 131 / 6553.5, 1e-6);
  EXPECT_EQ(values.at("matched"), 1);
  run = RunEval("depth --est '" + est_dir.string() + "' --gt '" + gt_dir.string() + "' --est-scale 0");
  EXPECT_NE(run.exit_code, 0);
}

}  // namespace
}  // namespace hislam
