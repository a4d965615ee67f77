// Round trips and validation of poses, trajectories and camera calibrations on the wire.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "proto/wire/convert.h"
#include "tests/wire/wire_test_util.h"

namespace hislam::wire {
namespace {

using ::hislam::wire::testing::ExpectSamePose;
using ::hislam::wire::testing::ExpectSameRotation;
using ::hislam::wire::testing::RandomPose;
using ::hislam::wire::testing::ThroughBytes;
using ::testing::HasSubstr;

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

TEST(GeometryWireTest, Se3RoundTripsThroughBytes) {
  std::mt19937 rng(1);
  for (int i = 0; i < 100; ++i) {
    const Se3d pose = RandomPose(&rng);
    const absl::StatusOr<Se3d> back = FromProto(ThroughBytes(ToProto(pose)));
    ASSERT_TRUE(back.ok()) << back.status();
    ExpectSamePose(pose, *back);
  }
}

TEST(GeometryWireTest, Sim3RoundTripsThroughBytes) {
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> log_scale(-3.0, 3.0);
  for (int i = 0; i < 100; ++i) {
    const Se3d rigid = RandomPose(&rng);
    const Sim3d pose(rigid.rotation(), rigid.translation(), std::exp(log_scale(rng)));
    const absl::StatusOr<Sim3d> back = FromProto(ThroughBytes(ToProto(pose)));
    ASSERT_TRUE(back.ok()) << back.status();
    ExpectSameRotation(pose.rotation().quaternion(), back->rotation().quaternion());
    EXPECT_EQ(pose.translation(), back->translation());
    EXPECT_EQ(pose.scale(), back->scale());
  }
}

TEST(GeometryWireTest, TrajectoryRoundTripsInOrder) {
  std::mt19937 rng(3);
  Trajectory trajectory;
  for (int i = 0; i < 50; ++i)
    trajectory.push_back({1'311'868'164'363'181'000 + i * 33'333'333LL, RandomPose(&rng)});
  const absl::StatusOr<Trajectory> back = FromProto(ThroughBytes(ToProto(trajectory)));
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->size(), trajectory.size());
  for (size_t i = 0; i < trajectory.size(); ++i) {
    EXPECT_EQ((*back)[i].timestamp_ns, trajectory[i].timestamp_ns);
    ExpectSamePose((*back)[i].world_from_camera, trajectory[i].world_from_camera);
  }
  EXPECT_TRUE(FromProto(v1::Trajectory()).value().empty());
}

TEST(GeometryWireTest, RenormalisesQuaternionWithinTolerance) {
  const Eigen::Quaterniond unit = Eigen::Quaterniond(0.3, -0.5, 0.1, 0.8).normalized();
  v1::Quaternion message = ToProto(unit);
  const double stretch = 1.0 + 0.5 * kQuaternionNormTolerance;
  message.set_x(message.x() * stretch);
  message.set_y(message.y() * stretch);
  message.set_z(message.z() * stretch);
  message.set_w(message.w() * stretch);
  const absl::StatusOr<Eigen::Quaterniond> back = FromProto(message);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_NEAR(back->norm(), 1.0, 1e-15);
  ExpectSameRotation(*back, unit, 1e-15);
}

TEST(GeometryWireTest, RejectsZeroQuaternionNamingTheField) {
  v1::Se3 message = ToProto(Se3d());
  *message.mutable_rotation() = v1::Quaternion();  // all zero
  const absl::StatusOr<Se3d> back = FromProto(message);
  ASSERT_FALSE(back.ok());
  EXPECT_EQ(back.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(back.status().message(), HasSubstr("Se3.rotation"));
  EXPECT_THAT(back.status().message(), HasSubstr("norm 0"));
}

TEST(GeometryWireTest, RejectsQuaternionFarFromUnitNorm) {
  v1::Quaternion message = ToProto(Eigen::Quaterniond::Identity());
  message.set_w(1.0 + 3.0 * kQuaternionNormTolerance);
  EXPECT_FALSE(FromProto(message).ok());
  message.set_w(kNan);
  const absl::StatusOr<Eigen::Quaterniond> nan = FromProto(message);
  ASSERT_FALSE(nan.ok());
  EXPECT_THAT(nan.status().message(), HasSubstr("non-finite"));
}

TEST(GeometryWireTest, RejectsNonFiniteTranslation) {
  v1::Se3 message = ToProto(Se3d());
  message.mutable_translation()->set_y(std::numeric_limits<double>::infinity());
  const absl::StatusOr<Se3d> back = FromProto(message);
  ASSERT_FALSE(back.ok());
  EXPECT_THAT(back.status().message(), HasSubstr("Se3.translation.y"));
}

TEST(GeometryWireTest, RejectsMissingRotationOrTranslation) {
  v1::Se3 no_rotation = ToProto(Se3d());
  no_rotation.clear_rotation();
  EXPECT_THAT(FromProto(no_rotation).status().message(), HasSubstr("Se3.rotation: missing"));
  v1::Se3 no_translation = ToProto(Se3d());
  no_translation.clear_translation();
  EXPECT_THAT(FromProto(no_translation).status().message(), HasSubstr("Se3.translation: missing"));
}

TEST(GeometryWireTest, RejectsSim3ScaleThatIsNotPositiveAndFinite) {
  for (const double scale : {0.0, -1.0, kNan, std::numeric_limits<double>::infinity()}) {
    v1::Sim3 message = ToProto(Sim3d());
    message.set_scale(scale);
    const absl::StatusOr<Sim3d> back = FromProto(message);
    ASSERT_FALSE(back.ok()) << "scale " << scale;
    EXPECT_THAT(back.status().message(), HasSubstr("Sim3.scale"));
  }
  v1::Sim3 unset = ToProto(Sim3d());
  unset.clear_scale();  // proto3 default 0: a sender that forgot the scale
  EXPECT_FALSE(FromProto(unset).ok());
}

TEST(GeometryWireTest, TrajectoryErrorNamesThePose) {
  std::mt19937 rng(4);
  Trajectory trajectory(5, StampedPose{0, RandomPose(&rng)});
  v1::Trajectory message = ToProto(trajectory);
  message.mutable_poses(3)->mutable_world_from_camera()->mutable_rotation()->set_w(0.0);
  message.mutable_poses(3)->mutable_world_from_camera()->mutable_rotation()->set_x(0.0);
  message.mutable_poses(3)->mutable_world_from_camera()->mutable_rotation()->set_y(0.0);
  message.mutable_poses(3)->mutable_world_from_camera()->mutable_rotation()->set_z(0.0);
  const absl::StatusOr<Trajectory> back = FromProto(message);
  ASSERT_FALSE(back.ok());
  EXPECT_THAT(back.status().message(), HasSubstr("Trajectory.poses[3].world_from_camera.rotation"));
  message.mutable_poses(1)->clear_world_from_camera();
  EXPECT_THAT(FromProto(message).status().message(),
              HasSubstr("Trajectory.poses[1].world_from_camera: missing"));
}

CameraCalibration TumFr1Calibration() {
  CameraCalibration calibration;
  calibration.width = 640;
  calibration.height = 480;
  calibration.intrinsics = {517.3, 516.5, 318.6, 255.3};
  calibration.distortion = {0.2624, -0.9531, -0.0054, 0.0026, 1.1633};
  return calibration;
}

void ExpectSameCalibration(const CameraCalibration& a, const CameraCalibration& b) {
  EXPECT_EQ(a.width, b.width);
  EXPECT_EQ(a.height, b.height);
  EXPECT_EQ(a.intrinsics.K(), b.intrinsics.K());
  EXPECT_EQ(a.distortion.k1, b.distortion.k1);
  EXPECT_EQ(a.distortion.k2, b.distortion.k2);
  EXPECT_EQ(a.distortion.p1, b.distortion.p1);
  EXPECT_EQ(a.distortion.p2, b.distortion.p2);
  EXPECT_EQ(a.distortion.k3, b.distortion.k3);
}

TEST(CameraWireTest, CalibrationRoundTripsWithAndWithoutDistortion) {
  const CameraCalibration distorted = TumFr1Calibration();
  absl::StatusOr<CameraCalibration> back = FromProto(ThroughBytes(ToProto(distorted)));
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameCalibration(distorted, *back);

  CameraCalibration pinhole = distorted;
  pinhole.distortion = {};
  const v1::CameraCalibration message = ToProto(pinhole);
  EXPECT_FALSE(message.has_distortion());
  back = FromProto(ThroughBytes(message));
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameCalibration(pinhole, *back);
  EXPECT_TRUE(back->distortion.IsZero());
}

TEST(CameraWireTest, RejectsInvalidCalibration) {
  v1::CameraCalibration zero_focal = ToProto(TumFr1Calibration());
  zero_focal.mutable_intrinsics()->set_fx(0.0);
  const absl::StatusOr<CameraCalibration> focal = FromProto(zero_focal);
  ASSERT_FALSE(focal.ok());
  EXPECT_THAT(focal.status().message(), HasSubstr("CameraCalibration"));
  EXPECT_THAT(focal.status().message(), HasSubstr("fx"));

  v1::CameraCalibration nan_centre = ToProto(TumFr1Calibration());
  nan_centre.mutable_intrinsics()->set_cy(kNan);
  EXPECT_THAT(FromProto(nan_centre).status().message(), HasSubstr("cy"));

  v1::CameraCalibration nan_distortion = ToProto(TumFr1Calibration());
  nan_distortion.mutable_distortion()->set_k3(kNan);
  EXPECT_THAT(FromProto(nan_distortion).status().message(), HasSubstr("k3"));

  v1::CameraCalibration no_size = ToProto(TumFr1Calibration());
  no_size.set_width(0);
  EXPECT_THAT(FromProto(no_size).status().message(), HasSubstr("size 0x480"));

  v1::CameraCalibration huge = ToProto(TumFr1Calibration());
  huge.set_height(kMaxImageSide + 1);
  EXPECT_FALSE(FromProto(huge).ok());

  v1::CameraCalibration no_intrinsics = ToProto(TumFr1Calibration());
  no_intrinsics.clear_intrinsics();
  EXPECT_THAT(FromProto(no_intrinsics).status().message(),
              HasSubstr("CameraCalibration.intrinsics: missing"));
}

}  // namespace
}  // namespace hislam::wire
