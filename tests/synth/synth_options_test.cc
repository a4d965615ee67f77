#include "common/synth/synth_options.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "absl/strings/match.h"

namespace hislam {
namespace {

TEST(SynthOptionsTest, DefaultsAreValidAndMatchTheIssue) {
  const SynthOptions options;
  EXPECT_TRUE(options.Validate().ok()) << options.Validate();
  EXPECT_EQ(options.num_frames, 300);
  EXPECT_EQ(options.camera.width, 640);
  EXPECT_EQ(options.camera.height, 480);
  EXPECT_EQ(options.jpeg_quality, 95);
  EXPECT_EQ(options.path.num_loops, 1);
  EXPECT_EQ(options.path.fps, 30.0);
  EXPECT_GE(options.scene.num_objects, 6);
  EXPECT_GE(options.scene.path_clearance_m, 0.4);
  const CameraCalibration calibration = options.camera.Calibration();
  EXPECT_NEAR(calibration.intrinsics.fx, 320.0 / std::tan(35.0 * M_PI / 180.0), 1e-9);
  EXPECT_EQ(calibration.intrinsics.cx, 319.5);
  EXPECT_EQ(calibration.intrinsics.cy, 239.5);
  EXPECT_TRUE(calibration.Validate().ok());
}

TEST(SynthOptionsTest, YamlRoundTripsEveryField) {
  SynthOptions options;
  options.seed = 123456789012345ull;
  options.num_frames = 77;
  options.camera.fx = 400.25;
  options.scene.room_size_min = Eigen::Vector3d(4.5, 4.25, 2.7);
  options.scene.textureless_fraction = 0.1 + 0.2;  // not exactly representable as a short decimal
  options.path.num_loops = 3;
  options.path.pitch_deg = -7.5;
  options.render.noise_sigma = 1.25;
  options.render.mip_mapping = false;
  options.mesh.include_hidden_bottoms = true;
  const std::string yaml = SynthOptionsToYaml(options, {{"note", "ignored"}});
  SynthOptions loaded;
  ASSERT_TRUE(ApplySynthOptionsYaml(yaml, "<test>", &loaded).ok()) << yaml;
  EXPECT_EQ(SynthOptionsToYaml(loaded), SynthOptionsToYaml(options));
  EXPECT_EQ(loaded.seed, options.seed);
  EXPECT_EQ(loaded.scene.textureless_fraction, options.scene.textureless_fraction);
  EXPECT_EQ(loaded.scene.room_size_min, options.scene.room_size_min);
  EXPECT_FALSE(loaded.render.mip_mapping);
}

TEST(SynthOptionsTest, DeployedDefaultConfigEqualsBuiltInDefaults) {
  const std::string path = std::string(HISLAM_SOURCE_DIR) + "/deploy/config/synth_default.yaml";
  SynthOptions loaded;
  loaded.num_frames = 1;  // must be overwritten by the file
  loaded.scene.num_objects = 60;
  ASSERT_TRUE(LoadSynthOptionsYaml(path, &loaded).ok()) << LoadSynthOptionsYaml(path, &loaded);
  EXPECT_EQ(SynthOptionsToYaml(loaded), SynthOptionsToYaml(SynthOptions()));
}

TEST(SynthOptionsTest, OverlaysOnlyTheGivenKeys) {
  SynthOptions options;
  ASSERT_TRUE(
      ApplySynthOptionsYaml("num_frames: 12\nrender:\n  blur_sigma_px: 0.5\n", "<test>", &options).ok());
  EXPECT_EQ(options.num_frames, 12);
  EXPECT_EQ(options.render.blur_sigma_px, 0.5);
  EXPECT_EQ(options.camera.width, 640);
  ASSERT_TRUE(ApplySynthOptionsYaml("", "<empty>", &options).ok());
  EXPECT_EQ(options.num_frames, 12);
}

TEST(SynthOptionsTest, ReportsBadYamlWithLocation) {
  SynthOptions options;
  absl::Status status = ApplySynthOptionsYaml("seed: 1\nscene:\n  num_objekts: 8\n", "cfg.yaml", &options);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StrContains(status.message(), "cfg.yaml:3")) << status;
  EXPECT_TRUE(absl::StrContains(status.message(), "scene.num_objekts")) << status;
  status = ApplySynthOptionsYaml("camera:\n  width: wide\n", "cfg.yaml", &options);
  EXPECT_TRUE(absl::StrContains(status.message(), "cfg.yaml:2")) << status;
  EXPECT_TRUE(absl::StrContains(status.message(), "camera.width")) << status;
  status = ApplySynthOptionsYaml("bogus: 1\n", "cfg.yaml", &options);
  EXPECT_TRUE(absl::StrContains(status.message(), "unknown key 'bogus'")) << status;
  status = ApplySynthOptionsYaml("scene: [1, 2\n", "cfg.yaml", &options);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  status = ApplySynthOptionsYaml("scene:\n  room_size_min: [1, 2]\n", "cfg.yaml", &options);
  EXPECT_TRUE(absl::StrContains(status.message(), "room_size_min")) << status;
  EXPECT_EQ(LoadSynthOptionsYaml("/nonexistent/synth.yaml", &options).code(), absl::StatusCode::kNotFound);
}

TEST(SynthOptionsTest, ValidationCatchesConflictsAndRanges) {
  SynthOptions options;
  options.path.speed_mps = 0.5;  // and num_frames = 300
  EXPECT_TRUE(absl::StrContains(options.Validate().message(), "speed_mps"));
  options.num_frames = 0;
  EXPECT_TRUE(options.Validate().ok());
  options.path.speed_mps = 0.0;
  EXPECT_FALSE(options.Validate().ok());
  options = SynthOptions();
  options.camera.width = 0;
  EXPECT_FALSE(options.Validate().ok());
  options = SynthOptions();
  options.jpeg_quality = 101;
  EXPECT_TRUE(absl::StrContains(options.Validate().message(), "jpeg_quality"));
  options = SynthOptions();
  options.scene.room_size_max = Eigen::Vector3d(8.0, 6.0, 3.0);  // diagonal 10.4 m > the 10 m PNG depth range
  EXPECT_TRUE(absl::StrContains(options.Validate().message(), "diagonal"));
  options = SynthOptions();
  options.scene.num_objects = 2;
  EXPECT_TRUE(absl::StrContains(options.Validate().message(), "num_objects"));
}

}  // namespace
}  // namespace hislam
