// hislam_bench_tracker: speed of the tracking frontend on a generated sequence (a benchmark, not a test).
//
//   hislam_bench_tracker [--device cpu|cuda] [--width 512 --height 384] [--frames 60] [--loop-frames 300]
//                        [--seed 7] [--edges 8] [--repeats 5] [--config tracker.yaml-like overrides below]
//
// Prints `key value` lines:
//   features_ms         ComputeFeatures per frame
//   match_ms_per_edge   Match per edge, a batch of --edges edges (forward-backward on and off)
//   ba_ms               one DenseBundleAdjust call (2 iterations) over a window of the generated keyframes
//   frontend_*          the whole frontend over --frames frames: fps, per-stage ms per frame, keyframes,
//                       ATE (Sim(3)-aligned RMSE against the generator's ground truth) of the online
//                       trajectory, of the keyframes, and after the RefineFramePose pass
//                       (frontend_ate_rmse_m)
// Frames are rendered before anything is timed.
#include <ATen/Parallel.h>
#include <torch/cuda.h>
#include <torch/types.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <string>
#include <vector>

#include "common/camera/image_tensor.h"
#include "common/camera/projection_tensor.h"
#include "common/core/allocator.h"
#include "common/core/timer.h"
#include "common/eval/trajectory_metrics.h"
#include "common/geometry/lie_tensor.h"
#include "common/synth/sequence.h"
#include "common/tracking/correlation_matcher.h"
#include "common/tracking/dense_ba.h"
#include "common/tracking/frontend.h"

namespace hislam {
namespace {

void Sync(torch::Device device) {
  if (device.is_cuda()) torch::cuda::synchronize();
}

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "hislam_bench_tracker: %s\n", status.ToString().c_str());
  return 1;
}

struct BenchArgs {
  std::string device = "cpu";
  int width = 512, height = 384, frames = 60, loop_frames = 300, seed = 7, edges = 8, repeats = 5;
  double flow_threshold = 2.4;
  int iterations = 2, window = 10, max_factors = 16;
  bool no_forward_backward = false;
};

int Run(const BenchArgs& args) {
  TuneAllocatorForLargeTensors();
  const torch::Device device(args.device);
  if (device.is_cuda() && !torch::cuda::is_available()) {
    return Fail(absl::FailedPreconditionError("CUDA not available"));
  }
  SynthOptions synth;
  synth.seed = args.seed;
  synth.num_frames = args.loop_frames;
  synth.camera.width = args.width;
  synth.camera.height = args.height;
  auto sequence_or = SyntheticSequence::Create(synth);
  if (!sequence_or.ok()) return Fail(sequence_or.status());
  const SyntheticSequence& sequence = **sequence_or;
  std::vector<SynthFrame> frames;
  for (int i = 0; i < args.frames; ++i) {
    auto frame = sequence.RenderFrame(i);
    if (!frame.ok()) return Fail(frame.status());
    frames.push_back(*std::move(frame));
  }
  std::printf("device %s\nwidth %d\nheight %d\nframes %d\ntorch_threads %d\n", device.str().c_str(),
              args.width, args.height, args.frames, static_cast<int>(at::get_num_threads()));

  // Matcher: features and per-edge matching at the identity reprojection between frames 0 and 3.
  for (bool forward_backward : {false, true}) {
    CorrelationMatcherOptions matcher_options;
    matcher_options.forward_backward = forward_backward;
    auto matcher = CorrelationMatcher::Create(matcher_options);
    if (!matcher.ok()) return Fail(matcher.status());
    const torch::Tensor a = RgbImageToTensor(frames[0].rgb, device);
    const torch::Tensor b = RgbImageToTensor(frames[std::min(3, args.frames - 1)].rgb, device);
    auto fa = (*matcher)->ComputeFeatures(a);
    auto fb = (*matcher)->ComputeFeatures(b);
    if (!fa.ok() || !fb.ok()) return Fail(fa.ok() ? fb.status() : fa.status());
    Sync(device);
    Timer timer;
    for (int r = 0; r < args.repeats; ++r) {
      auto f = (*matcher)->ComputeFeatures(a);
      if (!f.ok()) return Fail(f.status());
    }
    Sync(device);
    if (!forward_backward) std::printf("features_ms %.3f\n", timer.ElapsedMilliseconds() / args.repeats);
    const int64_t h = args.height / 8, w = args.width / 8;
    auto grid = PixelGrid(h, w, device, torch::kFloat32);
    if (!grid.ok()) return Fail(grid.status());
    const auto longs = torch::TensorOptions().dtype(torch::kInt64).device(device);
    MatchRequest request;
    request.ii = torch::zeros({args.edges}, longs);
    request.jj = torch::ones({args.edges}, longs);
    request.coords = grid->unsqueeze(0).expand({args.edges, h, w, 2}).contiguous();
    auto warm = (*matcher)->Match(request, {&*fa, &*fb});
    if (!warm.ok()) return Fail(warm.status());
    Sync(device);
    timer.Restart();
    for (int r = 0; r < args.repeats; ++r) {
      auto match = (*matcher)->Match(request, {&*fa, &*fb});
      if (!match.ok()) return Fail(match.status());
    }
    Sync(device);
    std::printf("match_ms_per_edge%s %.3f\n", forward_backward ? "_forward_backward" : "",
                timer.ElapsedMilliseconds() / (args.repeats * args.edges));
  }

  // The whole frontend.
  FrontendOptions options;
  options.device = device;
  options.motion_filter.flow_threshold = args.flow_threshold;
  options.iterations = args.iterations;
  options.graph.window_size = args.window;
  options.graph.max_factors = args.max_factors;
  options.matcher.forward_backward = !args.no_forward_backward;
  auto frontend_or = Frontend::Create(options, sequence.calibration());
  if (!frontend_or.ok()) return Fail(frontend_or.status());
  Frontend& frontend = **frontend_or;
  Trajectory reference;
  Timer timer;
  for (const SynthFrame& frame : frames) {
    auto result = frontend.Track(frame.timestamp_ns, frame.rgb);
    if (!result.ok()) return Fail(result.status());
    reference.push_back({frame.timestamp_ns, frame.world_from_camera});
  }
  Sync(device);
  const double seconds = timer.ElapsedSeconds();
  const FrontendStats& stats = frontend.stats();
  const double n = static_cast<double>(args.frames);
  std::printf("frontend_seconds %.3f\nfrontend_fps %.3f\n", seconds, n / seconds);
  std::printf("frontend_keyframes %lld\nfrontend_keyframes_added %lld\nfrontend_matched_edges %lld\n",
              static_cast<long long>(frontend.num_keyframes()), static_cast<long long>(stats.keyframes_added),
              static_cast<long long>(stats.matched_edges));
  std::printf("frontend_motion_filter_ms_per_frame %.3f\nfrontend_matcher_ms_per_frame %.3f\n",
              stats.motion_filter_ms / n, stats.matcher_ms / n);
  std::printf("frontend_ba_ms_per_frame %.3f\nfrontend_total_ms_per_frame %.3f\n", stats.ba_ms / n,
              stats.total_ms / n);
  auto online = EvaluateTrajectory(reference, frontend.FullTrajectory());
  if (online.ok()) std::printf("frontend_online_ate_rmse_m %.5f\n", online->ate_m.rmse);
  auto keyframes = EvaluateTrajectory(reference, frontend.KeyframeTrajectory());
  if (keyframes.ok()) std::printf("frontend_keyframe_ate_rmse_m %.5f\n", keyframes->ate_m.rmse);
  // The second pass hislam_run makes (DROID's trajectory filler), timed separately.
  timer.Restart();
  for (const SynthFrame& frame : frames) {
    if (absl::Status s = frontend.RefineFramePose(frame.timestamp_ns, frame.rgb); !s.ok()) return Fail(s);
  }
  Sync(device);
  std::printf("refine_ms_per_frame %.3f\n", timer.ElapsedMilliseconds() / n);
  auto refined = EvaluateTrajectory(reference, frontend.FullTrajectory());
  if (refined.ok()) std::printf("frontend_ate_rmse_m %.5f\n", refined->ate_m.rmse);
  return 0;
}

}  // namespace
}  // namespace hislam

int main(int argc, char** argv) {
  hislam::ApplyCudaAllocatorDefaults();  // before any CUDA tensor and thread
  hislam::BenchArgs args;
  CLI::App app{"Speed of the tracking frontend on a generated sequence"};
  app.add_option("--device", args.device, "cpu or cuda[:N]")->capture_default_str();
  app.add_option("--width", args.width)->capture_default_str();
  app.add_option("--height", args.height)->capture_default_str();
  app.add_option("--frames", args.frames, "frames tracked")->capture_default_str();
  app.add_option("--loop-frames", args.loop_frames, "frames of one loop (sets the speed)")
      ->capture_default_str();
  app.add_option("--seed", args.seed)->capture_default_str();
  app.add_option("--edges", args.edges, "edges per Match call")->capture_default_str();
  app.add_option("--repeats", args.repeats)->capture_default_str();
  app.add_option("--flow-threshold", args.flow_threshold)->capture_default_str();
  app.add_option("--iterations", args.iterations)->capture_default_str();
  app.add_option("--window", args.window)->capture_default_str();
  app.add_option("--max-factors", args.max_factors)->capture_default_str();
  app.add_flag("--no-forward-backward", args.no_forward_backward, "skip the matcher's backward check");
  CLI11_PARSE(app, argc, argv);
  return hislam::Run(args);
}
