#include "common/priors/monocular_priors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "common/io/image_codec.h"
#include "tests/test_util/scratch_dir.h"

namespace hislam {
namespace {

// A 6x4 prior: inverse depth 1 / (1 + x + y) with a hole at (0, 0), normals facing the camera with one
// tilted pixel.
MonocularPriors MakePriors() {
  MonocularPriors priors;
  priors.width = 6;
  priors.height = 4;
  priors.inverse_depth.resize(priors.PixelCount());
  priors.normals.assign(3 * priors.PixelCount(), 0.0f);
  for (int y = 0; y < priors.height; ++y) {
    for (int x = 0; x < priors.width; ++x) {
      const size_t p = static_cast<size_t>(y) * priors.width + x;
      priors.inverse_depth[p] = (x == 0 && y == 0) ? 0.0f : 1.0f / (1.0f + x + y);
      priors.normals[3 * p + 2] = -1.0f;
    }
  }
  priors.normals[3 * 7 + 0] = std::sqrt(0.5f);
  priors.normals[3 * 7 + 2] = -std::sqrt(0.5f);
  return priors;
}

TEST(MonocularPriorsTest, FolderRoundTripKeepsDepthHolesAndNormals) {
  const std::string dir = testing::ScratchDir("priors").string();
  const MonocularPriors priors = MakePriors();
  PriorFolderOptions options;
  ASSERT_TRUE(WritePriorFolderFrame(dir, "frame000003", priors, options).ok());
  absl::StatusOr<MonocularPriors> read = ReadPriorFolderFrame(dir, "frame000003", 3, options);
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->width, 6);
  ASSERT_EQ(read->height, 4);
  EXPECT_EQ(read->inverse_depth[0], 0.0f);  // the hole stays a hole
  for (size_t p = 1; p < priors.PixelCount(); ++p) {
    // 16-bit depth at 1000 units: 0.5 mm steps on depths of 1-9.
    EXPECT_NEAR(1.0 / read->inverse_depth[p], 1.0 / priors.inverse_depth[p], 6e-4) << p;
  }
  for (size_t i = 0; i < priors.normals.size(); ++i)
    EXPECT_NEAR(read->normals[i], priors.normals[i], 0.01) << i;
}

TEST(MonocularPriorsTest, FrameWithoutFilesHasNoPriorsAndIndexNamesAreAFallback) {
  const std::string dir = testing::ScratchDir("priors").string();
  const MonocularPriors priors = MakePriors();
  ASSERT_TRUE(WritePriorFolderFrame(dir, "000012", priors, PriorFolderOptions()).ok());
  absl::StatusOr<MonocularPriors> none = ReadPriorFolderFrame(dir, "frame000011", 11, PriorFolderOptions());
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->has_depth());
  EXPECT_FALSE(none->has_normals());
  absl::StatusOr<MonocularPriors> by_index = ReadPriorFolderFrame(dir, "rgb_0012", 12, PriorFolderOptions());
  ASSERT_TRUE(by_index.ok());
  EXPECT_TRUE(by_index->has_depth());
  EXPECT_EQ(ReadPriorFolderFrame(dir + "/missing", "x", 0, PriorFolderOptions()).status().code(),
            absl::StatusCode::kNotFound);
}

TEST(MonocularPriorsTest, ReadsNumpyInverseDepthAndRejectsCorruptFiles) {
  const std::filesystem::path dir = testing::ScratchDir("priors");
  std::filesystem::create_directories(dir / "depth");
  NpyArray array{{2, 3}, {0.5f, 0.25f, NAN, -1.0f, 2.0f, 1.0f}};
  ASSERT_TRUE(WriteNpy((dir / "depth" / "a.npy").string(), array).ok());
  absl::StatusOr<NpyArray> back = ReadNpy((dir / "depth" / "a.npy").string());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->shape, (std::vector<int64_t>{2, 3}));
  PriorFolderOptions options;
  options.inverse_depth = true;
  absl::StatusOr<MonocularPriors> read = ReadPriorFolderFrame(dir.string(), "a", 0, options);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->inverse_depth, (std::vector<float>{0.5f, 0.25f, 0.0f, 0.0f, 2.0f, 1.0f}));
  // As depth, the values invert.
  read = ReadPriorFolderFrame(dir.string(), "a", 0, PriorFolderOptions());
  ASSERT_TRUE(read.ok());
  EXPECT_FLOAT_EQ(read->inverse_depth[0], 2.0f);

  std::ofstream((dir / "depth" / "b.npy").string(), std::ios::binary) << "\x93NUMPY\x01\x00garbage";
  EXPECT_EQ(ReadPriorFolderFrame(dir.string(), "b", 0, options).status().code(), absl::StatusCode::kDataLoss);
  std::ofstream((dir / "depth" / "c.png").string(), std::ios::binary) << "not a png";
  EXPECT_FALSE(ReadPriorFolderFrame(dir.string(), "c", 0, options).ok());
}

TEST(MonocularPriorsTest, ValidateRejectsWrongSizesNegativeDepthAndNonUnitNormals) {
  MonocularPriors priors = MakePriors();
  EXPECT_TRUE(priors.Validate().ok());
  MonocularPriors wrong = priors;
  wrong.inverse_depth.pop_back();
  EXPECT_FALSE(wrong.Validate().ok());
  wrong = priors;
  wrong.inverse_depth[3] = -0.1f;
  EXPECT_FALSE(wrong.Validate().ok());
  wrong = priors;
  wrong.normals[2] = -0.5f;
  EXPECT_FALSE(wrong.Validate().ok());
}

TEST(MonocularPriorsTest, ApplyResizeFollowsTheImageGeometry) {
  MonocularPriors priors;
  priors.width = 64;
  priors.height = 48;
  priors.inverse_depth.resize(priors.PixelCount());
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) priors.inverse_depth[y * 64 + x] = static_cast<float>(x + 1);
  ResizeOptions options;
  options.target_area = 32 * 24;
  absl::StatusOr<ResizeGeometry> geometry = ComputeResizeGeometry(64, 48, options);
  ASSERT_TRUE(geometry.ok());
  absl::StatusOr<MonocularPriors> resized = ApplyResize(priors, *geometry);
  ASSERT_TRUE(resized.ok()) << resized.status();
  EXPECT_EQ(resized->width, geometry->output_width);
  EXPECT_EQ(resized->height, geometry->output_height);
  // Output column u covers input columns 2u and 2u + 1: nearest picks floor((u + 0.5) * 2) = 2u + 1.
  EXPECT_FLOAT_EQ(resized->inverse_depth[5], 12.0f);
  // Priors of another size are first brought to the geometry's input size.
  absl::StatusOr<MonocularPriors> small = ResizePriors(priors, 32, 24);
  ASSERT_TRUE(small.ok());
  absl::StatusOr<MonocularPriors> from_small = ApplyResize(*small, *geometry);
  ASSERT_TRUE(from_small.ok());
  EXPECT_EQ(from_small->width, geometry->output_width);
}

}  // namespace
}  // namespace hislam
