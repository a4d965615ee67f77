// The loop-closure backend on rendered keyframes of a two-lap path: the second lap's estimate carries a
// Sim(3) drift; the backend must find the revisits, and only those, and its correction must bring the
// second lap back.
#include "common/backend/loop_closure.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "common/backend/loop_closure_worker.h"
#include "common/camera/projection_tensor.h"
#include "common/geometry/lie_tensor.h"
#include "common/synth/sequence.h"
#include "common/tracking/correlation_matcher.h"
#include "common/tracking/reprojection.h"
#include "tests/test_util/synth_inverse_depth.h"
#include "tests/test_util/two_lap_sequence.h"

namespace hislam {
namespace {

constexpr int kWidth = 256, kHeight = 192, kH8 = kHeight / 8, kW8 = kWidth / 8;
constexpr int kLapFrames = 100, kStep = 5, kPerLap = kLapFrames / kStep;

struct Scene {
  FrontendSnapshot snapshot;
  std::vector<Se3d> truth;  // world_from_camera of the keyframes
};

// Keyframes every kStep frames of a two-lap sequence (keyframe k and k + kPerLap show the same place). The
// estimate of keyframe k is D_k T_k with D_k = Exp(max(0, k - kPerLap) / kPerLap * drift) (rigid part, depths
// times its scale); the chain edges (k, k +- 1) carry the exact correspondences, as the frontend would have
// measured them, and so does the edge set of the snapshot.
Scene MakeScene(const Eigen::Matrix<double, 7, 1>& drift, int num_keyframes) {
  const SynthOptions synth = testing::TwoLapSynthOptions(kWidth, kHeight, 2 * kLapFrames);
  auto sequence = SyntheticSequence::Create(synth);
  EXPECT_TRUE(sequence.ok()) << sequence.status();
  auto matcher = CorrelationMatcher::Create(CorrelationMatcherOptions());
  EXPECT_TRUE(matcher.ok());
  const PinholeIntrinsics& k = (*sequence)->calibration().intrinsics;
  Scene scene;
  FrontendSnapshot& s = scene.snapshot;
  s.intrinsics8 = IntrinsicsTensor(ScaleIntrinsics(k, 1.0 / 8, 1.0 / 8), torch::kCPU, torch::kFloat32);
  std::vector<Se3d> estimate;
  std::vector<torch::Tensor> true_disps, disps;
  for (int a = 0; a < num_keyframes; ++a) {
    auto frame = (*sequence)->RenderFrame(a * kStep);
    EXPECT_TRUE(frame.ok());
    scene.truth.push_back(frame->world_from_camera);
    const double progress = std::max(0, a - kPerLap) / static_cast<double>(kPerLap);
    const Sim3d drifted = Sim3d::Exp(progress * drift) * Sim3d(frame->world_from_camera);
    estimate.push_back(drifted.ToSe3().Inverse());
    const torch::Tensor disp =
        testing::GroundTruthInverseDepth8(**sequence, frame->world_from_camera, kH8, kW8);
    true_disps.push_back(disp);
    disps.push_back(disp / drifted.scale());
    const torch::Tensor image =
        torch::from_blob(frame->rgb.pixels.data(), {kHeight, kWidth, 3}, torch::kByte).permute({2, 0, 1});
    auto f = (*matcher)->ComputeFeatures(image.contiguous());
    EXPECT_TRUE(f.ok());
    s.features.push_back(*std::move(f));
    s.ids.push_back(a);
    s.timestamps_ns.push_back(frame->timestamp_ns);
  }
  s.camera_from_world = lie::Se3ToTensor(estimate, torch::kFloat32);
  s.inverse_depths = torch::stack(disps).to(torch::kFloat32);
  std::vector<Se3d> truth_camera_from_world;
  for (const Se3d& t : scene.truth) truth_camera_from_world.push_back(t.Inverse());
  for (int a = 0; a + 1 < num_keyframes; ++a) {
    s.edge_ii.insert(s.edge_ii.end(), {a, a + 1});
    s.edge_jj.insert(s.edge_jj.end(), {a + 1, a});
  }
  const auto longs = torch::TensorOptions().dtype(torch::kInt64);
  auto coords = ReprojectEdges(lie::Se3ToTensor(truth_camera_from_world, torch::kFloat32),
                               torch::stack(true_disps).to(torch::kFloat32), s.intrinsics8,
                               torch::tensor(s.edge_ii, longs), torch::tensor(s.edge_jj, longs));
  EXPECT_TRUE(coords.ok());
  s.edge_targets = *coords;
  const torch::Tensor inside = (coords->select(-1, 0) > -0.5) & (coords->select(-1, 0) < kW8 - 0.5) &
                               (coords->select(-1, 1) > -0.5) & (coords->select(-1, 1) < kH8 - 0.5);
  s.edge_weights = inside.unsqueeze(-1).expand({-1, -1, -1, 2}).to(torch::kFloat32).contiguous();
  return scene;
}

LoopClosureOptions TestOptions() {
  LoopClosureOptions options;
  // 40 keyframes instead of hundreds: a lap is 20 keyframes.
  options.detection.min_keyframes = 25;
  options.detection.min_index_gap = 15;
  return options;
}

double MaxSecondLapError(const Scene& scene, const std::vector<Se3d>& camera_from_world) {
  double worst = 0.0;
  for (size_t a = kPerLap; a < scene.truth.size(); ++a) {
    worst =
        std::max(worst, (camera_from_world[a].Inverse().translation() - scene.truth[a].translation()).norm());
  }
  return worst;
}

TEST(LoopClosureTest, FindsTheRevisitsAndCorrectsTheDrift) {
  Eigen::Matrix<double, 7, 1> drift;
  drift << 0.06, -0.04, 0.02, 0.0, 0.0, 0.03, std::log(1.05);  // up to 7 cm, 1.7 degrees, 5 % scale
  Scene scene = MakeScene(drift, 2 * kPerLap);
  auto matcher = CorrelationMatcher::Create(CorrelationMatcherOptions());
  ASSERT_TRUE(matcher.ok());
  auto closure = LoopClosure::Create(TestOptions(), *std::move(matcher));
  ASSERT_TRUE(closure.ok()) << closure.status();
  auto output = (*closure)->Process(scene.snapshot, /*final=*/true);
  ASSERT_TRUE(output.ok()) << output.status();
  EXPECT_EQ(output->queries, 2 * kPerLap);
  ASSERT_FALSE(output->accepted.empty());
  for (const LoopEvent& e : output->accepted) {
    // A true revisit: one lap apart, give or take the suppression of neighbours.
    EXPECT_LE(std::abs(e.query_id - e.match_id - kPerLap), 2) << e.query_id << " -> " << e.match_id;
  }
  ASSERT_TRUE(output->pgba.has_value());
  EXPECT_LT(output->pgba->reprojection_cost_after, output->pgba->reprojection_cost_before);
  ASSERT_EQ(output->correction_ids.size(), scene.truth.size());

  auto before = lie::Se3FromTensor(scene.snapshot.camera_from_world);
  ASSERT_TRUE(before.ok());
  std::vector<Se3d> after;
  for (size_t a = 0; a < before->size(); ++a) {
    after.push_back((output->corrections[a] * Sim3d((*before)[a].Inverse())).ToSe3().Inverse());
  }
  const double drifted = MaxSecondLapError(scene, *before), corrected = MaxSecondLapError(scene, after);
  std::printf(
      "loop closure: %zu loops accepted of %lld candidates, second lap max error %.4f m -> %.4f m, "
      "PGBA %.3f s\n",
      output->accepted.size(), static_cast<long long>(output->candidates), drifted, corrected,
      output->pgba->seconds);
  EXPECT_GT(drifted, 0.05);
  EXPECT_LT(corrected, 0.3 * drifted);

  // Searched keyframes are not searched again, and without new loops no PGBA runs.
  auto again = (*closure)->Process(scene.snapshot, /*final=*/true);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->queries, 0);
  EXPECT_FALSE(again->pgba.has_value());
}

TEST(LoopClosureTest, AcceptsNoLoopWithoutARevisit) {
  // Three quarters of a lap never come back to a place; searched with small gaps so that there are pairs to
  // consider at all.
  Scene scene = MakeScene(Eigen::Matrix<double, 7, 1>::Zero(), 3 * kPerLap / 4);
  LoopClosureOptions options = TestOptions();
  options.detection.min_keyframes = 8;
  options.detection.min_index_gap = 4;
  auto matcher = CorrelationMatcher::Create(CorrelationMatcherOptions());
  ASSERT_TRUE(matcher.ok());
  auto closure = LoopClosure::Create(options, *std::move(matcher));
  ASSERT_TRUE(closure.ok());
  auto output = (*closure)->Process(scene.snapshot, /*final=*/true);
  ASSERT_TRUE(output.ok()) << output.status();
  std::printf("no revisit: %lld candidates, %zu accepted\n", static_cast<long long>(output->candidates),
              output->accepted.size());
  EXPECT_TRUE(output->accepted.empty());
  EXPECT_FALSE(output->pgba.has_value());
  EXPECT_TRUE(output->corrections.empty());
}

TEST(LoopClosureWorkerTest, ProcessesSnapshotsInItsOwnThread) {
  Scene scene = MakeScene(Eigen::Matrix<double, 7, 1>::Zero(), 6);
  auto matcher = CorrelationMatcher::Create(CorrelationMatcherOptions());
  ASSERT_TRUE(matcher.ok());
  auto closure = LoopClosure::Create(TestOptions(), *std::move(matcher));
  ASSERT_TRUE(closure.ok());
  LoopClosureWorker worker(*std::move(closure));
  EXPECT_FALSE(worker.wants_edges());
  ASSERT_TRUE(worker.Submit(scene.snapshot, /*final=*/true).ok());
  worker.WaitIdle();
  EXPECT_TRUE(worker.busy());  // until its output is taken
  auto outputs = worker.TakeOutputs();
  EXPECT_FALSE(worker.busy());
  ASSERT_EQ(outputs.size(), 1u);
  ASSERT_TRUE(outputs[0].ok()) << outputs[0].status();
  EXPECT_EQ(outputs[0]->queries, 6);
  EXPECT_TRUE(worker.TakeOutputs().empty());
  // A broken snapshot comes back as an error, and the worker goes on.
  FrontendSnapshot broken = scene.snapshot;
  broken.features.pop_back();
  ASSERT_TRUE(worker.Submit(broken).ok());
  worker.WaitIdle();
  outputs = worker.TakeOutputs();
  ASSERT_EQ(outputs.size(), 1u);
  EXPECT_EQ(outputs[0].status().code(), absl::StatusCode::kInvalidArgument);
  ASSERT_TRUE(worker.Submit(scene.snapshot).ok());  // still pending or running at destruction: finished
}

TEST(LoopClosureWorkerTest, AppliesAnOutputAtTheConfiguredKeyframeAfterItsSnapshot) {
  Scene scene = MakeScene(Eigen::Matrix<double, 7, 1>::Zero(), 6);
  auto matcher = CorrelationMatcher::Create(CorrelationMatcherOptions());
  ASSERT_TRUE(matcher.ok());
  auto closure = LoopClosure::Create(TestOptions(), *std::move(matcher));
  ASSERT_TRUE(closure.ok());
  LoopClosureWorkerOptions options;
  options.apply_after_keyframes = 3;
  LoopClosureWorker worker(*std::move(closure), options);
  EXPECT_TRUE(worker.OnKeyframe().empty());  // nothing submitted
  ASSERT_TRUE(worker.Submit(scene.snapshot, /*final=*/true).ok());
  worker.WaitIdle();  // done, yet held back until the third keyframe after the snapshot
  EXPECT_TRUE(worker.busy());
  EXPECT_TRUE(worker.OnFrame().empty());  // frames between keyframes never apply it
  EXPECT_EQ(worker.Submit(scene.snapshot).code(), absl::StatusCode::kUnavailable);
  EXPECT_TRUE(worker.OnKeyframe().empty());
  EXPECT_TRUE(worker.OnKeyframe().empty());
  auto outputs = worker.OnKeyframe();
  ASSERT_EQ(outputs.size(), 1u);
  ASSERT_TRUE(outputs[0].ok()) << outputs[0].status();
  EXPECT_EQ(outputs[0]->queries, 6);
  EXPECT_FALSE(worker.busy());
  EXPECT_GE(worker.waited_seconds(), 0.0);
  // Due at once: the keyframe right after the snapshot waits for the output.
  auto matcher2 = CorrelationMatcher::Create(CorrelationMatcherOptions());
  ASSERT_TRUE(matcher2.ok());
  auto closure2 = LoopClosure::Create(TestOptions(), *std::move(matcher2));
  ASSERT_TRUE(closure2.ok());
  options.apply_after_keyframes = 1;
  LoopClosureWorker eager(*std::move(closure2), options);
  ASSERT_TRUE(eager.Submit(scene.snapshot, /*final=*/true).ok());
  outputs = eager.OnKeyframe();
  ASSERT_EQ(outputs.size(), 1u);
  EXPECT_TRUE(outputs[0].ok());
  EXPECT_FALSE(eager.busy());
}

}  // namespace
}  // namespace hislam
