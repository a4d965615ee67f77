// hislam_run: the offline single-process runner. Reads a dataset, prepares each frame (undistortion when the
// calibration has distortion, resize to the tracking resolution), tracks it with the frontend and writes
//   traj_full.txt   every input frame's world-from-camera pose (TUM format);
//   traj_kf.txt     the keyframes' poses (TUM format);
//   depth/kf%06d.png keyframe depth maps at 1/8 resolution (16-bit PNG, 6553.5 units per map unit: the
//                   monocular map has an arbitrary scale);
//   summary.json    frames, keyframes, seconds, fps and per-stage milliseconds;
//   frames.tsv      per frame: keyframe flag, motion-filter flow and weight, state, milliseconds.
// After tracking, a second pass re-tracks every non-keyframe against the final keyframes around it
// (Frontend::RefineFramePose, DROID's trajectory filler); --no-refine keeps the online poses.
// It prints one machine-readable line: `run_frames <n> keyframes <n> seconds <t> fps <f> out <dir>`.
#include <torch/cuda.h>
#include <yaml-cpp/yaml.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <string>

#include "absl/strings/str_format.h"
#include "common/camera/distortion.h"
#include "common/camera/image_resize.h"
#include "common/core/timer.h"
#include "common/datasets/dataset_factory.h"
#include "common/io/image_codec.h"
#include "common/io/trajectory_io.h"
#include "common/tracking/frontend.h"

namespace hislam {
namespace {

struct RunConfig {
  FrontendOptions frontend;
  ResizeOptions resize;
};

// Reads deploy/config/tracker_default.yaml-style files. Unknown keys are errors, so a typo never silently
// falls back to a default.
absl::Status LoadConfig(const std::string& path, RunConfig* config) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: %s", path, e.what()));
  }
  if (!root.IsDefined() || root.IsNull()) return absl::OkStatus();
  if (!root.IsMap()) return absl::InvalidArgumentError(path + ": expected a mapping of keys to values");
  FrontendOptions& f = config->frontend;
  using Setter = std::function<void(const YAML::Node&)>;
  const std::map<std::string, Setter> setters = {
      {"resize_target_area", [&](const YAML::Node& v) { config->resize.target_area = v.as<double>(); }},
      {"flow_threshold", [&](const YAML::Node& v) { f.motion_filter.flow_threshold = v.as<double>(); }},
      {"warmup_keyframes", [&](const YAML::Node& v) { f.warmup_keyframes = v.as<int>(); }},
      {"init_iterations", [&](const YAML::Node& v) { f.init_iterations = v.as<int>(); }},
      {"iterations", [&](const YAML::Node& v) { f.iterations = v.as<int>(); }},
      {"keyframe_removal_threshold",
       [&](const YAML::Node& v) { f.keyframe_removal_threshold = v.as<double>(); }},
      {"window_size", [&](const YAML::Node& v) { f.graph.window_size = v.as<int64_t>(); }},
      {"proximity_threshold", [&](const YAML::Node& v) { f.graph.proximity_threshold = v.as<double>(); }},
      {"max_factors", [&](const YAML::Node& v) { f.graph.max_factors = v.as<int64_t>(); }},
      {"forward_backward", [&](const YAML::Node& v) { f.matcher.forward_backward = v.as<bool>(); }},
      {"motion_prior_weight", [&](const YAML::Node& v) { f.matcher.motion_prior_weight = v.as<double>(); }},
      {"num_fixed_poses", [&](const YAML::Node& v) { f.ba.num_fixed_poses = v.as<int>(); }},
      {"ba_iterations", [&](const YAML::Node& v) { f.ba.iterations = v.as<int>(); }},
      {"robust_loss_scale", [&](const YAML::Node& v) { f.ba.robust_loss_scale = v.as<double>(); }},
      {"retrack_passes", [&](const YAML::Node& v) { f.retrack_passes = v.as<int>(); }},
      {"pose_only_iterations", [&](const YAML::Node& v) { f.pose_only_iterations = v.as<int>(); }},
      {"pose_only_rematches", [&](const YAML::Node& v) { f.pose_only_rematches = v.as<int>(); }},
  };
  const std::map<std::string, DenseBaOptions::RobustLoss> robust_losses = {
      {"none", DenseBaOptions::RobustLoss::kNone},
      {"huber", DenseBaOptions::RobustLoss::kHuber},
      {"cauchy", DenseBaOptions::RobustLoss::kCauchy}};
  try {
    for (const auto& entry : root) {
      const std::string key = entry.first.as<std::string>();
      const YAML::Node& value = entry.second;
      if (key == "robust_loss") {
        auto loss = robust_losses.find(value.as<std::string>());
        if (loss == robust_losses.end()) {
          return absl::InvalidArgumentError(path + ": robust_loss must be none, huber or cauchy");
        }
        f.ba.robust_loss = loss->second;
        continue;
      }
      auto setter = setters.find(key);
      if (setter == setters.end()) {
        return absl::InvalidArgumentError(
            absl::StrFormat("%s:%d: unknown key '%s'", path, entry.first.Mark().line + 1, key));
      }
      setter->second(value);
    }
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: %s", path, e.what()));
  }
  return config->resize.Validate();
}

absl::StatusOr<torch::Device> ParseDevice(const std::string& text) {
  try {
    torch::Device device(text);
    if (device.is_cuda() && !torch::cuda::is_available()) {
      return absl::FailedPreconditionError("--device " + text + ": CUDA is not available in this build");
    }
    return device;
  } catch (const c10::Error&) {
    return absl::InvalidArgumentError("--device must be cpu, cuda or cuda:N, got '" + text + "'");
  }
}

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "hislam_run: %s\n", status.ToString().c_str());
  return 1;
}

int Run(const std::string& dataset, const std::string& format, const std::string& calib,
        const std::string& out_dir, const std::string& config_path, const std::string& device_text,
        int64_t max_frames, int stride, bool refine) {
  RunConfig config;
  if (!config_path.empty()) {
    if (absl::Status status = LoadConfig(config_path, &config); !status.ok()) return Fail(status);
  }
  absl::StatusOr<torch::Device> device = ParseDevice(device_text);
  if (!device.ok()) return Fail(device.status());
  config.frontend.device = *device;

  DatasetOptions dataset_options;
  dataset_options.calibration_path = calib;
  dataset_options.max_frames = max_frames;
  dataset_options.stride = stride;
  dataset_options.load_depth = false;  // monocular
  auto reader_or = CreateDatasetReader(format, dataset, dataset_options);
  if (!reader_or.ok()) return Fail(reader_or.status());
  DatasetReader& reader = **reader_or;
  std::fprintf(stderr, "%s\n", reader.Describe().c_str());

  // Frames are undistorted at full resolution first, then resized (the distortion model lives in the
  // original pixel grid).
  CameraCalibration input_calibration = reader.calibration();
  std::optional<UndistortionMap> undistortion;
  if (!input_calibration.distortion.IsZero()) {
    absl::StatusOr<UndistortionMap> map = BuildUndistortionMap(input_calibration);
    if (!map.ok()) return Fail(map.status());
    input_calibration = map->output;
    undistortion = *std::move(map);
  }
  absl::StatusOr<ResizeGeometry> geometry =
      ComputeResizeGeometry(input_calibration.width, input_calibration.height, config.resize);
  if (!geometry.ok()) return Fail(geometry.status());
  absl::StatusOr<CameraCalibration> tracking_calibration = ResizeCalibration(input_calibration, *geometry);
  if (!tracking_calibration.ok()) return Fail(tracking_calibration.status());

  // Undistortion (when the calibration has distortion) and resize to the tracking resolution.
  auto prepare = [&](RgbImage image) -> absl::StatusOr<RgbImage> {
    if (undistortion) {
      absl::StatusOr<RgbImage> undistorted = RemapRgbBilinear(image, *undistortion);
      if (!undistorted.ok()) return undistorted.status();
      image = *std::move(undistorted);
    }
    return ApplyResize(image, *geometry);
  };

  auto frontend_or = Frontend::Create(config.frontend, *tracking_calibration);
  if (!frontend_or.ok()) return Fail(frontend_or.status());
  Frontend& frontend = **frontend_or;

  // Per-frame log (frames.tsv): what the motion filter saw and what the frontend decided, for diagnosis.
  std::filesystem::create_directories(out_dir);
  std::ofstream frame_log(out_dir + "/frames.tsv");
  frame_log << "# frame\ttimestamp_ns\tkeyframe\tmean_flow\tflow_weight\tstate\tkeyframes\tms\n";

  Timer timer;
  int64_t frames = 0;
  while (true) {
    auto next = reader.Next();
    if (!next.ok()) return Fail(next.status());
    if (!next->has_value()) break;
    Frame& frame = **next;
    absl::StatusOr<RgbImage> resized = prepare(std::move(frame.rgb));
    if (!resized.ok()) return Fail(resized.status());
    Timer frame_timer;
    absl::StatusOr<TrackResult> result = frontend.Track(frame.timestamp_ns, *resized);
    if (!result.ok()) {
      return Fail(
          absl::Status(result.status().code(), absl::StrCat(frame.source, ": ", result.status().message())));
    }
    frame_log << absl::StrFormat("%d\t%d\t%d\t%.3f\t%.1f\t%s\t%d\t%.1f\n", result->frame_index,
                                 frame.timestamp_ns, result->is_keyframe ? 1 : 0, result->mean_flow,
                                 result->flow_weight, TrackingStateName(result->state),
                                 frontend.num_keyframes(), frame_timer.ElapsedMilliseconds());
    ++frames;
  }
  const double seconds = timer.ElapsedSeconds();
  if (frames == 0) return Fail(absl::InvalidArgumentError("the dataset yielded no frames"));

  // Second pass over the frames (DROID's trajectory filler): every non-keyframe is tracked again against the
  // final keyframes around it. Not counted in fps (the online poses were already produced).
  double refine_seconds = 0.0;
  if (refine) {
    Timer refine_timer;
    auto again_or = CreateDatasetReader(format, dataset, dataset_options);
    if (!again_or.ok()) return Fail(again_or.status());
    while (true) {
      auto next = (*again_or)->Next();
      if (!next.ok()) return Fail(next.status());
      if (!next->has_value()) break;
      Frame& frame = **next;
      absl::StatusOr<RgbImage> resized = prepare(std::move(frame.rgb));
      if (!resized.ok()) return Fail(resized.status());
      if (absl::Status s = frontend.RefineFramePose(frame.timestamp_ns, *resized); !s.ok()) {
        return Fail(absl::Status(s.code(), absl::StrCat(frame.source, ": ", s.message())));
      }
    }
    refine_seconds = refine_timer.ElapsedSeconds();
  }

  std::filesystem::create_directories(out_dir + "/depth");
  if (absl::Status s = WriteTumTrajectory(out_dir + "/traj_full.txt", frontend.FullTrajectory()); !s.ok())
    return Fail(s);
  if (absl::Status s = WriteTumTrajectory(out_dir + "/traj_kf.txt", frontend.KeyframeTrajectory()); !s.ok())
    return Fail(s);
  absl::StatusOr<std::vector<KeyframeState>> keyframes = frontend.buffer().ToKeyframeStates();
  if (!keyframes.ok()) return Fail(keyframes.status());
  for (const KeyframeState& keyframe : *keyframes) {
    DepthImage depth(keyframe.depth_width, keyframe.depth_height);
    for (size_t p = 0; p < keyframe.inverse_depth.size(); ++p) {
      const float inverse_depth = keyframe.inverse_depth[p];
      depth.meters[p] = inverse_depth > 0.0f ? 1.0f / inverse_depth : 0.0f;
    }
    const std::string path = absl::StrFormat("%s/depth/kf%06d.png", out_dir, keyframe.id);
    if (absl::Status s = WriteDepthPng(path, depth, 6553.5); !s.ok()) return Fail(s);
  }
  const FrontendStats& stats = frontend.stats();
  std::ofstream summary(out_dir + "/summary.json");
  summary << absl::StrFormat(
      "{\n  \"dataset\": \"%s\",\n  \"device\": \"%s\",\n  \"width\": %d,\n  \"height\": %d,\n"
      "  \"frames\": %d,\n  \"keyframes\": %d,\n  \"seconds\": %.3f,\n  \"fps\": %.3f,\n"
      "  \"refine_seconds\": %.3f,\n  \"motion_filter_ms\": %.1f,\n  \"matcher_ms\": %.1f,\n  \"ba_ms\": "
      "%.1f,\n  \"total_ms\": %.1f\n}\n",
      dataset, device->str(), tracking_calibration->width, tracking_calibration->height, frames,
      frontend.num_keyframes(), seconds, frames / seconds, refine_seconds, stats.motion_filter_ms,
      stats.matcher_ms, stats.ba_ms, stats.total_ms);
  std::printf("run_frames %lld keyframes %lld seconds %.3f fps %.3f out %s\n", static_cast<long long>(frames),
              static_cast<long long>(frontend.num_keyframes()), seconds, frames / seconds, out_dir.c_str());
  return 0;
}

}  // namespace
}  // namespace hislam

int main(int argc, char** argv) {
  CLI::App app{"Tracks a dataset with the HI-SLAM frontend and writes trajectories and keyframe depths"};
  std::string dataset, format = "auto", calib, out_dir, config, device = "cpu";
  int64_t max_frames = -1;
  int stride = 1;
  bool no_refine = false;
  app.add_option("--dataset", dataset, "dataset folder or video file")->required();
  app.add_option("--format", format, "auto|replica|tum|scannet|folder|video")->capture_default_str();
  app.add_option("--calib", calib, "calib.txt overriding the dataset's intrinsics");
  app.add_option("--out", out_dir, "output folder")->required();
  app.add_option("--config", config, "YAML configuration (deploy/config/tracker_default.yaml)");
  app.add_option("--device", device, "cpu, cuda or cuda:N")->capture_default_str();
  app.add_option("--max-frames", max_frames, "stop after this many frames (-1: all)")->capture_default_str();
  app.add_flag("--no-refine", no_refine, "skip the second pass that re-tracks non-keyframes");
  app.add_option("--stride", stride, "use every n-th frame")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  return hislam::Run(dataset, format, calib, out_dir, config, device, max_frames, stride, !no_refine);
}
