#include "common/backend/global_update.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <cmath>

#include "common/backend/apply_global_update.h"
#include "common/geometry/lie_tensor.h"

namespace hislam {
namespace {

KeyframeBuffer MakeBuffer(int n) {
  KeyframeBufferOptions options;
  options.image_height = 16;
  options.image_width = 24;
  options.dtype = torch::kFloat64;
  auto buffer = KeyframeBuffer::Create(options);
  EXPECT_TRUE(buffer.ok()) << buffer.status();
  for (int k = 0; k < n; ++k) {
    KeyframeInput input;
    input.timestamp_ns = k;
    input.image = torch::zeros({3, 16, 24}, torch::kUInt8);
    input.intrinsics = torch::tensor({20.0, 20.0, 11.5, 7.5}, torch::kFloat64);
    input.camera_from_world =
        lie::Se3Exp(torch::tensor({0.2 * k, 0.0, 0.0, 0.0, 0.1 * k, 0.0}, torch::kFloat64));
    input.inverse_depth = torch::full({2, 3}, 0.5 + 0.1 * k, torch::kFloat64);
    input.depth_variance = torch::full({2, 3}, 0.04, torch::kFloat64);
    EXPECT_TRUE(buffer->Append(input).ok());
  }
  return *std::move(buffer);
}

TEST(GlobalUpdateTest, KeepsWorldPointsWhenTheScaleMovesIntoTheDepths) {
  KeyframeBuffer buffer = MakeBuffer(3);
  // A Sim(3) result for keyframe 1: the camera moved and its map is twice as large.
  const Sim3d optimised(So3d::Exp(Eigen::Vector3d(0.0, 0.3, 0.1)), Eigen::Vector3d(1.0, -0.5, 0.2), 2.0);
  auto update = MakeGlobalUpdate({buffer.ids()[1]}, {optimised}, 0, 1);
  ASSERT_TRUE(update.ok()) << update.status();
  ASSERT_EQ(update->corrections.size(), 1u);
  EXPECT_DOUBLE_EQ(update->corrections[0].depth_scale, 2.0);

  // The point the Sim(3) pose puts at pixel (1, 1) with the old inverse depth...
  const double old_disp = buffer.inverse_depths()[1][1][1].item<double>();
  const Eigen::Vector3d ray(0.3, -0.2, 1.0);
  const Eigen::Vector3d expected = optimised * (ray / old_disp);
  ASSERT_TRUE(ApplyGlobalUpdate(*update, &buffer).ok());
  // ... is where the new rigid pose puts it with the new inverse depth.
  const double new_disp = buffer.inverse_depths()[1][1][1].item<double>();
  const Se3d pose = *buffer.WorldFromCamera(1);
  EXPECT_LT((pose * (ray / new_disp) - expected).norm(), 1e-9);
  EXPECT_NEAR(new_disp, old_disp / 2.0, 1e-12);
  EXPECT_NEAR(buffer.depth_variances()[1][0][0].item<double>(), 0.01, 1e-12);
  // Keyframes without a correction are untouched.
  EXPECT_NEAR(buffer.inverse_depths()[0][0][0].item<double>(), 0.5, 1e-12);
  EXPECT_NEAR(buffer.inverse_depths()[2][0][0].item<double>(), 0.7, 1e-12);
}

TEST(GlobalUpdateTest, RejectsBadUpdatesWithoutTouchingTheBuffer) {
  KeyframeBuffer buffer = MakeBuffer(2);
  EXPECT_FALSE(MakeGlobalUpdate({0, 1}, {Sim3d()}, 0, 1).ok());
  EXPECT_FALSE(MakeGlobalUpdate({0}, {Sim3d()}, 3, 3).ok());
  EXPECT_FALSE(MakeGlobalUpdate({0, 0}, {Sim3d(), Sim3d()}, 0, 1).ok());
  EXPECT_FALSE(MakeGlobalUpdate({0}, {Sim3d(So3d(), Eigen::Vector3d(std::nan(""), 0, 0), 1.0)}, 0, 1).ok());

  // The second correction names a keyframe the buffer does not hold: nothing is applied.
  GlobalUpdate update =
      *MakeGlobalUpdate({buffer.ids()[0], 99}, {Sim3d(So3d(), Eigen::Vector3d(5, 0, 0), 3.0), Sim3d()}, 0, 1);
  const torch::Tensor before = buffer.inverse_depths().clone();
  const absl::Status status = ApplyGlobalUpdate(update, &buffer);
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(std::string(status.message()).find("99"), std::string::npos);
  EXPECT_TRUE(torch::equal(before, buffer.inverse_depths()));
  EXPECT_LT(buffer.WorldFromCamera(0)->translation().norm(), 1e-12);
  update.corrections.resize(1);
  update.corrections[0].depth_scale = -1.0;
  EXPECT_EQ(ApplyGlobalUpdate(update, &buffer).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(ApplyGlobalUpdate(update, nullptr).ok());
}

}  // namespace
}  // namespace hislam
