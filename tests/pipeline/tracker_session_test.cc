// TrackerSession with an external loop-closure backend (the services' path): how backend outputs apply.
#include "common/pipeline/tracker_session.h"

#include <gtest/gtest.h>
#include <torch/cuda.h>
#include <torch/script.h>

#include <cstdio>

#include "common/eval/trajectory_metrics.h"
#include "common/synth/sequence.h"
#include "tests/test_util/scratch_dir.h"
#include "tests/test_util/stub_prior_model.h"
#include "tests/test_util/two_lap_sequence.h"

namespace hislam {
namespace {

std::vector<std::string> DemoConfig() {
  return {std::string(HISLAM_SOURCE_DIR) + "/deploy/config/demo_cpu.yaml"};
}

// A session past its warm-up on the generated room, with the loop closure left to the caller.
std::unique_ptr<TrackerSession> TrackingSession(int* frames_used,
                                                std::shared_ptr<PriorModel> prior_model = nullptr) {
  auto sequence = SyntheticSequence::Create(testing::TwoLapSynthOptions(320, 240, 600));
  EXPECT_TRUE(sequence.ok()) << sequence.status();
  TrackerSessionOptions options;
  options.config_paths = DemoConfig();
  options.config_overrides = "resize_target_area: 19200\n";  // 160 x 120: quick
  options.loop_closure = true;
  options.external_loop_closure = true;
  options.refine = false;
  options.prior_model = std::move(prior_model);
  auto session = TrackerSession::Create(options, (*sequence)->calibration());
  EXPECT_TRUE(session.ok()) << session.status();
  int frame = 0;
  for (; frame < 60 && !(*session)->tracking(); ++frame) {
    auto rendered = (*sequence)->RenderFrame(3 * frame);  // every third: keyframes come sooner
    EXPECT_TRUE(rendered.ok());
    EXPECT_TRUE((*session)->Track(rendered->timestamp_ns, rendered->rgb).ok());
  }
  *frames_used = frame;
  std::printf("tracking after %d frames\n", frame);
  return *std::move(session);
}

std::string SavePriorModule(const std::string& name, const std::string& source) {
  return testing::SaveTorchScriptModule("session_priors", name, source);
}

// The same frames tracked with the frontend (and its loop-closure worker) on a high-priority stream of its
// own and on the thread's current stream, and with the loop-closure worker on a stream of its own beside
// the high-priority one (own_loop_closure_cuda_stream): all must track, with the same accuracy. A missing
// stream guard or ordering (a tensor made on one stream, read on the other without an event, or its memory
// handed out again while the other still reads it) shows up as a corrupt pose or depth.
TEST(TrackerSessionTest, TracksAsWellOnItsHighPriorityCudaStreamAsOnTheCurrentStream) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device";
  auto sequence = SyntheticSequence::Create(testing::TwoLapSynthOptions(320, 240, 600));
  ASSERT_TRUE(sequence.ok()) << sequence.status();
  std::vector<SynthFrame> frames;
  Trajectory ground_truth;
  for (int k = 0; k < 150; ++k) {
    auto rendered = (*sequence)->RenderFrame(2 * k);
    ASSERT_TRUE(rendered.ok()) << rendered.status();
    ground_truth.push_back({rendered->timestamp_ns, rendered->world_from_camera});
    frames.push_back(*std::move(rendered));
  }
  auto run = [&](bool high_priority, bool own_loop_stream) -> double {
    TrackerSessionOptions options;
    options.config_paths = {std::string(HISLAM_SOURCE_DIR) + "/deploy/config/tracker_default.yaml"};
    options.config_overrides = "resize_target_area: 76800\n";  // 320 x 240
    options.device = "cuda";
    options.loop_closure = true;  // the in-process worker, on the session's stream or its own
    options.high_priority_cuda_stream = high_priority;
    options.own_loop_closure_cuda_stream = own_loop_stream;
    auto session = TrackerSession::Create(options, (*sequence)->calibration());
    EXPECT_TRUE(session.ok()) << session.status();
    if (!session.ok()) return -1.0;
    for (const SynthFrame& frame : frames) {
      const absl::StatusOr<FrameTrackResult> result = (*session)->Track(frame.timestamp_ns, frame.rgb);
      EXPECT_TRUE(result.ok()) << result.status();
      if (!result.ok()) return -1.0;
    }
    EXPECT_TRUE((*session)->Finish().ok());
    EXPECT_TRUE((*session)->tracking());
    auto ate = EvaluateTrajectory(ground_truth, (*session)->FullTrajectory());
    EXPECT_TRUE(ate.ok()) << ate.status();
    return ate.ok() ? ate->ate_m.rmse : -1.0;
  };
  const double current = run(false, false);
  const double high = run(true, false);
  const double own_loop = run(true, true);
  const double current_own_loop = run(false, true);  // the frontend on the thread's stream, the worker not
  std::printf(
      "ATE current stream %.4f m, high-priority stream %.4f m, loop closure on its own stream %.4f m (beside "
      "the current stream %.4f m)\n",
      current, high, own_loop, current_own_loop);
  ASSERT_GE(current, 0.0);
  ASSERT_GE(high, 0.0);
  ASSERT_GE(own_loop, 0.0);
  ASSERT_GE(current_own_loop, 0.0);
  // Measured on an H100: 3.6 cm on both streams (half a lap, every second frame at 320 x 240). Run-to-run
  // noise on a GPU (atomic sums) is a few millimetres; a corrupted state is decimetres.
  EXPECT_LT(current, 0.08);
  EXPECT_LT(high, 0.08);
  EXPECT_NEAR(high, current, 0.01);
  EXPECT_LT(own_loop, 0.08);
  EXPECT_NEAR(own_loop, high, 0.01);
  EXPECT_LT(current_own_loop, 0.08);
  EXPECT_NEAR(current_own_loop, current, 0.01);
}

TEST(TrackerSessionTest, DropsABackendCorrectionComputedBeforeTheLastOneApplied) {
  int frames = 0;
  std::unique_ptr<TrackerSession> session = TrackingSession(&frames);
  ASSERT_TRUE(session->tracking()) << "no tracking after " << frames << " frames";
  auto snapshot = session->MakeBackendSnapshot(/*with_edges=*/false, /*final=*/false, {});
  ASSERT_TRUE(snapshot.ok()) << snapshot.status();
  ASSERT_FALSE(snapshot->ids.empty());
  const Trajectory before = session->KeyframeTrajectory();

  // A PGBA answer for this snapshot: every keyframe moved 1 m along x.
  BackendOutput output;
  output.pgba = BackendPgba();
  output.pgba->seconds = 0.25;
  output.snapshot_correction_version = snapshot->correction_version;
  output.correction_ids = snapshot->ids;
  output.corrections.assign(snapshot->ids.size(), Sim3d(So3d(), Eigen::Vector3d(1.0, 0.0, 0.0), 1.0));
  ASSERT_TRUE(session->ApplyBackendOutput(output).ok());
  const Trajectory after = session->KeyframeTrajectory();
  ASSERT_EQ(after.size(), before.size());
  for (size_t k = 0; k < after.size(); ++k) {
    EXPECT_NEAR((after[k].world_from_camera.translation() - before[k].world_from_camera.translation() -
                 Eigen::Vector3d(1.0, 0.0, 0.0))
                    .norm(),
                0.0, 1e-4);
  }
  EXPECT_EQ(session->stats().pgba_runs, 1);

  // The same answer again (a snapshot taken before the first was applied): applying it would move the
  // keyframes a second metre, so it is dropped and counted.
  ASSERT_TRUE(session->ApplyBackendOutput(output).ok());
  const Trajectory unchanged = session->KeyframeTrajectory();
  for (size_t k = 0; k < after.size(); ++k) {
    EXPECT_NEAR(
        (unchanged[k].world_from_camera.translation() - after[k].world_from_camera.translation()).norm(), 0.0,
        1e-9);
  }
  EXPECT_EQ(session->stats().pgba_runs, 1);
  EXPECT_EQ(session->stats().stale_corrections, 1);

  // A snapshot taken after the correction is current again.
  auto fresh = session->MakeBackendSnapshot(false, false, {});
  ASSERT_TRUE(fresh.ok());
  EXPECT_EQ(fresh->correction_version, snapshot->correction_version + 1);
}

// The services' prior path: one TorchScript network loaded for the sessions (here a stub written with
// torch::jit, depth 2 + mean grey, normals facing the camera) gives every keyframe the mapper receives a
// depth prior on the depth grid, a normal prior per pixel and, once tracking, the JDSA's alignment.
TEST(TrackerSessionTest, AttachesModelPriorsToEveryKeyframeStateForTheMapper) {
  const std::string path = SavePriorModule("stub.pt", testing::kStubPriorModelSource);
  EXPECT_TRUE(absl::IsNotFound(LoadSessionPriorModel(path + ".missing", DemoConfig(), "cpu").status()));
  absl::StatusOr<std::shared_ptr<PriorModel>> model = LoadSessionPriorModel(path, DemoConfig(), "cpu");
  ASSERT_TRUE(model.ok()) << model.status();

  int frames = 0;
  std::unique_ptr<TrackerSession> session = TrackingSession(&frames, *model);
  ASSERT_TRUE(session->tracking()) << "no tracking after " << frames << " frames";
  const std::vector<MapUpdate> updates = session->TakeMapUpdates();
  ASSERT_FALSE(updates.empty());
  const std::vector<KeyframeState>& states = updates.back().states;
  ASSERT_GE(states.size(), 2u);
  for (const KeyframeState& state : states) {
    ASSERT_TRUE(state.inverse_depth_prior.has_value()) << "keyframe " << state.id;
    ASSERT_TRUE(state.normal_prior.has_value()) << "keyframe " << state.id;
    EXPECT_EQ(state.inverse_depth_prior->size(), state.inverse_depth.size());
    EXPECT_EQ(state.normal_prior->size(),
              static_cast<size_t>(3 * state.calibration.width * state.calibration.height));
    EXPECT_FALSE(state.prior_alignment.empty()) << "keyframe " << state.id;
    // Normals facing the camera: (0, 0, -1) in the camera frame.
    EXPECT_NEAR((*state.normal_prior)[2], -1.0f, 1e-4f);
  }
  EXPECT_GE(session->stats().frontend.keyframes_with_depth_prior, static_cast<int64_t>(states.size()));
  EXPECT_EQ(session->stats().frontend.prior_failures, 0) << session->stats().frontend.last_prior_error;
}

// A network that answers nonsense fails per keyframe: the session goes on without priors and says so.
TEST(TrackerSessionTest, KeepsTrackingWithoutPriorsWhenTheModelFails) {
  const std::string path = SavePriorModule("broken.pt", R"JIT(
def forward(self, x):
    return 3
)JIT");
  absl::StatusOr<std::shared_ptr<PriorModel>> model = LoadSessionPriorModel(path, DemoConfig(), "cpu");
  ASSERT_TRUE(model.ok()) << model.status();
  int frames = 0;
  std::unique_ptr<TrackerSession> session = TrackingSession(&frames, *model);
  ASSERT_TRUE(session->tracking()) << "no tracking after " << frames << " frames";
  const std::vector<MapUpdate> updates = session->TakeMapUpdates();
  ASSERT_FALSE(updates.empty());
  for (const KeyframeState& state : updates.back().states) {
    EXPECT_FALSE(state.inverse_depth_prior.has_value()) << "keyframe " << state.id;
  }
  EXPECT_GE(session->stats().frontend.prior_failures, 2);
  EXPECT_EQ(session->stats().frontend.keyframes_with_depth_prior, 0);
  EXPECT_NE(session->stats().frontend.last_prior_error.find("prior"), std::string::npos)
      << session->stats().frontend.last_prior_error;
}

// One prior network serves all sessions with the server's input settings: a session that asks for its own
// is refused instead of silently getting the server's.
TEST(TrackerSessionTest, RefusesPriorModelSettingsInASessionConfig) {
  auto sequence = SyntheticSequence::Create(testing::TwoLapSynthOptions(320, 240, 10));
  ASSERT_TRUE(sequence.ok()) << sequence.status();
  TrackerSessionOptions options;
  options.config_paths = DemoConfig();
  options.config_overrides = "resize_target_area: 19200\nprior_model_input_width: 256\n";
  absl::StatusOr<std::unique_ptr<TrackerSession>> session =
      TrackerSession::Create(options, (*sequence)->calibration());
  ASSERT_TRUE(absl::IsInvalidArgument(session.status())) << session.status();
  EXPECT_NE(session.status().message().find("prior_model_"), std::string::npos) << session.status();
  // Restating the server's own value changes nothing and is accepted.
  options.config_overrides = "resize_target_area: 19200\nprior_model_input_width: 384\n";
  EXPECT_TRUE(TrackerSession::Create(options, (*sequence)->calibration()).ok());
}

}  // namespace
}  // namespace hislam
