// Multi-view consistency of keyframe depths (the mapper's filter of tracker depths).
#include "common/mapping/depth_consistency.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <cmath>
#include <limits>
#include <vector>

#include "tests/mapping/mapping_test_util.h"

namespace hislam {
namespace {

using testing_util::MappingDeviceTest;

constexpr int64_t kHeight = 30, kWidth = 40;

PinholeIntrinsics Camera() { return PinholeIntrinsics{28.0, 28.0, 19.5, 14.5}; }

// A slanted world plane n . x = kPlaneOffset (depth changes by about 1 % per pixel, so a misplaced
// projection shows in the depth).
Eigen::Vector3d PlaneNormal() { return Eigen::Vector3d(0.25, 0.15, 1.0).normalized(); }
constexpr double kPlaneOffset = 2.0;

// Cameras along x, each turned a little about y, all looking at the plane.
std::vector<Se3d> Poses(int count) {
  std::vector<Se3d> poses;
  for (int i = 0; i < count; ++i) {
    const double yaw = 0.02 * (i - count / 2);
    poses.push_back(Se3d(So3d::Exp(Eigen::Vector3d(0.0, yaw, 0.0)), Eigen::Vector3d(0.08 * i, 0.02 * i, 0.0)));
  }
  return poses;
}

class DepthConsistencyTest : public MappingDeviceTest {
 protected:
  // The plane's depth at every pixel of every camera: the ray c + t R r, r = ((u - cx) / fx, (v - cy) / fy, 1),
  // meets n . x = d at camera depth t = (d - n . c) / (n . R r).
  torch::Tensor PlaneDepths(const std::vector<Se3d>& poses) const {
    const PinholeIntrinsics k = Camera();
    const Eigen::Vector3d n = PlaneNormal();
    std::vector<float> values;
    for (const Se3d& pose : poses) {
      for (int64_t v = 0; v < kHeight; ++v) {
        for (int64_t u = 0; u < kWidth; ++u) {
          const Eigen::Vector3d ray((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
          const double t = (kPlaneOffset - n.dot(pose.translation())) / n.dot(pose.rotation() * ray);
          values.push_back(static_cast<float>(t));
        }
      }
    }
    return torch::tensor(values).reshape({static_cast<int64_t>(poses.size()), kHeight, kWidth}).to(device());
  }
  // Pixels every neighbour sees (away from the borders, which move out of the neighbours' views).
  static torch::Tensor Interior(const torch::Tensor& t) {
    return t.narrow(-2, 4, kHeight - 8).narrow(-1, 10, kWidth - 20);
  }
};

TEST_P(DepthConsistencyTest, ExactDepthsAgreeWithEveryNeighbour) {
  const std::vector<Se3d> poses = Poses(5);
  const torch::Tensor depths = PlaneDepths(poses);
  DepthConsistencyOptions options;
  options.max_relative_difference = 1e-3;  // exact geometry agrees far below the default tolerance
  absl::StatusOr<torch::Tensor> counts = CountConsistentViews(poses, depths, Camera(), options);
  ASSERT_TRUE(counts.ok()) << counts.status();
  const std::vector<int64_t> neighbours = {2, 3, 4, 3, 2};
  for (int64_t i = 0; i < 5; ++i) {
    EXPECT_TRUE(Interior((*counts)[i]).eq(neighbours[i]).all().item<bool>()) << "keyframe " << i;
  }
  absl::StatusOr<torch::Tensor> mask = ConsistentDepthMask(poses, depths, Camera(), options);
  ASSERT_TRUE(mask.ok()) << mask.status();
  EXPECT_TRUE(Interior(*mask).all().item<bool>());
}

TEST_P(DepthConsistencyTest, DepthsOfOtherPosesDisagree) {
  // The depths of cameras 8 cm apart checked with poses 12 cm apart (a wrong baseline): the points land
  // about half a pixel off per keyframe step, where the slanted plane is about 0.5 % nearer or farther.
  std::vector<Se3d> poses = Poses(5);
  const torch::Tensor depths = PlaneDepths(poses);
  for (Se3d& pose : poses) pose = Se3d(pose.rotation(), 1.5 * pose.translation());
  DepthConsistencyOptions options;
  options.max_relative_difference = 1e-3;
  absl::StatusOr<torch::Tensor> counts = CountConsistentViews(poses, depths, Camera(), options);
  ASSERT_TRUE(counts.ok()) << counts.status();
  EXPECT_LT(Interior(*counts).to(torch::kFloat32).mean().item<float>(), 0.5f);
}

TEST_P(DepthConsistencyTest, RejectsWrongDepthsAndKeepsTheNeighboursThatSeeThem) {
  const std::vector<Se3d> poses = Poses(5);
  torch::Tensor depths = PlaneDepths(poses);
  // A block of keyframe 2 put 20 % too far (a wrong BA depth), and one 3 % off (within the tolerance).
  depths[2].narrow(0, 10, 6).narrow(1, 14, 6).mul_(1.2);
  depths[2].narrow(0, 10, 6).narrow(1, 24, 4).mul_(1.03);
  absl::StatusOr<torch::Tensor> mask =
      ConsistentDepthMask(poses, depths, Camera(), DepthConsistencyOptions());
  ASSERT_TRUE(mask.ok()) << mask.status();
  EXPECT_FALSE((*mask)[2].narrow(0, 10, 6).narrow(1, 14, 6).any().item<bool>());
  EXPECT_TRUE((*mask)[2].narrow(0, 10, 6).narrow(1, 24, 4).all().item<bool>());
  // Keyframes 1 and 3 lose one agreeing view where they see the block, and still have enough.
  EXPECT_TRUE(Interior((*mask)[1]).all().item<bool>());
  EXPECT_TRUE(Interior((*mask)[3]).all().item<bool>());

  // With a 2 % tolerance the 3 % block fails too.
  DepthConsistencyOptions strict;
  strict.max_relative_difference = 0.02;
  mask = ConsistentDepthMask(poses, depths, Camera(), strict);
  ASSERT_TRUE(mask.ok()) << mask.status();
  EXPECT_FALSE((*mask)[2].narrow(0, 10, 6).narrow(1, 24, 4).any().item<bool>());
}

TEST_P(DepthConsistencyTest, IsInvariantToTheMapScale) {
  std::vector<Se3d> poses = Poses(4);
  torch::Tensor depths = PlaneDepths(poses);
  depths[1].narrow(0, 8, 8).narrow(1, 12, 8).mul_(0.8);
  absl::StatusOr<torch::Tensor> metric =
      CountConsistentViews(poses, depths, Camera(), DepthConsistencyOptions());
  for (Se3d& pose : poses) pose = Se3d(pose.rotation(), 3.5 * pose.translation());
  absl::StatusOr<torch::Tensor> scaled =
      CountConsistentViews(poses, depths * 3.5, Camera(), DepthConsistencyOptions());
  ASSERT_TRUE(metric.ok() && scaled.ok());
  EXPECT_TRUE(torch::equal(*metric, *scaled));
}

TEST_P(DepthConsistencyTest, KeepsTheValidDepthsOfASingleKeyframe) {
  const std::vector<Se3d> poses = Poses(1);
  torch::Tensor depths = PlaneDepths(poses);
  depths[0][3][4] = 0.0f;
  depths[0][5][6] = std::numeric_limits<float>::quiet_NaN();
  depths[0][7][8] = -1.0f;
  absl::StatusOr<torch::Tensor> mask =
      ConsistentDepthMask(poses, depths, Camera(), DepthConsistencyOptions());
  ASSERT_TRUE(mask.ok()) << mask.status();
  EXPECT_EQ((*mask).sum().item<int64_t>(), kHeight * kWidth - 3);
  EXPECT_FALSE((*mask)[0][5][6].item<bool>());
}

TEST_P(DepthConsistencyTest, InvalidDepthsNeverAgree) {
  const std::vector<Se3d> poses = Poses(3);
  torch::Tensor depths = PlaneDepths(poses);
  depths[1].fill_(std::numeric_limits<float>::quiet_NaN());
  absl::StatusOr<torch::Tensor> counts =
      CountConsistentViews(poses, depths, Camera(), DepthConsistencyOptions());
  ASSERT_TRUE(counts.ok()) << counts.status();
  EXPECT_EQ((*counts)[1].sum().item<int64_t>(), 0);
  // Keyframes 0 and 2 still agree with each other (radius 2), through the invalid one.
  EXPECT_TRUE(Interior((*counts)[0]).eq(1).all().item<bool>());
  EXPECT_TRUE(Interior((*counts)[2]).eq(1).all().item<bool>());
}

TEST_P(DepthConsistencyTest, ReportsBadInputAsErrors) {
  const std::vector<Se3d> poses = Poses(3);
  const torch::Tensor depths = PlaneDepths(poses);
  EXPECT_EQ(CountConsistentViews(Poses(2), depths, Camera(), DepthConsistencyOptions()).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CountConsistentViews(poses, depths[0], Camera(), DepthConsistencyOptions()).status().code(),
            absl::StatusCode::kInvalidArgument);
  DepthConsistencyOptions bad;
  bad.max_relative_difference = std::nan("");
  EXPECT_EQ(ConsistentDepthMask(poses, depths, Camera(), bad).status().code(),
            absl::StatusCode::kInvalidArgument);
  bad = DepthConsistencyOptions();
  bad.neighbour_radius = 0;
  EXPECT_EQ(ConsistentDepthMask(poses, depths, Camera(), bad).status().code(),
            absl::StatusCode::kInvalidArgument);
}

HISLAM_INSTANTIATE_DEVICE_TESTS(DepthConsistencyTest);

}  // namespace
}  // namespace hislam
