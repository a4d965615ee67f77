#include "common/synth/camera_path.h"

#include <gtest/gtest.h>

#include <cmath>

#include "absl/strings/match.h"

namespace hislam {
namespace {

const Eigen::AlignedBox3d kRoom(Eigen::Vector3d(-3.0, -2.5, 0.0), Eigen::Vector3d(3.0, 2.5, 2.8));

double RotationAngle(const Se3d& a, const Se3d& b) {
  return (a.rotation().Inverse() * b.rotation()).Log().norm();
}

TEST(CameraPathTest, LastFrameIsOneStepBeforeTheFirst) {
  for (int loops : {1, 2, 3}) {
    CameraPathOptions options;
    options.num_loops = loops;
    const auto path = CameraPath::Create(options, kRoom, 5);
    ASSERT_TRUE(path.ok()) << path.status();
    const int n = 100 * loops;
    const Trajectory trajectory = path->FrameTrajectory(n);
    ASSERT_EQ(static_cast<int>(trajectory.size()), n);
    const double spacing = path->length_m() / n;
    const Se3d& first = trajectory.front().world_from_camera;
    const Se3d& last = trajectory.back().world_from_camera;
    EXPECT_NEAR((first.translation() - last.translation()).norm(), spacing, 1e-3 * spacing) << loops;
    // The rotation between the last and the first frame is one regular step (about 360 / 100 degrees).
    const double step = RotationAngle(trajectory[0].world_from_camera, trajectory[1].world_from_camera);
    EXPECT_LT(RotationAngle(first, last), 1.5 * step) << loops;
    EXPECT_LT(step, 0.1);
    // The closed path: the pose after the last one (arc length = total) is the first one.
    const Se3d wrapped = path->PoseAtArcLength(path->length_m());
    EXPECT_LT((wrapped.translation() - first.translation()).norm(), 1e-9);
    EXPECT_LT(RotationAngle(wrapped, first), 1e-9);
  }
}

TEST(CameraPathTest, MultipleLoopsRevisitTheStartButDiffer) {
  CameraPathOptions options;
  options.num_loops = 2;
  options.loop_variation_m = 0.1;
  const auto path = CameraPath::Create(options, kRoom, 5);
  ASSERT_TRUE(path.ok());
  // Phase 2 pi (start of the second loop) is near, but not exactly at, phase 0.
  const double gap = (path->PositionAtPhase(2.0 * M_PI) - path->PositionAtPhase(0.0)).norm();
  EXPECT_GT(gap, 0.01);
  EXPECT_LT(gap, 0.4);
  options.loop_variation_m = 0.0;
  const auto same = CameraPath::Create(options, kRoom, 5);
  ASSERT_TRUE(same.ok());
  EXPECT_LT((same->PositionAtPhase(2.0 * M_PI) - same->PositionAtPhase(0.0)).norm(), 1e-9);
}

TEST(CameraPathTest, MovesAtConstantSpeedAndSmoothly) {
  CameraPathOptions options;
  const auto path = CameraPath::Create(options, kRoom, 8);
  ASSERT_TRUE(path.ok());
  const int n = 600;
  const Trajectory t = path->FrameTrajectory(n);
  const double spacing = path->length_m() / n;
  double max_accel_jump = 0.0, max_accel = 0.0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p0 = t[i].world_from_camera.translation();
    const Eigen::Vector3d p1 = t[(i + 1) % n].world_from_camera.translation();
    const Eigen::Vector3d p2 = t[(i + 2) % n].world_from_camera.translation();
    const Eigen::Vector3d p3 = t[(i + 3) % n].world_from_camera.translation();
    // Chord length = arc length to second order for a spacing of about 1.5 cm.
    EXPECT_NEAR((p1 - p0).norm(), spacing, 1e-4 * spacing);
    const Eigen::Vector3d a0 = p2 - 2.0 * p1 + p0, a1 = p3 - 2.0 * p2 + p1;
    max_accel = std::max(max_accel, a0.norm());
    max_accel_jump = std::max(max_accel_jump, (a1 - a0).norm());
    EXPECT_LT(RotationAngle(t[i].world_from_camera, t[(i + 1) % n].world_from_camera), 0.05);
  }
  // C2 path: second differences change by a small fraction of their size between frames (no kinks).
  EXPECT_GT(max_accel, 0.0);
  EXPECT_LT(max_accel_jump, 0.1 * max_accel);
}

TEST(CameraPathTest, TimestampsFollowTheFrameRate) {
  CameraPathOptions options;
  options.fps = 25.0;
  const auto path = CameraPath::Create(options, kRoom, 1);
  ASSERT_TRUE(path.ok());
  const Trajectory t = path->FrameTrajectory(50);
  EXPECT_EQ(t[0].timestamp_ns, 0);
  EXPECT_EQ(t[1].timestamp_ns, 40000000);
  EXPECT_EQ(t[49].timestamp_ns, 1960000000);
  EXPECT_EQ(path->FramesForSpeed(path->length_m() * 25.0 / 123.0), 123);
}

TEST(CameraPathTest, CameraLooksInwardWithImageDownRoughlyWorldDown) {
  CameraPathOptions options;
  const auto path = CameraPath::Create(options, kRoom, 2);
  ASSERT_TRUE(path.ok());
  for (const StampedPose& pose : path->FrameTrajectory(60)) {
    const Eigen::Matrix3d r = pose.world_from_camera.rotation().Matrix();
    EXPECT_NEAR(r.determinant(), 1.0, 1e-9);
    EXPECT_LT(r.col(1).z(), -0.8) << "camera y (down) must point to world -z";
    const Eigen::Vector3d to_center = kRoom.center() - pose.world_from_camera.translation();
    Eigen::Vector2d forward = r.col(2).head<2>();
    EXPECT_GT(forward.normalized().dot(to_center.head<2>().normalized()), 0.3) << "looks into the room";
    EXPECT_LT(r.col(2).z(), 0.0) << "pitched down on average";
    const Eigen::Vector3d p = pose.world_from_camera.translation();
    EXPECT_TRUE(kRoom.contains(p));
  }
}

TEST(CameraPathTest, DeterministicPerSeed) {
  CameraPathOptions options;
  const auto a = CameraPath::Create(options, kRoom, 3);
  const auto b = CameraPath::Create(options, kRoom, 3);
  const auto c = CameraPath::Create(options, kRoom, 4);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_EQ(a->PositionAtPhase(1.0), b->PositionAtPhase(1.0));
  EXPECT_NE(a->PositionAtPhase(1.0), c->PositionAtPhase(1.0));
}

TEST(CameraPathTest, RejectsInvalidOptionsAndPathsLeavingTheRoom) {
  CameraPathOptions options;
  options.num_loops = 0;
  EXPECT_TRUE(absl::StrContains(options.Validate().message(), "num_loops"));
  options = CameraPathOptions();
  options.fps = -1.0;
  EXPECT_TRUE(absl::StrContains(options.Validate().message(), "fps"));
  options = CameraPathOptions();
  options.pitch_deg = -85.0;
  EXPECT_TRUE(absl::StrContains(options.Validate().message(), "pitch_deg"));
  options = CameraPathOptions();
  options.look_inward = 1.5;
  EXPECT_TRUE(absl::StrContains(options.Validate().message(), "look_inward"));
  options = CameraPathOptions();
  options.radius_fraction = 0.9;  // within 0.3 m of the walls
  const auto path = CameraPath::Create(options, kRoom, 1);
  EXPECT_EQ(path.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StrContains(path.status().message(), "room_clearance_m")) << path.status();
  options = CameraPathOptions();
  options.height_m = 2.6;  // near the ceiling
  EXPECT_FALSE(CameraPath::Create(options, kRoom, 1).ok());
}

}  // namespace
}  // namespace hislam
