// hislam_run: the offline single-process runner. Reads a dataset, prepares each frame (undistortion when the
// calibration has distortion, resize to the tracking resolution), tracks it with the frontend and writes
//   traj_full.txt   every input frame's world-from-camera pose (TUM format);
//   traj_kf.txt     the keyframes' poses (TUM format);
//   depth/kf%06d.png keyframe depth maps at 1/8 resolution (16-bit PNG, 6553.5 units per map unit: the
//                   monocular map has an arbitrary scale);
//   summary.json    frames, keyframes, seconds, fps and per-stage milliseconds;
//   frames.tsv      per frame: keyframe flag, motion-filter flow and weight, state, milliseconds;
//   loops.txt       with --loop-closure on: every accepted loop pair and every PGBA run (costs before and
//                   after, time); the corrections are applied to the frontend as they arrive.
// After tracking, a second pass re-tracks every non-keyframe against the final keyframes around it
// (Frontend::RefineFramePose, DROID's trajectory filler); --no-refine keeps the online poses.
// With --mesh the neural map (common/mapping/neural_map.h) is trained online from the keyframes and
//   mesh.ply        the culled, coloured mesh (map units; with ground-truth poses, metres)
//   mesh_gt_from_map.txt  4x4 similarity map -> ground-truth world (for `hislam_eval mesh --transform`)
// are written, and summary.json gains the mapping figures and the rendered-depth L1 at the keyframes.
// --poses gt / --depth gt feed the map ground truth instead of tracker output (evaluation only; see
// common/pipeline/keyframe_mapping.h). Mapper settings: the `mapper:` section of the YAML (deploy/config/
// mapper_default.yaml lists them).
// It prints one machine-readable line: `run_frames <n> keyframes <n> seconds <t> fps <f> out <dir>`.
#include <torch/cuda.h>
#include <yaml-cpp/yaml.h>

#include <CLI/CLI.hpp>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "common/backend/loop_closure_worker.h"
#include "common/camera/distortion.h"
#include "common/camera/image_resize.h"
#include "common/core/allocator.h"
#include "common/core/status_macros.h"
#include "common/core/timer.h"
#include "common/datasets/dataset_factory.h"
#include "common/eval/trajectory_metrics.h"
#include "common/io/image_codec.h"
#include "common/io/ply_io.h"
#include "common/io/trajectory_io.h"
#include "common/pipeline/keyframe_mapping.h"
#include "common/pipeline/slam_config.h"
#include "common/priors/monocular_priors.h"
#include "common/priors/prior_model.h"
#include "common/tracking/correlation_matcher.h"
#include "common/tracking/frontend.h"
#include "common/tracking/keyframe_depth_evaluation.h"

namespace hislam {
namespace {

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "hislam_run: %s\n", status.ToString().c_str());
  return 1;
}

// Writes mesh.ply and mesh_gt_from_map.txt; returns the summary.json members (with a leading comma).
absl::StatusOr<std::string> WriteMappingOutputs(KeyframeMapping& mapping, const Frontend* frontend,
                                                const std::string& out_dir) {
  KeyframeMappingSummary summary;
  ASSIGN_OR_RETURN(TriangleMesh mesh, mapping.Finish(frontend, &summary));
  RETURN_IF_ERROR(WritePly(out_dir + "/mesh.ply", mesh));
  if (summary.gt_from_map.has_value()) {
    std::ofstream transform(out_dir + "/mesh_gt_from_map.txt");
    transform << "# gt_world_from_map similarity (row-major 4x4): hislam_eval mesh --transform\n";
    const Eigen::Matrix4d m = summary.gt_from_map->Matrix();
    for (int r = 0; r < 4; ++r) {
      transform << absl::StrFormat("%.9g %.9g %.9g %.9g\n", m(r, 0), m(r, 1), m(r, 2), m(r, 3));
    }
  }
  const NeuralMapStats& stats = mapping.map().stats();
  std::printf("map_keyframes %lld iterations %lld mesh_faces %zu rendered_depth_l1_m %.4f\n",
              static_cast<long long>(summary.keyframes), static_cast<long long>(summary.iterations),
              mesh.faces.size(), summary.rendered_depth_l1_m);
  return absl::StrFormat(
      ",\n  \"map_keyframes\": %d,\n  \"map_iterations\": %d,\n  \"map_global_updates\": %d,\n"
      "  \"map_bounds_growths\": %d,\n"
      "  \"mapping_seconds\": %.3f,\n  \"mapping_ms_per_10_iterations\": %.2f,\n  \"mesh_seconds\": %.3f,\n"
      "  \"mesh_vertices\": %d,\n  \"mesh_faces\": %d,\n  \"rendered_depth_l1_m\": %.5f,\n"
      "  \"rendered_depth_pixels\": %d",
      summary.keyframes, summary.iterations, stats.global_updates, stats.bounds_growths,
      summary.mapping_seconds,
      summary.iterations > 0 ? 1e4 * summary.mapping_seconds / summary.iterations : 0.0, summary.mesh_seconds,
      mesh.vertices.size(), mesh.faces.size(), summary.rendered_depth_l1_m, summary.rendered_depth_pixels);
}

// --poses gt --depth gt: no tracker; the map is fed ground truth (KeyframeMapping's keyframe rule).
template <typename Prepare, typename PrepareDepth>
int RunGroundTruthMapping(DatasetReader& reader, const Prepare& prepare, const PrepareDepth& prepare_depth,
                          KeyframeMapping& mapping, const std::string& dataset, const std::string& out_dir,
                          torch::Device device, const CameraCalibration& calibration) {
  std::filesystem::create_directories(out_dir);
  Timer timer;
  int64_t frames = 0;
  while (true) {
    auto next = reader.Next();
    if (!next.ok()) return Fail(next.status());
    if (!next->has_value()) break;
    Frame& frame = **next;
    if (!frame.world_from_camera.has_value() || !frame.depth.has_value()) {
      return Fail(absl::FailedPreconditionError(
          absl::StrCat(frame.source, ": --poses gt --depth gt need ground-truth poses and depth")));
    }
    absl::StatusOr<RgbImage> resized = prepare(std::move(frame.rgb));
    if (!resized.ok()) return Fail(resized.status());
    absl::StatusOr<std::optional<DepthImage>> depth = prepare_depth(frame.depth);
    if (!depth.ok()) return Fail(depth.status());
    if (absl::Status s =
            mapping.OnGroundTruthFrame(frame.timestamp_ns, *resized, **depth, *frame.world_from_camera);
        !s.ok()) {
      return Fail(absl::Status(s.code(), absl::StrCat(frame.source, ": ", s.message())));
    }
    ++frames;
  }
  const double seconds = timer.ElapsedSeconds();
  if (frames == 0) return Fail(absl::InvalidArgumentError("the dataset yielded no frames"));
  absl::StatusOr<std::string> mapping_json = WriteMappingOutputs(mapping, nullptr, out_dir);
  if (!mapping_json.ok()) return Fail(mapping_json.status());
  std::ofstream summary(out_dir + "/summary.json");
  summary << absl::StrFormat(
      "{\n  \"dataset\": \"%s\",\n  \"device\": \"%s\",\n  \"width\": %d,\n  \"height\": %d,\n"
      "  \"frames\": %d,\n  \"poses\": \"gt\",\n  \"depth\": \"gt\",\n  \"seconds\": %.3f,\n"
      "  \"fps\": %.3f%s\n}\n",
      dataset, device.str(), calibration.width, calibration.height, frames, seconds, frames / seconds,
      *mapping_json);
  std::printf("run_frames %lld keyframes %lld seconds %.3f fps %.3f out %s\n", static_cast<long long>(frames),
              static_cast<long long>(mapping.map().num_keyframes()), seconds, frames / seconds,
              out_dir.c_str());
  return 0;
}

int Run(const std::string& dataset, const std::string& format, const std::string& calib,
        const std::string& out_dir, const std::vector<std::string>& config_paths,
        const std::string& device_text, int64_t max_frames, int stride, bool refine, bool mesh, bool gt_poses,
        bool gt_depth, const std::string& loop_closure, const std::string& priors_dir,
        const std::string& prior_model_path, const std::string& jdsa, const std::string& depth_ablation) {
  SlamConfig config;
  for (const std::string& config_path : config_paths) {  // later files override earlier ones
    if (absl::Status status = LoadConfig(config_path, &config); !status.ok()) return Fail(status);
  }
  if (!loop_closure.empty()) config.loop_closure = loop_closure == "on";
  if (!jdsa.empty()) config.frontend.use_depth_priors = jdsa == "on";
  if (!priors_dir.empty() && !prior_model_path.empty()) {
    return Fail(absl::InvalidArgumentError("--priors and --prior-model exclude each other"));
  }
  const bool with_priors = !priors_dir.empty() || !prior_model_path.empty();
  if (!priors_dir.empty()) {
    if (absl::Status s = config.prior_folder.Validate(); !s.ok()) return Fail(s);
    if (!std::filesystem::is_directory(priors_dir)) {
      return Fail(absl::NotFoundError("--priors " + priors_dir + ": not a folder"));
    }
  }
  if (config.loop_closure) {
    if (absl::Status s = config.loops.Validate(); !s.ok()) return Fail(s);
  }
  ApplyLoopClosureSetting(&config);
  absl::StatusOr<torch::Device> device = ParseDevice(device_text);
  if (!device.ok()) return Fail(device.status());
  config.frontend.device = *device;
  config.prior_model.device = *device;
  std::unique_ptr<PriorModel> prior_model;
  if (!prior_model_path.empty()) {
    absl::StatusOr<std::unique_ptr<PriorModel>> loaded =
        PriorModel::Load(prior_model_path, config.prior_model);
    if (!loaded.ok()) return Fail(loaded.status());
    prior_model = *std::move(loaded);
  }

  DatasetOptions dataset_options;
  dataset_options.calibration_path = calib;
  dataset_options.max_frames = max_frames;
  dataset_options.stride = stride;
  // Monocular tracking; the depth is read only for the map's ground-truth input and the evaluations.
  dataset_options.load_depth = mesh || with_priors;
  if ((gt_poses || gt_depth) && !mesh) {
    return Fail(absl::InvalidArgumentError("--poses gt / --depth gt feed the map: they need --mesh"));
  }
  config.mapping.ground_truth_poses = gt_poses;
  config.mapping.ground_truth_depth = gt_depth;
  config.mapping.flow_threshold = config.frontend.motion_filter.flow_threshold;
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
  auto prepare_depth =
      [&](const std::optional<DepthImage>& depth) -> absl::StatusOr<std::optional<DepthImage>> {
    if (!depth.has_value() || depth->empty()) return std::optional<DepthImage>();
    DepthImage image = *depth;
    if (undistortion) {
      absl::StatusOr<DepthImage> undistorted = RemapDepthNearest(image, *undistortion);
      if (!undistorted.ok()) return undistorted.status();
      image = *std::move(undistorted);
    }
    absl::StatusOr<DepthImage> resized = ApplyResize(image, *geometry);
    if (!resized.ok()) return resized.status();
    return std::optional<DepthImage>(*std::move(resized));
  };

  std::unique_ptr<KeyframeMapping> mapping;
  if (mesh) {
    absl::StatusOr<std::unique_ptr<KeyframeMapping>> mapping_or =
        KeyframeMapping::Create(config.mapping, *tracking_calibration, *device);
    if (!mapping_or.ok()) return Fail(mapping_or.status());
    mapping = *std::move(mapping_or);
  }
  if (mapping != nullptr && !mapping->needs_tracker()) {
    return RunGroundTruthMapping(reader, prepare, prepare_depth, *mapping, dataset, out_dir, *device,
                                 *tracking_calibration);
  }

  auto frontend_or = Frontend::Create(config.frontend, *tracking_calibration);
  if (!frontend_or.ok()) return Fail(frontend_or.status());
  Frontend& frontend = **frontend_or;

  // Monocular priors (--priors DIR): read when a frame becomes a keyframe, brought to the tracking
  // resolution with the image's resize. With the JDSA on, a second frontend without it tracks the same
  // frames (--depth-ablation, default on) so that summary.json has the paper's "BA only" row beside
  // "BA + JDSA" (Tab. V); it has no loop closure and no map.
  if (with_priors && undistortion) {
    return Fail(absl::UnimplementedError(
        "--priors with a distorted calibration: undistort the images and priors first"));
  }
  const bool ablation_wanted = depth_ablation.empty() ? true : depth_ablation == "on";
  std::unique_ptr<Frontend> ablation;
  if (with_priors && ablation_wanted && config.frontend.use_depth_priors) {
    FrontendOptions ba_only = config.frontend;
    ba_only.use_depth_priors = false;
    auto ablation_or = Frontend::Create(ba_only, *tracking_calibration);
    if (!ablation_or.ok()) return Fail(ablation_or.status());
    ablation = *std::move(ablation_or);
  }
  auto prior_source = [&](const Frame& frame, const RgbImage& tracking_image) -> PriorSource {
    if (!with_priors) return nullptr;
    const std::string stem = std::filesystem::path(frame.source).stem().string();
    const int64_t index = frame.index;
    // Both frontends may ask for the same frame: read (or predict) it once.
    auto cache = std::make_shared<std::optional<absl::StatusOr<MonocularPriors>>>();
    std::shared_ptr<const RgbImage> image =
        prior_model != nullptr ? std::make_shared<const RgbImage>(tracking_image) : nullptr;
    return [&, stem, index, cache, image]() -> absl::StatusOr<MonocularPriors> {
      if (!cache->has_value()) {
        absl::StatusOr<MonocularPriors> read =
            prior_model != nullptr ? prior_model->Predict(*image)
                                   : ReadPriorFolderFrame(priors_dir, stem, index, config.prior_folder);
        if (read.ok() && prior_model == nullptr) read = ApplyResize(*read, *geometry);
        if (!read.ok()) {
          read = absl::Status(read.status().code(),
                              absl::StrCat("priors of ", stem, ": ", read.status().message()));
        }
        *cache = std::move(read);
      }
      return **cache;
    };
  };
  // Ground truth for the keyframe depth evaluation (with priors): poses of every frame, depth of the
  // keyframes of either frontend and of the last frame (which Finish may promote).
  Trajectory ground_truth;
  std::map<int64_t, DepthImage> keyframe_ground_truth_depth;
  std::optional<DepthImage> last_raw_depth;  // the last frame's, as read

  // Per-frame log (frames.tsv): what the motion filter saw and what the frontend decided, for diagnosis.
  std::filesystem::create_directories(out_dir);
  std::ofstream frame_log(out_dir + "/frames.tsv");
  frame_log << "# frame\ttimestamp_ns\tkeyframe\tmean_flow\tflow_weight\tstate\tkeyframes\tms\n";

  // Loop closure (paper Sec. III-B): a LoopClosure beside the frontend (or in its thread when synchronous),
  // fed with snapshots after keyframes; its corrections are applied as they arrive. loops.txt logs them.
  std::unique_ptr<LoopClosureWorker> loop_worker;
  std::unique_ptr<LoopClosure> loop_sync;
  std::ofstream loop_log;
  int64_t loops_accepted = 0, pgba_runs = 0, stale_corrections = 0;
  double pgba_seconds = 0.0;
  if (config.loop_closure) {
    auto matcher = CorrelationMatcher::Create(config.frontend.matcher);
    if (!matcher.ok()) return Fail(matcher.status());
    auto closure = LoopClosure::Create(config.loops, *std::move(matcher));
    if (!closure.ok()) return Fail(closure.status());
    if (config.loop_closure_synchronous) {
      loop_sync = *std::move(closure);
    } else {
      LoopClosureWorkerOptions worker_options;
      worker_options.apply_after_keyframes = config.loop_closure_apply_after_keyframes;
      loop_worker = std::make_unique<LoopClosureWorker>(*std::move(closure), worker_options);
    }
    loop_log.open(out_dir + "/loops.txt");
    loop_log << "# loop <query_id> <match_id> <query_time_s> <match_time_s> <flow_distance> <rotation_deg> "
                "<forward_weight> <backward_weight>\n"
                "# pgba <keyframes> <loop_edges> <factors> <failed_factors> <reprojection_cost_before> "
                "<reprojection_cost_after> <factor_cost_before> <factor_cost_after> <iterations> <seconds> "
                "<factor_seconds> <max_abs_log_scale_correction>\n";
  }
  // Applies and logs one backend output.
  auto handle_loop_output = [&](const absl::StatusOr<LoopClosureOutput>& output) -> absl::Status {
    if (!output.ok()) return output.status();
    for (const LoopEvent& e : output->accepted) {
      loop_log << absl::StrFormat("loop %d %d %.6f %.6f %.3f %.2f %.3f %.3f\n", e.query_id, e.match_id,
                                  e.query_timestamp_ns * 1e-9, e.match_timestamp_ns * 1e-9, e.flow_distance,
                                  e.rotation_deg, e.forward_mean_weight, e.backward_mean_weight);
      ++loops_accepted;
    }
    if (output->pgba.has_value()) {
      const PgbaEvent& p = *output->pgba;
      loop_log << absl::StrFormat("pgba %d %d %d %d %.6g %.6g %.6g %.6g %d %.3f %.3f %.4f\n", p.num_keyframes,
                                  p.num_loop_edges, p.num_factors, p.num_failed_factors,
                                  p.reprojection_cost_before, p.reprojection_cost_after, p.factor_cost_before,
                                  p.factor_cost_after, p.iterations, p.seconds, p.factor_seconds,
                                  p.max_scale_correction);
      ASSIGN_OR_RETURN(const bool applied,
                       frontend.ApplyWorldCorrectionsIfCurrent(p.snapshot_correction_version,
                                                               output->correction_ids, output->corrections));
      if (!applied) {
        loop_log << "# pgba result dropped: its snapshot predates the last correction\n";
        ++stale_corrections;
        return absl::OkStatus();
      }
      ++pgba_runs;
      pgba_seconds += p.seconds;
      // One global update event: the map takes every keyframe's corrected pose and depth at once.
      if (mapping != nullptr) RETURN_IF_ERROR(mapping->OnGlobalUpdate(frontend));
    }
    loop_log.flush();
    return absl::OkStatus();
  };
  // Synchronous backend step: search, then (when a PGBA became due) again with the edges.
  auto run_loop_closure_sync = [&](bool final) -> absl::Status {
    ASSIGN_OR_RETURN(FrontendSnapshot snapshot, frontend.Snapshot(loop_sync->wants_edges()));
    RETURN_IF_ERROR(handle_loop_output(loop_sync->Process(snapshot, final)));
    if (!loop_sync->wants_edges()) return absl::OkStatus();
    ASSIGN_OR_RETURN(FrontendSnapshot with_edges, frontend.Snapshot(true));
    return handle_loop_output(loop_sync->Process(with_edges, final));
  };
  // After every frame: the threaded backend's outputs that are due (loop_closure.apply_after_keyframes), and
  // after a keyframe the next snapshot; the synchronous backend runs after every keyframe.
  auto after_frame = [&](bool is_keyframe) -> absl::Status {
    if (loop_sync != nullptr) {
      const bool run = is_keyframe && frontend.state() == TrackingState::kTracking;
      return run ? run_loop_closure_sync(false) : absl::OkStatus();
    }
    if (loop_worker == nullptr) return absl::OkStatus();
    for (const auto& output : loop_worker->OnFrame()) RETURN_IF_ERROR(handle_loop_output(output));
    return is_keyframe ? LoopClosureAfterKeyframe(frontend, loop_worker.get(), handle_loop_output)
                       : absl::OkStatus();
  };
  // End of the sequence: the backend finishes, then searches the last keyframes and corrects once more.
  auto finish_loop_closure = [&]() -> absl::Status {
    if (loop_sync != nullptr) return run_loop_closure_sync(true);
    if (loop_worker == nullptr) return absl::OkStatus();
    return FinishLoopClosure(frontend, loop_worker.get(), handle_loop_output);
  };

  Timer timer;
  int64_t frames = 0;
  RgbImage last_image;  // the last tracked frame (Frontend::Finish may make it a keyframe)
  PriorSource last_priors;
  while (true) {
    auto next = reader.Next();
    if (!next.ok()) return Fail(next.status());
    if (!next->has_value()) break;
    Frame& frame = **next;
    absl::StatusOr<RgbImage> resized = prepare(std::move(frame.rgb));
    if (!resized.ok()) return Fail(resized.status());
    // The frame's ground-truth depth at tracking resolution, undistorted and resized once, and only when a
    // keyframe (of either frontend, or of the map) needs it.
    std::optional<std::optional<DepthImage>> prepared;
    auto prepared_depth = [&]() -> absl::StatusOr<std::optional<DepthImage>> {
      if (!prepared.has_value()) {
        ASSIGN_OR_RETURN(std::optional<DepthImage> depth, prepare_depth(frame.depth));
        prepared = std::move(depth);
      }
      return *prepared;
    };
    Timer frame_timer;
    const PriorSource priors = prior_source(frame, *resized);
    absl::StatusOr<TrackResult> result = frontend.Track(frame.timestamp_ns, *resized, priors);
    if (!result.ok()) {
      return Fail(
          absl::Status(result.status().code(), absl::StrCat(frame.source, ": ", result.status().message())));
    }
    if (with_priors) {
      bool keyframe = result->is_keyframe;
      if (ablation != nullptr) {
        absl::StatusOr<TrackResult> other = ablation->Track(frame.timestamp_ns, *resized, priors);
        if (!other.ok()) {
          return Fail(absl::Status(other.status().code(), absl::StrCat(frame.source, " (BA-only ablation): ",
                                                                       other.status().message())));
        }
        keyframe = keyframe || other->is_keyframe;
      }
      if (frame.world_from_camera.has_value())
        ground_truth.push_back({frame.timestamp_ns, *frame.world_from_camera});
      if (keyframe) {
        absl::StatusOr<std::optional<DepthImage>> depth = prepared_depth();
        if (!depth.ok()) return Fail(depth.status());
        if (depth->has_value()) keyframe_ground_truth_depth[frame.timestamp_ns] = **depth;
      }
      last_priors = priors;
    }
    if (mapping != nullptr) {
      // Only keyframes keep their ground-truth depth: undistort and resize just those.
      absl::StatusOr<std::optional<DepthImage>> depth =
          result->is_keyframe ? prepared_depth() : std::optional<DepthImage>();
      if (!depth.ok()) return Fail(depth.status());
      if (absl::Status s =
              mapping->OnTrackedFrame(frontend, *result, frame.timestamp_ns, *depth, frame.world_from_camera);
          !s.ok()) {
        return Fail(absl::Status(s.code(), absl::StrCat(frame.source, ": ", s.message())));
      }
    }
    if (absl::Status s = after_frame(result->is_keyframe); !s.ok()) return Fail(s);
    last_image = *std::move(resized);
    if (with_priors) last_raw_depth = std::move(frame.depth);
    frame_log << absl::StrFormat("%d\t%d\t%d\t%.3f\t%.1f\t%s\t%d\t%.1f\n", result->frame_index,
                                 frame.timestamp_ns, result->is_keyframe ? 1 : 0, result->mean_flow,
                                 result->flow_weight, TrackingStateName(result->state),
                                 frontend.num_keyframes(), frame_timer.ElapsedMilliseconds());
    ++frames;
    if (frames % 10 == 0) frame_log.flush();  // progress visible while a long run goes on
  }
  if (absl::Status s = finish_loop_closure(); !s.ok()) return Fail(s);
  const double seconds = timer.ElapsedSeconds();
  if (frames == 0) return Fail(absl::InvalidArgumentError("the dataset yielded no frames"));

  // Finish (a warm-up cut short is initialised; global BA over all keyframes), then a second pass over the frames (DROID's trajectory filler): every
  // non-keyframe is tracked again against the final keyframes around it. Not counted in fps (the online
  // poses were already produced).
  Timer global_ba_timer;
  if (absl::Status s = frontend.Finish(&last_image, last_priors); !s.ok()) return Fail(s);
  const double global_ba_seconds = global_ba_timer.ElapsedSeconds();
  if (ablation != nullptr) {
    if (absl::Status s = ablation->Finish(&last_image, last_priors); !s.ok()) return Fail(s);
  }
  if (with_priors && frontend.num_frames() > 0) {
    absl::StatusOr<std::optional<DepthImage>> depth = prepare_depth(last_raw_depth);
    if (!depth.ok()) return Fail(depth.status());
    if (depth->has_value())
      keyframe_ground_truth_depth[frontend.FullTrajectory().back().timestamp_ns] = **depth;
  }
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
  std::string mapping_json;
  if (mapping != nullptr) {
    absl::StatusOr<std::string> written = WriteMappingOutputs(*mapping, &frontend, out_dir);
    if (!written.ok()) return Fail(written.status());
    mapping_json = *written;
  }
  const FrontendStats& stats = frontend.stats();
  std::string priors_json;
  if (with_priors) {
    // HI-SLAM Tab. V's depth rows: aligned prior, BA only, BA + JDSA (rendered: mapping's
    // rendered_depth_l1_m).
    auto json = [](double value) {
      return value >= 0.0 ? absl::StrFormat("%.5f", value) : std::string("null");
    };
    double aligned_prior = -1.0, oracle_prior = -1.0, ba_only = -1.0, ba_jdsa = -1.0, ate = -1.0,
           ba_only_ate = -1.0;
    absl::StatusOr<KeyframeDepthEvaluation> evaluated =
        EvaluateKeyframeDepths(frontend, keyframe_ground_truth_depth, ground_truth);
    if (!evaluated.ok()) {
      std::fprintf(stderr, "hislam_run: keyframe depth evaluation: %s\n",
                   evaluated.status().ToString().c_str());
    } else {
      aligned_prior = evaluated->aligned_prior_l1_m;
      oracle_prior = evaluated->oracle_prior_l1_m;
      (config.frontend.use_depth_priors ? ba_jdsa : ba_only) = evaluated->estimate_l1_m;
      ate = evaluated->keyframe_ate_m;
    }
    if (ablation != nullptr) {
      absl::StatusOr<KeyframeDepthEvaluation> other =
          EvaluateKeyframeDepths(*ablation, keyframe_ground_truth_depth, ground_truth);
      if (other.ok()) {
        ba_only = other->estimate_l1_m;
        ba_only_ate = other->keyframe_ate_m;
      }
    }
    priors_json = absl::StrFormat(
        ",\n  \"priors\": \"%s\",\n  \"jdsa\": %s,\n  \"keyframes_with_depth_prior\": %d,\n"
        "  \"keyframes_with_normal_prior\": %d,\n  \"prior_failures\": %d,\n  \"last_prior_error\": \"%s\",\n"
        "  \"jdsa_calls\": %d,\n  \"jdsa_ms\": %.1f,\n  \"depth_l1_aligned_prior_m\": %s,\n"
        "  \"depth_l1_prior_aligned_to_ground_truth_m\": %s,\n"
        "  \"depth_l1_ba_only_m\": %s,\n  \"depth_l1_ba_jdsa_m\": %s,\n  \"keyframe_ate_m\": %s,\n"
        "  \"ba_only_keyframe_ate_m\": %s,\n  \"ba_only_keyframes\": %d",
        priors_dir.empty() ? prior_model_path : priors_dir,
        config.frontend.use_depth_priors ? "true" : "false", stats.keyframes_with_depth_prior,
        stats.keyframes_with_normal_prior, stats.prior_failures,
        absl::StrReplaceAll(stats.last_prior_error, {{"\"", "'"}, {"\\", "/"}}), stats.jdsa_calls,
        stats.jdsa_ms, json(aligned_prior), json(oracle_prior), json(ba_only), json(ba_jdsa), json(ate),
        json(ba_only_ate), ablation != nullptr ? ablation->num_keyframes() : 0);
    std::printf("depth_l1_aligned_prior_m %s depth_l1_ba_only_m %s depth_l1_ba_jdsa_m %s\n",
                json(aligned_prior).c_str(), json(ba_only).c_str(), json(ba_jdsa).c_str());
  }
  std::ofstream summary(out_dir + "/summary.json");
  summary << absl::StrFormat(
      "{\n  \"dataset\": \"%s\",\n  \"device\": \"%s\",\n  \"width\": %d,\n  \"height\": %d,\n"
      "  \"frames\": %d,\n  \"keyframes\": %d,\n  \"seconds\": %.3f,\n  \"fps\": %.3f,\n"
      "  \"global_ba_seconds\": %.3f,\n  \"refine_seconds\": %.3f,\n  \"motion_filter_ms\": %.1f,\n  "
      "\"matcher_ms\": %.1f,\n  \"ba_ms\": "
      "%.1f,\n  \"total_ms\": %.1f,\n  \"two_view_init\": %s,\n  \"two_view_init_message\": \"%s\",\n"
      "  \"loop_closure\": %s,\n  \"loops_accepted\": %d,\n  \"pgba_runs\": %d,\n  \"pgba_seconds\": "
      "%.3f,\n  \"stale_corrections\": %d,\n  \"loop_wait_seconds\": %.3f%s%s\n}\n",
      dataset, device->str(), tracking_calibration->width, tracking_calibration->height, frames,
      frontend.num_keyframes(), seconds, frames / seconds, global_ba_seconds, refine_seconds,
      stats.motion_filter_ms, stats.matcher_ms, stats.ba_ms, stats.total_ms,
      stats.two_view_init_used ? "true" : "false",
      absl::StrReplaceAll(stats.two_view_init_message, {{"\"", "'"}, {"\\", "/"}}),
      config.loop_closure ? "true" : "false", loops_accepted, pgba_runs, pgba_seconds, stale_corrections,
      loop_worker != nullptr ? loop_worker->waited_seconds() : 0.0, priors_json, mapping_json);
  std::printf("run_frames %lld keyframes %lld seconds %.3f fps %.3f out %s\n", static_cast<long long>(frames),
              static_cast<long long>(frontend.num_keyframes()), seconds, frames / seconds, out_dir.c_str());
  return 0;
}

}  // namespace
}  // namespace hislam

int main(int argc, char** argv) {
  hislam::ApplyCudaAllocatorDefaults();  // before any CUDA tensor and thread
  CLI::App app{"Tracks a dataset with the HI-SLAM frontend and writes trajectories and keyframe depths"};
  std::string dataset, format = "auto", calib, out_dir, device = "cpu";
  std::vector<std::string> config;
  int64_t max_frames = -1;
  int stride = 1;
  bool no_refine = false, mesh = false;
  std::string poses = "tracker", depth = "tracker", loop_closure, priors, prior_model, jdsa, depth_ablation;
  app.add_option("--dataset", dataset, "dataset folder or video file")->required();
  app.add_option("--format", format, "auto|replica|tum|scannet|folder|video")->capture_default_str();
  app.add_option("--calib", calib, "calib.txt overriding the dataset's intrinsics");
  app.add_option("--out", out_dir, "output folder")->required();
  app.add_option("--config", config,
                 "YAML configuration, repeatable (deploy/config/tracker_default.yaml, mapper_default.yaml)");
  app.add_option("--device", device, "cpu, cuda or cuda:N")->capture_default_str();
  app.add_option("--max-frames", max_frames, "stop after this many frames (-1: all)")->capture_default_str();
  app.add_flag("--no-refine", no_refine, "skip the second pass that re-tracks non-keyframes");
  app.add_flag("--mesh", mesh, "train the neural map online and write mesh.ply");
  app.add_option("--poses", poses, "map input poses: tracker|gt (gt: evaluation only)")
      ->check(CLI::IsMember({"tracker", "gt"}))
      ->capture_default_str();
  app.add_option("--depth", depth, "map input depths: tracker|gt (gt: evaluation only)")
      ->check(CLI::IsMember({"tracker", "gt"}))
      ->capture_default_str();
  app.add_option("--stride", stride, "use every n-th frame")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--loop-closure", loop_closure,
                 "on|off: loop detection and Sim(3) PGBA beside the tracker (default: the YAML's "
                 "loop_closure.enabled, on)")
      ->check(CLI::IsMember({"on", "off"}));
  app.add_option("--priors", priors,
                 "prior folder: depth/<stem>.png|npy and normal/<stem>.png|npy per frame "
                 "(common/priors/monocular_priors.h)");
  app.add_option("--prior-model", prior_model,
                 "TorchScript prior network (common/priors/prior_model.h; README: exporting Omnidata); its "
                 "input settings are the YAML's prior_model_* keys");
  app.add_option("--jdsa", jdsa,
                 "on|off: joint depth and scale adjustment with the depth priors (default: "
                 "the YAML's use_depth_priors, on)")
      ->check(CLI::IsMember({"on", "off"}));
  app.add_option("--depth-ablation", depth_ablation,
                 "on|off: with --priors and the JDSA on, also track without the JDSA for the BA-only depth "
                 "row of summary.json (default on)")
      ->check(CLI::IsMember({"on", "off"}));
  CLI11_PARSE(app, argc, argv);
  return hislam::Run(dataset, format, calib, out_dir, config, device, max_frames, stride, !no_refine, mesh,
                     poses == "gt", depth == "gt", loop_closure, priors, prior_model, jdsa, depth_ablation);
}
