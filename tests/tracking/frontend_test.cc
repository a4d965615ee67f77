#include "common/tracking/frontend.h"

#include <gtest/gtest.h>
#include <torch/cuda.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <random>
#include <vector>

#include "common/eval/trajectory_metrics.h"
#include "common/priors/ground_truth_priors.h"
#include "common/synth/sequence.h"
#include "common/tracking/keyframe_depth_evaluation.h"
#include "common/tracking/motion_filter.h"

namespace hislam {
namespace {

constexpr int kWidth = 256;
constexpr int kHeight = 192;

bool Finite(const Se3d& pose) { return pose.AllFinite(); }

// A short arc (the first frames of a one-loop path around the room) with plenty of texture.
std::unique_ptr<SyntheticSequence> MakeSequence(int loop_frames) {
  SynthOptions options;
  options.seed = 7;
  options.num_frames = loop_frames;
  options.camera.width = kWidth;
  options.camera.height = kHeight;
  options.scene.texel_size_m = 0.01;
  options.scene.textureless_fraction = 0.0;
  auto sequence = SyntheticSequence::Create(options);
  EXPECT_TRUE(sequence.ok()) << sequence.status();
  return sequence.ok() ? std::move(*sequence) : nullptr;
}

// Options for the 2-core CI: fewer update steps, edges and a smaller window than DROID's defaults.
FrontendOptions FastOptions() {
  FrontendOptions options;
  options.warmup_keyframes = 6;
  options.init_iterations = 4;
  options.iterations = 2;
  options.graph.window_size = 10;
  options.graph.max_factors = 16;
  return options;
}

CameraCalibration Calibration() {
  CameraCalibration calibration;
  calibration.width = kWidth;
  calibration.height = kHeight;
  calibration.intrinsics = {200.0, 200.0, 127.5, 95.5};
  return calibration;
}

TEST(MotionFilterTest, FlagsMovingFrameAndNotRepeatedOrBlackFrame) {
  auto sequence = MakeSequence(300);
  ASSERT_NE(sequence, nullptr);
  auto matcher = CorrelationMatcher::Create(CorrelationMatcherOptions());
  ASSERT_TRUE(matcher.ok());
  auto filter = MotionFilter::Create(MotionFilterOptions(), matcher->get());
  ASSERT_TRUE(filter.ok()) << filter.status();
  auto to_tensor = [](const RgbImage& image) {
    return torch::from_blob(const_cast<uint8_t*>(image.pixels.data()), {image.height, image.width, 3},
                            torch::kUInt8)
        .permute({2, 0, 1})
        .contiguous();
  };
  auto f0 = sequence->RenderFrame(0);
  auto f8 = sequence->RenderFrame(8);
  ASSERT_TRUE(f0.ok() && f8.ok());
  auto first = filter->Check(to_tensor(f0->rgb), nullptr);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_TRUE(first->is_candidate);
  auto same = filter->Check(to_tensor(f0->rgb), &first->features);
  ASSERT_TRUE(same.ok()) << same.status();
  EXPECT_LT(same->mean_flow, 0.1);
  EXPECT_FALSE(same->is_candidate);
  auto moved = filter->Check(to_tensor(f8->rgb), &first->features);
  ASSERT_TRUE(moved.ok()) << moved.status();
  EXPECT_GT(moved->mean_flow, same->mean_flow + 0.5);
  RgbImage black(kWidth, kHeight);
  auto dark = filter->Check(to_tensor(black), &first->features);
  ASSERT_TRUE(dark.ok()) << dark.status();
  EXPECT_TRUE(std::isfinite(dark->mean_flow));
  EXPECT_FALSE(dark->is_candidate);

  MotionFilterOptions bad;
  bad.flow_threshold = -1.0;
  EXPECT_FALSE(bad.Validate().ok());
}

TEST(FrontendTest, RejectsBadOptionsCalibrationAndImages) {
  FrontendOptions options;
  options.warmup_keyframes = 1;
  EXPECT_FALSE(Frontend::Create(options, Calibration()).ok());
  options = FrontendOptions();
  options.iterations = 0;
  EXPECT_FALSE(options.Validate().ok());
  options = FrontendOptions();
  options.global_ba_steps = -1;
  EXPECT_FALSE(options.Validate().ok());
  options = FrontendOptions();
  options.final_keyframe_flow = std::nan("");
  EXPECT_FALSE(options.Validate().ok());
  options = FrontendOptions();
  options.two_view.min_correspondences = 4;
  EXPECT_FALSE(options.Validate().ok());
  for (const int keyframes : {1, 9}) {
    options = FrontendOptions();
    options.refine_keyframes = keyframes;
    EXPECT_FALSE(options.Validate().ok()) << keyframes;
  }
  CameraCalibration odd = Calibration();
  odd.width = 250;
  EXPECT_FALSE(Frontend::Create(FrontendOptions(), odd).ok());
  auto frontend = Frontend::Create(FrontendOptions(), Calibration());
  ASSERT_TRUE(frontend.ok()) << frontend.status();
  EXPECT_FALSE((*frontend)->Track(0, RgbImage(kWidth + 8, kHeight)).ok());
  EXPECT_TRUE((*frontend)->Track(0, RgbImage(kWidth, kHeight)).ok());
  EXPECT_FALSE((*frontend)->Track(0, RgbImage(kWidth, kHeight)).ok());  // timestamp not increasing
}

TEST(FrontendTest, TracksShortSyntheticArcWithSmallAte) {
  constexpr int kLoopFrames = 300;  // one loop around the room; we track its first kFrames frames
  constexpr int kFrames = 60;
  auto sequence = MakeSequence(kLoopFrames);
  ASSERT_NE(sequence, nullptr);
  auto frontend = Frontend::Create(FastOptions(), sequence->calibration());
  ASSERT_TRUE(frontend.ok()) << frontend.status();
  Trajectory reference;
  std::vector<RgbImage> images;
  double length = 0.0;
  for (int i = 0; i < kFrames; ++i) {
    auto frame = sequence->RenderFrame(i);
    ASSERT_TRUE(frame.ok()) << frame.status();
    images.push_back(frame->rgb);
    auto result = (*frontend)->Track(frame->timestamp_ns, frame->rgb);
    ASSERT_TRUE(result.ok()) << "frame " << i << ": " << result.status();
    EXPECT_EQ(result->frame_index, i);
    EXPECT_TRUE(Finite(result->world_from_camera)) << "frame " << i;
    if (!reference.empty()) {
      length +=
          (frame->world_from_camera.translation() - reference.back().world_from_camera.translation()).norm();
    }
    reference.push_back({frame->timestamp_ns, frame->world_from_camera});
  }
  EXPECT_EQ((*frontend)->state(), TrackingState::kTracking);
  auto online = EvaluateTrajectory(reference, (*frontend)->FullTrajectory());
  ASSERT_TRUE(online.ok()) << online.status();
  // End of the sequence (last frame promoted if it moved, global BA), then the second pass: every frame
  // tracked again against the final keyframes around it.
  ASSERT_TRUE((*frontend)->Finish(&images.back()).ok());
  for (int i = 0; i < kFrames; ++i) {
    ASSERT_TRUE((*frontend)->RefineFramePose(reference[i].timestamp_ns, images[i]).ok()) << "frame " << i;
  }
  EXPECT_EQ((*frontend)->RefineFramePose(reference.back().timestamp_ns + 1, images[0]).code(),
            absl::StatusCode::kNotFound);
  EXPECT_FALSE((*frontend)->RefineFramePose(reference[0].timestamp_ns, RgbImage(8, 8)).ok());
  const Trajectory full = (*frontend)->FullTrajectory();
  ASSERT_EQ(static_cast<int>(full.size()), kFrames);
  for (const StampedPose& pose : full) EXPECT_TRUE(Finite(pose.world_from_camera));
  // Every keyframe has been optimised, so it carries a finite, positive inverse-depth variance; textured
  // pixels are more certain than the median pixel of the worst keyframe is uncertain.
  const torch::Tensor variances = (*frontend)->buffer().depth_variances();
  EXPECT_TRUE(torch::isfinite(variances).all().item<bool>());
  EXPECT_TRUE((variances > 0).all().item<bool>());
  const int64_t keyframes = (*frontend)->num_keyframes();
  EXPECT_GE(keyframes, 6);
  EXPECT_LE(keyframes, kFrames / 2);

  auto evaluation = EvaluateTrajectory(reference, full);
  ASSERT_TRUE(evaluation.ok()) << evaluation.status();
  auto kf_evaluation = EvaluateTrajectory(reference, (*frontend)->KeyframeTrajectory());
  ASSERT_TRUE(kf_evaluation.ok()) << kf_evaluation.status();
  const FrontendStats& stats = (*frontend)->stats();
  std::printf(
      "frontend: %d frames, path %.3f m, keyframes %lld (added %lld, removed %lld), ATE rmse full %.4f m "
      "(online %.4f m), keyframes %.4f m, scale %.3f; ms: motion filter %.0f, matcher %.0f (%lld edges), BA "
      "%.0f, total %.0f\n",
      kFrames, length, static_cast<long long>(keyframes), static_cast<long long>(stats.keyframes_added),
      static_cast<long long>(stats.keyframes_removed), evaluation->ate_m.rmse, online->ate_m.rmse,
      kf_evaluation->ate_m.rmse, evaluation->scale(), stats.motion_filter_ms, stats.matcher_ms,
      static_cast<long long>(stats.matched_edges), stats.ba_ms, stats.total_ms);
  // The bound for a short sequence of the own generator: 2 cm (measured: see the printed line and
  // the closing note of the tracker issue).
  EXPECT_LT(evaluation->ate_m.rmse, 0.02);
  EXPECT_LT(kf_evaluation->ate_m.rmse, 0.02);
  // The arc translates while it turns: the warm-up must have found its two-view start.
  EXPECT_TRUE(stats.two_view_init_used) << stats.two_view_init_message;
}

TEST(FrontendTest, FinishInitialisesAClipShorterThanTheWarmUp) {
  auto sequence = MakeSequence(300);
  ASSERT_NE(sequence, nullptr);
  FrontendOptions options = FastOptions();
  options.warmup_keyframes = 12;  // more keyframes than the clip yields
  auto frontend = Frontend::Create(options, sequence->calibration());
  ASSERT_TRUE(frontend.ok()) << frontend.status();
  Trajectory reference;
  RgbImage last;
  for (int i = 0; i < 24; ++i) {
    auto frame = sequence->RenderFrame(i);
    ASSERT_TRUE(frame.ok()) << frame.status();
    ASSERT_TRUE((*frontend)->Track(frame->timestamp_ns, frame->rgb).ok()) << "frame " << i;
    reference.push_back({frame->timestamp_ns, frame->world_from_camera});
    last = frame->rgb;
  }
  ASSERT_EQ((*frontend)->state(), TrackingState::kInitializing);
  ASSERT_GE((*frontend)->num_keyframes(), 3);
  ASSERT_TRUE((*frontend)->Finish(&last).ok());
  EXPECT_EQ((*frontend)->state(), TrackingState::kTracking);
  auto evaluation = EvaluateTrajectory(reference, (*frontend)->KeyframeTrajectory());
  ASSERT_TRUE(evaluation.ok()) << evaluation.status();
  std::printf("short clip: %lld keyframes, keyframe ATE %.4f m\n",
              static_cast<long long>((*frontend)->num_keyframes()), evaluation->ate_m.rmse);
  EXPECT_LT(evaluation->ate_m.rmse, 0.02);
}

// Largest distance of a refined non-keyframe from the geodesic interpolation of the final keyframes around it
// (the refinement's starting pose), over the frames strictly between two keyframes.
double MaxDistanceFromKeyframeInterpolation(double min_track_support) {
  auto sequence = MakeSequence(300);
  if (sequence == nullptr) return -1.0;
  FrontendOptions options = FastOptions();
  options.min_track_support = min_track_support;
  auto frontend = Frontend::Create(options, sequence->calibration());
  if (!frontend.ok()) return -1.0;
  std::vector<RgbImage> images;
  std::vector<int64_t> stamps;
  for (int i = 0; i < 16; ++i) {
    auto frame = sequence->RenderFrame(i);
    if (!frame.ok() || !(*frontend)->Track(frame->timestamp_ns, frame->rgb).ok()) return -1.0;
    images.push_back(frame->rgb);
    stamps.push_back(frame->timestamp_ns);
  }
  if (!(*frontend)->Finish(&images.back()).ok()) return -1.0;
  for (size_t i = 0; i < images.size(); ++i) {
    if (!(*frontend)->RefineFramePose(stamps[i], images[i]).ok()) return -1.0;
  }
  const Trajectory keyframes = (*frontend)->KeyframeTrajectory();
  double largest = 0.0;
  for (const StampedPose& pose : (*frontend)->FullTrajectory()) {
    for (size_t k = 0; k + 1 < keyframes.size(); ++k) {
      const int64_t t0 = keyframes[k].timestamp_ns, t1 = keyframes[k + 1].timestamp_ns;
      if (!(t0 < pose.timestamp_ns && pose.timestamp_ns < t1)) continue;
      const double alpha = static_cast<double>(pose.timestamp_ns - t0) / static_cast<double>(t1 - t0);
      const Se3d& a = keyframes[k].world_from_camera;
      const Se3d expected = a * Se3d::Exp(alpha * (a.Inverse() * keyframes[k + 1].world_from_camera).Log());
      largest = std::max(largest, (expected.translation() - pose.world_from_camera.translation()).norm());
    }
  }
  return largest;
}

TEST(FrontendTest, RefinementKeepsTheInterpolatedStartOfFramesWithTooLittleMatchSupport) {
  // No frame reaches full support, so every refined frame stays at its start; with the default the fits
  // move the frames off the interpolation (the check can fail).
  const double kept = MaxDistanceFromKeyframeInterpolation(1.0);
  const double refined = MaxDistanceFromKeyframeInterpolation(FrontendOptions().min_track_support);
  std::printf("refined frames off the keyframe interpolation: %.6f m (support 1), %.6f m (default)\n", kept,
              refined);
  ASSERT_GE(kept, 0.0);
  EXPECT_LT(kept, 1e-5);
  EXPECT_GT(refined, 1e-4);
}

TEST(FrontendTest, SnapshotsAndAppliesAWorldCorrectionToEveryPose) {
  auto sequence = MakeSequence(300);
  ASSERT_NE(sequence, nullptr);
  auto frontend = Frontend::Create(FastOptions(), sequence->calibration());
  ASSERT_TRUE(frontend.ok()) << frontend.status();
  for (int i = 0; i < 30; ++i) {
    auto frame = sequence->RenderFrame(i);
    ASSERT_TRUE(frame.ok()) << frame.status();
    ASSERT_TRUE((*frontend)->Track(frame->timestamp_ns, frame->rgb).ok()) << "frame " << i;
  }
  ASSERT_EQ((*frontend)->state(), TrackingState::kTracking);
  Frontend& f = **frontend;
  auto light = f.Snapshot(false);
  ASSERT_TRUE(light.ok()) << light.status();
  EXPECT_EQ(static_cast<int64_t>(light->ids.size()), f.num_keyframes());
  EXPECT_EQ(light->features.size(), light->ids.size());
  EXPECT_TRUE(light->edge_ii.empty());
  auto full = f.Snapshot(true);
  ASSERT_TRUE(full.ok()) << full.status();
  ASSERT_FALSE(full->edge_ii.empty());
  EXPECT_EQ(full->edge_targets.size(0), static_cast<int64_t>(full->edge_ii.size()));
  // The snapshot is a copy: writing into it leaves the frontend alone.
  full->inverse_depths.fill_(-1.0);
  EXPECT_TRUE((f.buffer().inverse_depths() > 0).all().item<bool>());

  // One correction listed for the first keyframe: every keyframe and frame takes it.
  const Sim3d d(So3d::Exp(Eigen::Vector3d(0.1, -0.2, 0.05)), Eigen::Vector3d(1.0, 2.0, -0.5), 1.5);
  const Trajectory before = f.FullTrajectory();
  const torch::Tensor depths_before = f.buffer().inverse_depths().clone();
  EXPECT_FALSE(f.ApplyWorldCorrections({light->ids[0]}, {}).ok());
  EXPECT_FALSE(f.ApplyWorldCorrections({light->ids[1], light->ids[0]}, {d, d}).ok());
  EXPECT_EQ(f.correction_version(), 0);
  ASSERT_TRUE(f.ApplyWorldCorrections({light->ids[0]}, {d}).ok());
  EXPECT_EQ(f.correction_version(), 1);
  const Trajectory after = f.FullTrajectory();
  ASSERT_EQ(after.size(), before.size());
  for (size_t k = 0; k < after.size(); ++k) {
    const Se3d& old_pose = before[k].world_from_camera;
    const Se3d& new_pose = after[k].world_from_camera;
    EXPECT_LT((new_pose.translation() - d * old_pose.translation()).norm(), 1e-4) << "frame " << k;
    EXPECT_LT((new_pose.rotation().Inverse() * d.rotation() * old_pose.rotation()).Log().norm(), 1e-5);
  }
  EXPECT_TRUE(torch::allclose(f.buffer().inverse_depths(), depths_before / 1.5, 1e-5, 1e-7));
  // A result computed on a snapshot from before this correction is dropped and changes nothing.
  absl::StatusOr<bool> stale = f.ApplyWorldCorrectionsIfCurrent(0, {light->ids[0]}, {d});
  ASSERT_TRUE(stale.ok()) << stale.status();
  EXPECT_FALSE(*stale);
  EXPECT_EQ(f.correction_version(), 1);
  EXPECT_TRUE(torch::allclose(f.buffer().inverse_depths(), depths_before / 1.5, 1e-5, 1e-7));
  // Tracking goes on from the corrected state.
  auto frame = sequence->RenderFrame(30);
  ASSERT_TRUE(frame.ok());
  auto result = f.Track(frame->timestamp_ns, frame->rgb);
  ASSERT_TRUE(result.ok()) << result.status();
  const Se3d predicted(d.rotation() * before.back().world_from_camera.rotation(),
                       d * before.back().world_from_camera.translation());
  EXPECT_LT((result->world_from_camera.translation() - predicted.translation()).norm(), 0.1);
}

// On CPU, and on CUDA when available (device-agnostic frontend).
// A monocular prior as the JDSA sees one: the frame's true inverse depth with a per-frame scale and offset
// and a smooth 3 % relative error.
MonocularPriors DistortedPrior(const DepthImage& depth, int frame) {
  std::mt19937_64 rng(static_cast<uint64_t>(frame) + 1);
  PriorDistortion distortion;
  distortion.scale = 0.6 + 0.35 * (frame % 5);
  distortion.offset = 0.02 * ((frame % 3) - 1);
  distortion.noise = 0.03;
  distortion.field = SmoothField::Random(&rng, depth.width, depth.height);
  return DistortedDepthPrior(depth, distortion);
}

TEST(FrontendTest, JdsaWithDepthPriorsLowersKeyframeDepthErrorOnTexturelessSurfaces) {
  constexpr int kFrames = 30;
  SynthOptions synth;
  synth.seed = 7;
  synth.num_frames = 300;
  synth.camera.width = kWidth;
  synth.camera.height = kHeight;
  synth.scene.texel_size_m = 0.01;
  synth.scene.textureless_fraction = 0.4;
  auto sequence = SyntheticSequence::Create(synth);
  ASSERT_TRUE(sequence.ok()) << sequence.status();
  FrontendOptions options = FastOptions();
  options.init_iterations = 8;  // the JDSA joins the initialisation from its 3rd step
  std::unique_ptr<Frontend> frontends[2];
  for (int jdsa = 0; jdsa < 2; ++jdsa) {
    options.use_depth_priors = jdsa == 1;
    auto frontend = Frontend::Create(options, (*sequence)->calibration());
    ASSERT_TRUE(frontend.ok()) << frontend.status();
    frontends[jdsa] = std::move(*frontend);
  }
  Trajectory reference;
  std::map<int64_t, DepthImage> truth;
  RgbImage last;
  PriorSource last_priors;
  for (int i = 0; i < kFrames; ++i) {
    auto frame = (*sequence)->RenderFrame(i);
    ASSERT_TRUE(frame.ok()) << frame.status();
    const DepthImage depth = frame->depth;
    const PriorSource priors = [depth, i]() -> absl::StatusOr<MonocularPriors> {
      return DistortedPrior(depth, i);
    };
    for (auto& frontend : frontends)
      ASSERT_TRUE(frontend->Track(frame->timestamp_ns, frame->rgb, priors).ok());
    reference.push_back({frame->timestamp_ns, frame->world_from_camera});
    truth[frame->timestamp_ns] = frame->depth;
    last = frame->rgb;
    last_priors = priors;
  }
  for (auto& frontend : frontends) ASSERT_TRUE(frontend->Finish(&last, last_priors).ok());
  const FrontendStats& stats = frontends[1]->stats();
  EXPECT_EQ(stats.keyframes_with_depth_prior, stats.keyframes_added);
  EXPECT_EQ(stats.prior_failures, 0) << stats.last_prior_error;
  EXPECT_GT(stats.jdsa_calls, 0);
  EXPECT_EQ(frontends[0]->stats().jdsa_calls, 0);
  // The prior scales were estimated for every keyframe.
  EXPECT_TRUE(torch::isfinite(frontends[1]->buffer().prior_parameters()).all().item<bool>());

  auto ba_only = EvaluateKeyframeDepths(*frontends[0], truth, reference);
  auto with_jdsa = EvaluateKeyframeDepths(*frontends[1], truth, reference);
  ASSERT_TRUE(ba_only.ok()) << ba_only.status();
  ASSERT_TRUE(with_jdsa.ok()) << with_jdsa.status();
  std::printf(
      "jdsa: keyframe depth L1 BA only %.4f m, BA + JDSA %.4f m, aligned prior %.4f m; "
      "keyframe ATE %.4f m / %.4f m\n",
      ba_only->estimate_l1_m, with_jdsa->estimate_l1_m, with_jdsa->aligned_prior_l1_m,
      ba_only->keyframe_ate_m, with_jdsa->keyframe_ate_m);
  EXPECT_EQ(with_jdsa->keyframes, frontends[1]->num_keyframes());
  EXPECT_GT(with_jdsa->aligned_prior_pixels, 0);
  EXPECT_GT(with_jdsa->estimate_pixels, 0);
  EXPECT_GT(ba_only->estimate_pixels, 0);
  EXPECT_LT(ba_only->aligned_prior_l1_m, 0.0);  // no prior was aligned without the JDSA
  // The bounds: depth L1 at most 0.8 x BA only, ATE not worse (within 2 mm of noise).
  EXPECT_LT(with_jdsa->estimate_l1_m, 0.8 * ba_only->estimate_l1_m);
  EXPECT_LT(with_jdsa->keyframe_ate_m, ba_only->keyframe_ate_m + 0.002);
}

TEST(FrontendTest, KeepsPosesFiniteOnBlackAndRepeatedFrames) {
  auto sequence = MakeSequence(300);
  ASSERT_NE(sequence, nullptr);
  std::vector<torch::Device> devices = {torch::kCPU};
  if (torch::cuda::is_available()) devices.push_back(torch::kCUDA);
  for (const torch::Device& device : devices) {
    SCOPED_TRACE(device.is_cuda() ? "cuda" : "cpu");
    FrontendOptions options = FastOptions();
    options.device = device;
    auto frontend = Frontend::Create(options, sequence->calibration());
    ASSERT_TRUE(frontend.ok()) << frontend.status();
    std::vector<RgbImage> images;
    for (int i = 0; i < 2; ++i) {
      auto frame = sequence->RenderFrame(6 * i);
      ASSERT_TRUE(frame.ok());
      images.push_back(frame->rgb);
    }
    const RgbImage black(kWidth, kHeight);
    RgbImage flat(kWidth, kHeight);
    std::fill(flat.pixels.begin(), flat.pixels.end(), 128);
    // Black first frame, then texture, repeats, black and flat frames in between.
    const std::vector<const RgbImage*> feed = {&black,     &images[0], &images[0], &black,     &images[1],
                                               &images[1], &flat,      &black,     &images[0], &images[1]};
    int64_t t = 0;
    for (size_t k = 0; k < feed.size(); ++k) {
      auto result = (*frontend)->Track(t += 33000000, *feed[k]);
      ASSERT_TRUE(result.ok()) << "input " << k << ": " << result.status();
      EXPECT_TRUE(Finite(result->world_from_camera)) << "input " << k;
      EXPECT_TRUE(std::isfinite(result->mean_flow));
      if (k > 0 && (feed[k] == &black || feed[k] == &flat || feed[k] == feed[k - 1])) {
        EXPECT_FALSE(result->is_keyframe) << "input " << k;
      }
    }
    for (const StampedPose& pose : (*frontend)->FullTrajectory()) EXPECT_TRUE(Finite(pose.world_from_camera));
  }
}

}  // namespace
}  // namespace hislam
