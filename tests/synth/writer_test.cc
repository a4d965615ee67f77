#include "tests/test_util/scratch_dir.h"
#include "common/synth/writer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/io/image_codec.h"
#include "common/io/ply_io.h"
#include "common/io/trajectory_io.h"
#include "synth_test_helpers.h"

namespace hislam {
namespace {

std::string TempDir(const std::string& name) {
  const std::string dir = (hislam::testing::ScratchDir("hislam_synth_writer") / name).string();
  std::filesystem::remove_all(dir);
  return dir;
}

std::string ReadText(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  std::stringstream buffer;
  buffer << file.rdbuf();
  return buffer.str();
}

TEST(WriterTest, WritesTheReplicaLayoutThatParsesBack) {
  const SynthOptions options = SmallSynthOptions(3, 6);
  const std::string dir = TempDir("layout");
  SynthSummary summary;
  ASSERT_TRUE(GenerateSequence(options, dir, &summary).ok());
  EXPECT_EQ(summary.num_frames, 6);
  EXPECT_EQ(summary.width, 160);
  EXPECT_GT(summary.total_seconds, 0.0);
  EXPECT_GT(summary.frames_per_second, 0.0);
  EXPECT_GE(summary.num_objects, 6);
  EXPECT_EQ(summary.out_dir, dir);

  auto sequence = SyntheticSequence::Create(options);
  ASSERT_TRUE(sequence.ok());
  for (int i = 0; i < 6; ++i) {
    const auto frame = (*sequence)->RenderFrame(i);
    ASSERT_TRUE(frame.ok());
    const auto rgb = ReadRgb(ReplicaRgbPath(dir, i));
    ASSERT_TRUE(rgb.ok()) << rgb.status();
    ASSERT_EQ(rgb->width, 160);
    ASSERT_EQ(rgb->height, 120);
    double error = 0.0;
    for (size_t k = 0; k < rgb->pixels.size(); ++k) error += std::abs(rgb->pixels[k] - frame->rgb.pixels[k]);
    EXPECT_LT(error / rgb->pixels.size(), 4.0) << "JPEG quality 95 stays close to the rendering";
    const auto depth = ReadDepthPng(ReplicaDepthPath(dir, i), kReplicaDepthUnitsPerMeter);
    ASSERT_TRUE(depth.ok()) << depth.status();
    for (size_t k = 0; k < depth->meters.size(); ++k) {
      ASSERT_NEAR(depth->meters[k], frame->depth.meters[k], 0.51 / kReplicaDepthUnitsPerMeter);
    }
  }
  EXPECT_EQ(ReplicaRgbPath("d", 12), "d/results/frame000012.jpg");
  EXPECT_EQ(ReplicaDepthPath("d", 12), "d/results/depth000012.png");

  // traj.txt: 16 numbers per line, camera-to-world row-major.
  std::istringstream traj(ReadText(dir + "/traj.txt"));
  std::string line;
  int lines = 0;
  while (std::getline(traj, line)) {
    std::istringstream numbers(line);
    Eigen::Matrix4d m;
    for (int k = 0; k < 16; ++k) ASSERT_TRUE(numbers >> m(k / 4, k % 4)) << line;
    double extra;
    EXPECT_FALSE(numbers >> extra);
    EXPECT_LT((m - (*sequence)->trajectory()[lines].world_from_camera.Matrix()).cwiseAbs().maxCoeff(), 1e-9);
    ++lines;
  }
  EXPECT_EQ(lines, 6);

  const auto gt = ReadTumTrajectory(dir + "/groundtruth.txt");
  ASSERT_TRUE(gt.ok()) << gt.status();
  ASSERT_EQ(gt->size(), 6u);
  for (int i = 0; i < 6; ++i) {
    const Se3d& expected = (*sequence)->trajectory()[i].world_from_camera;
    EXPECT_EQ((*gt)[i].timestamp_ns, (*sequence)->trajectory()[i].timestamp_ns);
    EXPECT_LT(((*gt)[i].world_from_camera.translation() - expected.translation()).norm(), 1e-6);
    EXPECT_LT((expected.rotation().Inverse() * (*gt)[i].world_from_camera.rotation()).Log().norm(), 1e-6);
  }

  std::istringstream calib(ReadText(dir + "/calib.txt"));
  double fx, fy, cx, cy;
  ASSERT_TRUE(calib >> fx >> fy >> cx >> cy);
  EXPECT_NEAR(fx, (*sequence)->calibration().intrinsics.fx, 1e-6);
  EXPECT_NEAR(cy, 59.5, 1e-9);

  const auto mesh = ReadPly(dir + "/mesh.ply");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  const TriangleMesh expected_mesh = (*sequence)->GroundTruthMesh();
  EXPECT_EQ(mesh->faces.size(), expected_mesh.faces.size());
  EXPECT_EQ(mesh->vertices.size(), expected_mesh.vertices.size());
  EXPECT_TRUE(mesh->HasColors());

  // scene.yaml reproduces the sequence.
  SynthOptions reloaded;
  ASSERT_TRUE(LoadSynthOptionsYaml(dir + "/scene.yaml", &reloaded).ok());
  EXPECT_EQ(SynthOptionsToYaml(reloaded), SynthOptionsToYaml(options));
}

TEST(WriterTest, OutputIsByteIdenticalPerSeed) {
  const SynthOptions options = SmallSynthOptions(5, 3);
  const std::string a = TempDir("same_a"), b = TempDir("same_b"), c = TempDir("other");
  ASSERT_TRUE(GenerateSequence(options, a, nullptr).ok());
  ASSERT_TRUE(GenerateSequence(options, b, nullptr).ok());
  SynthOptions other = options;
  other.seed = 6;
  ASSERT_TRUE(GenerateSequence(other, c, nullptr).ok());
  for (const std::string& name :
       {std::string("results/frame000002.jpg"), std::string("results/depth000002.png"),
        std::string("traj.txt"), std::string("groundtruth.txt"), std::string("mesh.ply"),
        std::string("scene.yaml")}) {
    const std::string bytes = ReadText(a + "/" + name);
    EXPECT_FALSE(bytes.empty()) << name;
    EXPECT_EQ(bytes, ReadText(b + "/" + name)) << name;
    EXPECT_NE(bytes, ReadText(c + "/" + name)) << name;
  }
}

TEST(WriterTest, SpeedDeterminesTheFrameCount) {
  SynthOptions options = SmallSynthOptions(2, 0);
  options.path.speed_mps = 2.0;  // fast: few frames
  auto sequence = SyntheticSequence::Create(options);
  ASSERT_TRUE(sequence.ok()) << sequence.status();
  const int n = (*sequence)->num_frames();
  EXPECT_EQ(n, static_cast<int>(std::lround((*sequence)->path().length_m() / (2.0 / 30.0))));
  EXPECT_NEAR((*sequence)->speed_mps(), 2.0, 0.02 * 2.0);
  EXPECT_EQ((*sequence)->options().num_frames, n);
  EXPECT_EQ((*sequence)->options().path.speed_mps, 0.0);  // effective options: resolved frame count
}

TEST(WriterTest, ReportsUnwritableDirectory) {
  const std::string dir = TempDir("blocked");
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/results") << "a file where the results folder should go";
  const absl::Status status = GenerateSequence(SmallSynthOptions(1, 2), dir, nullptr);
  EXPECT_FALSE(status.ok());
  EXPECT_NE(std::string(status.message()).find(dir), std::string::npos) << status;
  EXPECT_FALSE(GenerateSequence(SmallSynthOptions(1, 1), TempDir("bad"), nullptr).ok())
      << "1 frame is invalid";
  // A directory holding a longer sequence is refused; the same length is overwritten.
  const std::string longer = TempDir("longer");
  ASSERT_TRUE(GenerateSequence(SmallSynthOptions(1, 4), longer, nullptr).ok());
  EXPECT_TRUE(GenerateSequence(SmallSynthOptions(1, 4), longer, nullptr).ok());
  EXPECT_EQ(GenerateSequence(SmallSynthOptions(1, 3), longer, nullptr).code(),
            absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace hislam
