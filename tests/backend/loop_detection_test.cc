#include "common/backend/loop_detection.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <cmath>

#include "common/geometry/lie_tensor.h"
#include "common/geometry/se3.h"

namespace hislam {
namespace {

// camera_from_world rows (tx ty tz qx qy qz qw) of world_from_camera poses.
torch::Tensor CameraFromWorld(std::vector<Se3d> world_from_camera) {
  for (Se3d& pose : world_from_camera) pose = pose.Inverse();
  return lie::Se3ToTensor(world_from_camera);
}

// Camera at angle theta on a circle of radius 1 m (world z up), looking at the centre, y down.
Se3d OnCircle(double theta) {
  const Eigen::Vector3d position(std::cos(theta), std::sin(theta), 0.0);
  const Eigen::Vector3d z = -position;
  const Eigen::Vector3d x = Eigen::Vector3d(0, 0, -1).cross(z).normalized();
  Eigen::Matrix3d r;
  r << x, z.cross(x), z;
  return Se3d(So3d::FromMatrix(r), position);
}

struct Keyframes {
  torch::Tensor poses, inverse_depths, intrinsics;
};

// n keyframes, every one seeing a surface 2 m away (inverse depth 0.5) on a 48x64 grid, f = 51.2.
Keyframes Make(const std::vector<Se3d>& world_from_camera) {
  const int64_t n = static_cast<int64_t>(world_from_camera.size());
  Keyframes k;
  k.poses = CameraFromWorld(world_from_camera);
  k.inverse_depths = torch::full({n, 48, 64}, 0.5, torch::kFloat64);
  k.intrinsics = torch::tensor({51.2, 51.2, 31.5, 23.5}, torch::kFloat64).repeat({n, 1});
  return k;
}

TEST(LoopDetectionTest, FindsTheStartWhenALapCloses) {
  // 80 keyframes, 4.5 degrees apart: the last one stands next to the first ones again.
  std::vector<Se3d> poses;
  for (int k = 0; k < 80; ++k) poses.push_back(OnCircle(2.0 * M_PI * k / 80));
  const Keyframes kf = Make(poses);
  auto candidates = FindLoopCandidates(kf.poses, kf.inverse_depths, kf.intrinsics, 79);
  ASSERT_TRUE(candidates.ok()) << candidates.status();
  ASSERT_FALSE(candidates->empty());
  const LoopDetectionOptions defaults;
  EXPECT_LE(static_cast<int64_t>(candidates->size()), defaults.max_candidates);
  // The best one is the first keyframe (4.5 degrees away); all obey the gap and the thresholds, none lies
  // within the suppression radius of another, and they come sorted.
  EXPECT_EQ(candidates->front().match, 0);
  for (size_t a = 0; a < candidates->size(); ++a) {
    const LoopCandidate& c = (*candidates)[a];
    EXPECT_EQ(c.query, 79);
    EXPECT_GE(79 - c.match, defaults.min_index_gap);
    EXPECT_LT(c.flow_distance, defaults.max_flow_distance);
    EXPECT_LT(c.rotation_deg, defaults.max_rotation_deg);
    if (a > 0) EXPECT_GE(c.flow_distance, (*candidates)[a - 1].flow_distance);
    for (size_t b = 0; b < a; ++b)
      EXPECT_GT(std::abs(c.match - (*candidates)[b].match), defaults.suppression_radius);
  }
  // Keyframes across the circle face the other way (180 degrees): never candidates.
  for (const LoopCandidate& c : *candidates) EXPECT_TRUE(c.match < 15) << c.match;

  // Before min_keyframes nothing is searched; a query too young for the gap has no candidates either.
  LoopDetectionOptions late;
  late.min_keyframes = 100;
  EXPECT_TRUE(FindLoopCandidates(kf.poses, kf.inverse_depths, kf.intrinsics, 79, late)->empty());
  EXPECT_TRUE(FindLoopCandidates(kf.poses, kf.inverse_depths, kf.intrinsics, 30)->empty());
}

TEST(LoopDetectionTest, FindsNothingWithoutARevisit) {
  // A camera that walks sideways along a wall, 30 cm per keyframe: 50 keyframes apart the views are 15 m
  // apart.
  std::vector<Se3d> poses;
  for (int k = 0; k < 80; ++k) poses.emplace_back(So3d(), Eigen::Vector3d(0.3 * k, 0.0, 0.0));
  const Keyframes kf = Make(poses);
  for (const int64_t query : {60, 79}) {
    auto candidates = FindLoopCandidates(kf.poses, kf.inverse_depths, kf.intrinsics, query);
    ASSERT_TRUE(candidates.ok()) << candidates.status();
    EXPECT_TRUE(candidates->empty()) << candidates->front().match;
  }
}

TEST(LoopDetectionTest, RejectsBadInput) {
  std::vector<Se3d> poses(70);
  const Keyframes kf = Make(poses);
  EXPECT_EQ(FindLoopCandidates(kf.poses, kf.inverse_depths, kf.intrinsics, 70).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(FindLoopCandidates(kf.poses.narrow(1, 0, 6), kf.inverse_depths, kf.intrinsics, 3).status().code(),
            absl::StatusCode::kInvalidArgument);
  LoopDetectionOptions bad;
  bad.max_rotation_deg = 200.0;
  EXPECT_FALSE(FindLoopCandidates(kf.poses, kf.inverse_depths, kf.intrinsics, 69, bad).ok());
  bad = LoopDetectionOptions{};
  bad.max_candidates = 0;
  EXPECT_FALSE(FindLoopCandidates(kf.poses, kf.inverse_depths, kf.intrinsics, 69, bad).ok());
  // Identical poses everywhere: keyframes 0-44 (gap 25) all overlap perfectly (distance 0); ties go to the
  // older one, suppression (radius 2) keeps every third and the cap 10: 0, 3, ..., 27.
  auto all = FindLoopCandidates(kf.poses, kf.inverse_depths, kf.intrinsics, 69);
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->size(), 10u);
  for (size_t k = 0; k < 10; ++k) EXPECT_EQ((*all)[k].match, static_cast<int64_t>(3 * k));
}

}  // namespace
}  // namespace hislam
