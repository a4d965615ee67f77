// Loop verification on rendered images: a true revisit of a two-lap path is accepted, a pair whose poses
// claim overlap but whose images show different places is rejected.
#include "common/backend/loop_verification.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <vector>

#include "common/camera/projection_tensor.h"
#include "common/geometry/lie_tensor.h"
#include "common/synth/sequence.h"
#include "common/tracking/correlation_matcher.h"
#include "tests/test_util/synth_inverse_depth.h"
#include "tests/test_util/two_lap_sequence.h"

namespace hislam {
namespace {

constexpr int kWidth = 256, kHeight = 192, kH8 = kHeight / 8, kW8 = kWidth / 8;

struct Views {
  std::vector<FrameFeatures> features;
  torch::Tensor poses;  // camera_from_world [N, 7]
  torch::Tensor disps;  // [N, h, w] ground-truth inverse depth
  torch::Tensor intrinsics8;
};

// Ground-truth poses and 1/8 inverse depths (ray through each 1/8 pixel's full-resolution centre) of the
// given frames of a two-lap generated sequence (200 frames: frame k and k + 100 are one lap apart).
Views RenderViews(const std::vector<int>& frames, DenseMatcher& matcher) {
  const SynthOptions synth = testing::TwoLapSynthOptions(kWidth, kHeight, 200);
  auto sequence = SyntheticSequence::Create(synth);
  EXPECT_TRUE(sequence.ok()) << sequence.status();
  const PinholeIntrinsics& k = (*sequence)->calibration().intrinsics;
  Views views;
  views.intrinsics8 = IntrinsicsTensor(ScaleIntrinsics(k, 1.0 / 8, 1.0 / 8), torch::kCPU, torch::kFloat64);
  const int64_t n = static_cast<int64_t>(frames.size());
  views.disps = torch::zeros({n, kH8, kW8}, torch::kFloat64);
  std::vector<Se3d> camera_from_world;
  for (int64_t a = 0; a < n; ++a) {
    auto frame = (*sequence)->RenderFrame(frames[a]);
    EXPECT_TRUE(frame.ok());
    camera_from_world.push_back(frame->world_from_camera.Inverse());
    const torch::Tensor image =
        torch::from_blob(frame->rgb.pixels.data(), {kHeight, kWidth, 3}, torch::kByte).permute({2, 0, 1});
    auto f = matcher.ComputeFeatures(image.contiguous());
    EXPECT_TRUE(f.ok());
    views.features.push_back(*std::move(f));
    views.disps[a].copy_(testing::GroundTruthInverseDepth8(**sequence, frame->world_from_camera, kH8, kW8));
  }
  views.poses = lie::Se3ToTensor(camera_from_world, torch::kFloat64);
  return views;
}

TEST(LoopVerificationTest, AcceptsARevisitAndRejectsImagesOfAnotherPlace) {
  auto matcher = CorrelationMatcher::Create(CorrelationMatcherOptions());
  ASSERT_TRUE(matcher.ok());
  // Keyframes 0-1: frames 30 and 130 (one lap apart, the same place); 2: frame 80 (the other side of the
  // room).
  Views views = RenderViews({30, 130, 80}, **matcher);
  std::vector<const FrameFeatures*> table = {&views.features[0], &views.features[1], &views.features[2]};
  const std::vector<LoopCandidate> candidates = {{1, 0, 0.0, 0.0}};
  auto revisit =
      VerifyLoopCandidates(**matcher, table, views.poses, views.disps, views.intrinsics8, candidates);
  ASSERT_TRUE(revisit.ok()) << revisit.status();
  ASSERT_EQ(revisit->size(), 1u);
  const VerifiedLoop& good = revisit->front();
  EXPECT_TRUE(good.accepted) << good.forward_mean_weight << " " << good.backward_mean_weight;
  ASSERT_TRUE(good.forward.targets.defined());
  EXPECT_EQ(good.forward.targets.sizes(), (c10::IntArrayRef{kH8, kW8, 2}));
  EXPECT_EQ(good.backward.weights.sizes(), (c10::IntArrayRef{kH8, kW8, 2}));

  // The same poses and depths (they claim the revisit), but keyframe 0's features are those of frame 80: a
  // false loop that the geometry alone would accept.
  table[0] = &views.features[2];
  auto wrong =
      VerifyLoopCandidates(**matcher, table, views.poses, views.disps, views.intrinsics8, candidates);
  ASSERT_TRUE(wrong.ok()) << wrong.status();
  const VerifiedLoop& bad = wrong->front();
  EXPECT_FALSE(bad.accepted) << bad.forward_mean_weight << " " << bad.backward_mean_weight;
  std::printf("mean weights: revisit %.3f / %.3f, other place %.3f / %.3f\n", good.forward_mean_weight,
              good.backward_mean_weight, bad.forward_mean_weight, bad.backward_mean_weight);

  // Bad input.
  EXPECT_FALSE(
      VerifyLoopCandidates(**matcher, table, views.poses, views.disps, views.intrinsics8, {{1, 5, 0, 0}})
          .ok());
  LoopVerificationOptions options;
  options.min_mean_weight = 2.0;
  EXPECT_FALSE(
      VerifyLoopCandidates(**matcher, table, views.poses, views.disps, views.intrinsics8, candidates, options)
          .ok());
}

}  // namespace
}  // namespace hislam
