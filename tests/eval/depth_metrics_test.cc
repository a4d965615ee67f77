#include "tests/test_util/scratch_dir.h"
#include "common/eval/depth_metrics.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>

#include "common/io/image_codec.h"

namespace hislam {
namespace {

std::filesystem::path FreshDir(const std::string& name) {
  const std::filesystem::path dir =
      hislam::testing::ScratchDir("hislam_eval_depth_test") / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

Gray16Image Constant(int width, int height, uint16_t value) {
  Gray16Image image;
  image.width = width;
  image.height = height;
  image.pixels.assign(static_cast<size_t>(width) * height, value);
  return image;
}

TEST(DepthMetricsTest, RecoversAKnownOffsetAcrossUnits) {
  // Ground truth at 5000 units/m (TUM), estimate at 1000 units/m (mm) and 1 cm deeper: depth k mm is stored
  // as 5k and k + 10. Some pixels are invalid on either side and must be skipped.
  const std::filesystem::path est_dir = FreshDir("offset_est"), gt_dir = FreshDir("offset_gt");
  std::mt19937 rng(1);
  std::uniform_int_distribution<int> depth_mm(300, 9000);
  int64_t expected_valid = 0;
  for (int f = 0; f < 3; ++f) {
    Gray16Image gt = Constant(40, 30, 0), est = Constant(40, 30, 0);
    for (size_t i = 0; i < gt.pixels.size(); ++i) {
      const int k = depth_mm(rng);
      gt.pixels[i] = (i % 7 == 0) ? 0 : static_cast<uint16_t>(5 * k);
      est.pixels[i] = (i % 11 == 0) ? 0 : static_cast<uint16_t>(k + 10);
      if (i % 7 != 0 && i % 11 != 0) ++expected_valid;
    }
    const std::string name = "frame" + std::to_string(f) + ".png";
    ASSERT_TRUE(WriteGray16Png((gt_dir / name).string(), gt).ok());
    ASSERT_TRUE(WriteGray16Png((est_dir / name).string(), est).ok());
  }
  // Files without a counterpart are ignored (and counted).
  ASSERT_TRUE(WriteGray16Png((gt_dir / "extra.png").string(), Constant(40, 30, 100)).ok());
  std::ofstream(est_dir / "notes.txt") << "not a depth map\n";

  DepthL1Options options;
  options.estimate_units_per_meter = 1000.0;
  options.ground_truth_units_per_meter = 5000.0;
  const absl::StatusOr<DepthL1Result> r =
      EvaluateDepthDirectories(est_dir.string(), gt_dir.string(), options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->matched_files(), 3);
  EXPECT_EQ(r->unmatched_ground_truth_files, 1);
  EXPECT_EQ(r->unmatched_estimate_files, 0);
  EXPECT_EQ(r->valid_pixels, expected_valid);
  EXPECT_NEAR(r->pixel_mean_l1_cm, 1.0, 1e-9);
  EXPECT_NEAR(r->frame_mean_l1_cm, 1.0, 1e-9);
  for (const DepthFileL1& f : r->files) EXPECT_NEAR(f.l1_cm, 1.0, 1e-9) << f.name;
  EXPECT_EQ(r->files[0].name, "frame0.png");
}

TEST(DepthMetricsTest, SeparatesPixelWeightedAndPerFrameMeans) {
  // Frame a: 100 valid pixels 1 cm off; frame b: 300 valid pixels 3 cm off (1000 units/m).
  // Pixel-weighted (100 * 1 + 300 * 3) / 400 = 2.5 cm; per-frame (1 + 3) / 2 = 2 cm.
  const std::filesystem::path est_dir = FreshDir("means_est"), gt_dir = FreshDir("means_gt");
  ASSERT_TRUE(WriteGray16Png((gt_dir / "a.png").string(), Constant(10, 10, 2000)).ok());
  ASSERT_TRUE(WriteGray16Png((est_dir / "a.png").string(), Constant(10, 10, 2010)).ok());
  ASSERT_TRUE(WriteGray16Png((gt_dir / "b.png").string(), Constant(20, 15, 1500)).ok());
  ASSERT_TRUE(WriteGray16Png((est_dir / "b.png").string(), Constant(20, 15, 1470)).ok());
  DepthL1Options options;
  options.estimate_units_per_meter = options.ground_truth_units_per_meter = 1000.0;
  const absl::StatusOr<DepthL1Result> r =
      EvaluateDepthDirectories(est_dir.string(), gt_dir.string(), options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->valid_pixels, 400);
  EXPECT_NEAR(r->pixel_mean_l1_cm, 2.5, 1e-9);
  EXPECT_NEAR(r->frame_mean_l1_cm, 2.0, 1e-9);
}

TEST(DepthMetricsTest, CountsEstimateHolesOnlyWhenAsked) {
  Gray16Image gt = Constant(2, 1, 6553), est = Constant(2, 1, 6553);
  est.pixels[1] = 0;  // a hole in the estimate where the ground truth is 6553 / 6553.5 m
  DepthL1Options options;
  absl::StatusOr<DepthFileL1> r = ComputeDepthL1(est, gt, options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->valid_pixels, 1);
  EXPECT_EQ(r->l1_cm, 0.0);
  options.require_valid_estimate = false;
  r = ComputeDepthL1(est, gt, options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->valid_pixels, 2);
  EXPECT_NEAR(r->l1_cm, 0.5 * 100.0 * 6553.0 / 6553.5, 1e-9);
}

TEST(DepthMetricsTest, RejectsMismatchedOrMissingInput) {
  const std::filesystem::path est_dir = FreshDir("bad_est"), gt_dir = FreshDir("bad_gt");
  // No common names.
  ASSERT_TRUE(WriteGray16Png((gt_dir / "a.png").string(), Constant(4, 4, 1000)).ok());
  ASSERT_TRUE(WriteGray16Png((est_dir / "b.png").string(), Constant(4, 4, 1000)).ok());
  absl::StatusOr<DepthL1Result> r = EvaluateDepthDirectories(est_dir.string(), gt_dir.string());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(std::string(r.status().message()).find("no PNG file names match"), std::string::npos);
  // Different sizes.
  ASSERT_TRUE(WriteGray16Png((est_dir / "a.png").string(), Constant(5, 4, 1000)).ok());
  r = EvaluateDepthDirectories(est_dir.string(), gt_dir.string());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(std::string(r.status().message()).find("5x4"), std::string::npos);
  // Corrupt PNG: the error names the file.
  std::ofstream(est_dir / "a.png", std::ios::binary | std::ios::trunc) << "garbage";
  r = EvaluateDepthDirectories(est_dir.string(), gt_dir.string());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(std::string(r.status().message()).find("a.png"), std::string::npos);
  // No valid pixel at all.
  ASSERT_TRUE(WriteGray16Png((est_dir / "a.png").string(), Constant(4, 4, 0)).ok());
  EXPECT_FALSE(EvaluateDepthDirectories(est_dir.string(), gt_dir.string()).ok());
  // Missing directory, bad scale.
  EXPECT_FALSE(EvaluateDepthDirectories((est_dir / "nope").string(), gt_dir.string()).ok());
  DepthL1Options bad;
  bad.estimate_units_per_meter = 0.0;
  EXPECT_FALSE(EvaluateDepthDirectories(est_dir.string(), gt_dir.string(), bad).ok());
}

TEST(DepthMetricsTest, MeasuresAnOffsetOnRealIclNuimDepth) {
  // Five real rendered depth maps (1000 units/m); the estimate is each made 12 mm deeper where valid.
  const std::filesystem::path source =
      std::filesystem::path(HISLAM_SHARED_DATA_DIR) / "icl_aug_livingroom1_clean_211" / "depth";
  if (!std::filesystem::exists(source)) GTEST_SKIP() << "shared test data not found at " << source;
  const std::filesystem::path est_dir = FreshDir("icl_est"), gt_dir = FreshDir("icl_gt");
  for (const char* name : {"00000.png", "00050.png", "00100.png", "00150.png", "00210.png"}) {
    const absl::StatusOr<Gray16Image> gt = ReadGray16Png((source / name).string());
    ASSERT_TRUE(gt.ok()) << gt.status();
    Gray16Image est = *gt;
    for (uint16_t& v : est.pixels) {
      if (v > 0) v = static_cast<uint16_t>(v + 12);
    }
    ASSERT_TRUE(WriteGray16Png((gt_dir / name).string(), *gt).ok());
    ASSERT_TRUE(WriteGray16Png((est_dir / name).string(), est).ok());
  }
  DepthL1Options options;
  options.estimate_units_per_meter = options.ground_truth_units_per_meter = 1000.0;
  const absl::StatusOr<DepthL1Result> r =
      EvaluateDepthDirectories(est_dir.string(), gt_dir.string(), options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->matched_files(), 5);
  EXPECT_GT(r->valid_pixels, 5 * 640 * 480 * 9 / 10);
  EXPECT_NEAR(r->pixel_mean_l1_cm, 1.2, 1e-9);
  EXPECT_NEAR(r->frame_mean_l1_cm, 1.2, 1e-9);
}

}  // namespace
}  // namespace hislam
