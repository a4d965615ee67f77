#include "common/eval/view_coverage.h"

#include <gtest/gtest.h>

#include <cmath>
#include <deque>
#include <limits>

#include "common/camera/distortion.h"
#include "common/eval/mesh_metrics.h"

namespace hislam {
namespace {

// 64x48 camera, f = 40, looking along +z from its own origin.
CameraCalibration SmallCamera() {
  CameraCalibration calibration;
  calibration.width = 64;
  calibration.height = 48;
  calibration.intrinsics = {40.0, 40.0, 31.5, 23.5};
  return calibration;
}

// Depth image of a fronto-parallel wall at `distance` metres (optical-axis depth is the same everywhere).
DepthImage Wall(const CameraCalibration& calibration, float distance) {
  DepthImage depth(calibration.width, calibration.height);
  for (float& d : depth.meters) d = distance;
  return depth;
}

TEST(ViewCoverageTest, MarksSurfacePointsInViewButNotHiddenOrOutsideOnes) {
  const CameraCalibration camera = SmallCamera();
  const std::vector<Eigen::Vector3d> points = {
      {0.0, 0.0, 2.0},   // on the wall, image centre: observed
      {0.5, -0.4, 2.0},  // on the wall, inside the image (u = 41.5, v = 15.5): observed
      {5.0, 0.0, 2.0},   // on the wall's plane but outside the image: not observed
      {0.0, 0.0, 3.0},   // behind the wall: occluded
      {0.0, 0.0, 1.0},   // in the free space in front of the wall: no surface was seen there
      {0.0, 0.0, -2.0},  // behind the camera
  };
  ViewCoverage coverage(points, ViewCoverageOptions{});
  ASSERT_TRUE(coverage.AddView(camera, Se3d(), Wall(camera, 2.0f)).ok());
  EXPECT_EQ(coverage.observed(), (std::vector<bool>{true, true, false, false, false, false}));
  EXPECT_EQ(coverage.num_observed(), 2);
  EXPECT_EQ(coverage.num_views(), 1);
}

TEST(ViewCoverageTest, UsesTheViewPoseAndAccumulatesOverViews) {
  const CameraCalibration camera = SmallCamera();
  // Two walls 1 m in front of two cameras that sit 10 m apart; each sees only its own wall point.
  const std::vector<Eigen::Vector3d> points = {{0.0, 0.0, 1.0}, {10.0, 0.0, 1.0}, {20.0, 0.0, 1.0}};
  ViewCoverage coverage(points, ViewCoverageOptions{});
  ASSERT_TRUE(coverage.AddView(camera, Se3d(), Wall(camera, 1.0f)).ok());
  EXPECT_EQ(coverage.observed(), (std::vector<bool>{true, false, false}));
  ASSERT_TRUE(
      coverage.AddView(camera, Se3d(So3d(), Eigen::Vector3d(10.0, 0.0, 0.0)), Wall(camera, 1.0f)).ok());
  EXPECT_EQ(coverage.observed(), (std::vector<bool>{true, true, false}));
  // A camera at x = 20 turned half a turn about y looks along -z: the point at z = 1 is behind it.
  ASSERT_TRUE(coverage
                  .AddView(camera,
                           Se3d(So3d::Exp(Eigen::Vector3d(0.0, M_PI, 0.0)), Eigen::Vector3d(20.0, 0.0, 0.0)),
                           Wall(camera, 1.0f))
                  .ok());
  EXPECT_EQ(coverage.observed(), (std::vector<bool>{true, true, false}));
}

TEST(ViewCoverageTest, ProjectsThroughTheLensDistortion) {
  CameraCalibration camera = SmallCamera();
  camera.distortion.k1 = -0.3;
  const Eigen::Vector3d point(0.6, 0.45, 1.0);  // normalised (0.6, 0.45), r^2 = 0.5625
  const Eigen::Vector2d pixel =
      NormalizedToPixel(Distort(Eigen::Vector2d(0.6, 0.45), camera.distortion), camera.intrinsics);
  const Eigen::Vector2d undistorted_pixel = NormalizedToPixel(Eigen::Vector2d(0.6, 0.45), camera.intrinsics);
  // Only the distorted pixel carries the point's depth: without the distortion the test would look at a
  // pixel with no depth and miss the point.
  DepthImage depth(camera.width, camera.height);
  depth.at(static_cast<int>(std::round(pixel.x())), static_cast<int>(std::round(pixel.y()))) = 1.0f;
  ASSERT_GT((pixel - undistorted_pixel).norm(), 3.0);
  ViewCoverage coverage({point}, ViewCoverageOptions{});
  ASSERT_TRUE(coverage.AddView(camera, Se3d(), depth).ok());
  EXPECT_TRUE(coverage.observed()[0]);
}

TEST(ViewCoverageTest, RejectsBadViewsAndOptions) {
  const CameraCalibration camera = SmallCamera();
  ViewCoverage coverage({{0.0, 0.0, 2.0}}, ViewCoverageOptions{});
  EXPECT_EQ(coverage.AddView(camera, Se3d(), DepthImage(32, 24)).code(), absl::StatusCode::kInvalidArgument);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(coverage.AddView(camera, Se3d(So3d(), Eigen::Vector3d(nan, 0, 0)), Wall(camera, 2.0f)).code(),
            absl::StatusCode::kInvalidArgument);
  CameraCalibration bad = camera;
  bad.intrinsics.fx = nan;
  EXPECT_FALSE(coverage.AddView(bad, Se3d(), Wall(camera, 2.0f)).ok());
  EXPECT_EQ(coverage.num_views(), 0);
  EXPECT_EQ(coverage.num_observed(), 0);

  ViewCoverageOptions options;
  options.view_stride = 0;
  EXPECT_FALSE(options.Validate().ok());
  options = ViewCoverageOptions{};
  options.min_depth_m = 0.0;
  EXPECT_FALSE(options.Validate().ok());
  options = ViewCoverageOptions{};
  options.depth_tolerance_m = -1.0;
  EXPECT_FALSE(options.Validate().ok());
}

// Yields the frames it was given.
class FrameListReader final : public DatasetReader {
 public:
  FrameListReader(CameraCalibration calibration, std::deque<Frame> frames)
      : calibration_(calibration), frames_(std::move(frames)) {}
  const CameraCalibration& calibration() const override { return calibration_; }
  std::optional<int64_t> NumFrames() const override { return static_cast<int64_t>(frames_.size()); }
  absl::StatusOr<std::optional<Frame>> Next() override {
    if (frames_.empty()) return std::optional<Frame>();
    Frame frame = std::move(frames_.front());
    frames_.pop_front();
    return std::optional<Frame>(std::move(frame));
  }
  std::string Describe() const override { return "test frames"; }

 private:
  CameraCalibration calibration_;
  std::deque<Frame> frames_;
};

Frame ViewAt(double x, const CameraCalibration& camera, bool with_depth) {
  Frame frame;
  frame.world_from_camera = Se3d(So3d(), Eigen::Vector3d(x, 0.0, 0.0));
  if (with_depth) frame.depth = Wall(camera, 1.0f);
  frame.source = "view";
  return frame;
}

TEST(ViewCoverageTest, ReadsViewsFromADatasetWithStride) {
  const CameraCalibration camera = SmallCamera();
  const std::vector<Eigen::Vector3d> points = {{0.0, 0.0, 1.0}, {10.0, 0.0, 1.0}, {20.0, 0.0, 1.0}};
  {
    FrameListReader reader(camera,
                           {ViewAt(0, camera, true), ViewAt(10, camera, true), ViewAt(20, camera, true)});
    absl::StatusOr<std::vector<bool>> observed = ObservedPoints(points, reader);
    ASSERT_TRUE(observed.ok()) << observed.status();
    EXPECT_EQ(*observed, (std::vector<bool>{true, true, true}));
  }
  {
    FrameListReader reader(camera,
                           {ViewAt(0, camera, true), ViewAt(10, camera, true), ViewAt(20, camera, true)});
    ViewCoverageOptions options;
    options.view_stride = 2;
    absl::StatusOr<std::vector<bool>> observed = ObservedPoints(points, reader, options);
    ASSERT_TRUE(observed.ok()) << observed.status();
    EXPECT_EQ(*observed, (std::vector<bool>{true, false, true}));
  }
  {
    FrameListReader reader(camera, {ViewAt(0, camera, false)});
    EXPECT_EQ(ObservedPoints(points, reader).status().code(), absl::StatusCode::kFailedPrecondition);
  }
}

TEST(MeshMetricsTest, ScoresCompletionOnTheMaskedGroundTruthOnly) {
  // Estimate: the unit square at z = 0. Ground truth: that square plus a second one 5 m away that the
  // estimate lacks. Masking the far square out must lift completion to (almost) 100 % while accuracy and
  // precision, measured against the whole ground truth, stay as they are.
  TriangleMesh estimate;
  estimate.vertices = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  estimate.faces = {{0, 1, 2}, {0, 2, 3}};
  TriangleMesh ground_truth = estimate;
  for (const Eigen::Vector3f& v : estimate.vertices)
    ground_truth.vertices.push_back(v + Eigen::Vector3f(5, 0, 0));
  ground_truth.faces.push_back({4, 5, 6});
  ground_truth.faces.push_back({4, 6, 7});

  MeshMetricsOptions options;
  options.num_samples = 20000;
  absl::StatusOr<MeshMetrics> whole = EvaluateMesh(estimate, ground_truth, options);
  ASSERT_TRUE(whole.ok()) << whole.status();
  EXPECT_NEAR(whole->completion_ratio_pct, 50.0, 2.0);
  EXPECT_EQ(whole->ground_truth_scored_samples, whole->ground_truth_samples);

  options.ground_truth_mask =
      [](const std::vector<Eigen::Vector3d>& samples) -> absl::StatusOr<std::vector<bool>> {
    std::vector<bool> keep(samples.size());
    for (size_t k = 0; k < samples.size(); ++k) keep[k] = samples[k].x() < 2.0;
    return keep;
  };
  absl::StatusOr<MeshMetrics> masked = EvaluateMesh(estimate, ground_truth, options);
  ASSERT_TRUE(masked.ok()) << masked.status();
  EXPECT_GT(masked->completion_ratio_pct, 99.9);
  EXPECT_LT(masked->completion_cm, 1.0);
  EXPECT_NEAR(masked->ground_truth_scored_samples, masked->ground_truth_samples / 2, 400);
  EXPECT_DOUBLE_EQ(masked->accuracy_cm, whole->accuracy_cm);
  EXPECT_DOUBLE_EQ(masked->precision_pct, whole->precision_pct);

  options.ground_truth_mask =
      [](const std::vector<Eigen::Vector3d>& samples) -> absl::StatusOr<std::vector<bool>> {
    return std::vector<bool>(samples.size(), false);
  };
  EXPECT_EQ(EvaluateMesh(estimate, ground_truth, options).status().code(),
            absl::StatusCode::kInvalidArgument);
  options.ground_truth_mask = [](const std::vector<Eigen::Vector3d>&) -> absl::StatusOr<std::vector<bool>> {
    return std::vector<bool>(3, true);
  };
  EXPECT_EQ(EvaluateMesh(estimate, ground_truth, options).status().code(),
            absl::StatusCode::kInvalidArgument);
  options.ground_truth_mask = [](const std::vector<Eigen::Vector3d>&) -> absl::StatusOr<std::vector<bool>> {
    return absl::NotFoundError("no dataset");
  };
  EXPECT_EQ(EvaluateMesh(estimate, ground_truth, options).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace hislam
