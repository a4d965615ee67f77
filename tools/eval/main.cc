// hislam_eval: trajectory (ATE / RPE), mesh (accuracy / completion / F-score) and depth L1 metrics with the
// protocols of the papers HI-SLAM compares against. Results go to stdout as `key value` lines (and optionally
// JSON); errors go to stderr with a non-zero exit code.
//
//   hislam_eval ate   --gt GT.txt|GT.log --est EST.txt [--align sim3|se3|none] [--max-dt 0.01]
//                     [--gt-fps 30] [--segment-frames N] [--json FILE]
//   hislam_eval mesh  --est EST.ply --gt GT.ply [--samples 200000] [--threshold 0.05] [--transform T.txt]
//                     [--seed 0] [--observed-from DATASET [--observed-format auto] [--observed-stride 1]]
//                     [--json FILE]
//   hislam_eval depth --est DIR --gt DIR [--est-scale 6553.5] [--gt-scale 6553.5] [--per-file] [--json FILE]
//   hislam_eval loops --gt GT.txt --loops loops.txt [--max-distance 1.0] [--max-angle 45] [--json FILE]
#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/timer.h"
#include "common/datasets/dataset_factory.h"
#include "common/eval/depth_metrics.h"
#include "common/eval/loop_metrics.h"
#include "common/eval/mesh_metrics.h"
#include "common/eval/trajectory_metrics.h"
#include "common/eval/view_coverage.h"
#include "common/io/trajectory_io.h"

namespace hislam {
namespace {

// Shortest text that reads back to the same double (JSON and the key-value lines).
std::string Num(double value) {
  if (!std::isfinite(value)) return "nan";
  for (int precision = 6; precision <= 17; ++precision) {
    const std::string text = absl::StrFormat("%.*g", precision, value);
    if (std::strtod(text.c_str(), nullptr) == value) return text;
  }
  return absl::StrFormat("%.17g", value);
}

std::string JsonNum(double value) { return std::isfinite(value) ? Num(value) : "null"; }

std::string JsonString(const std::string& text) {
  std::string out = "\"";
  for (const char c : text) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      out += absl::StrFormat("\\u%04x", static_cast<int>(static_cast<unsigned char>(c)));
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string StatsJson(const ErrorStatistics& s) {
  return absl::StrCat("{\"count\": ", s.count, ", \"rmse\": ", JsonNum(s.rmse),
                      ", \"mean\": ", JsonNum(s.mean), ", \"median\": ", JsonNum(s.median),
                      ", \"std\": ", JsonNum(s.std), ", \"min\": ", JsonNum(s.min),
                      ", \"max\": ", JsonNum(s.max), ", \"sse\": ", JsonNum(s.sse), "}");
}

absl::Status WriteJson(const std::string& path, const std::string& json) {
  if (path.empty()) return absl::OkStatus();
  std::ofstream file(path);
  file << json << "\n";
  file.close();
  if (!file) return absl::UnavailableError(absl::StrCat(path, ": cannot write JSON output"));
  return absl::OkStatus();
}

int Fail(const char* command, const absl::Status& status) {
  std::fprintf(stderr, "hislam_eval %s: error: %s\n", command, std::string(status.message()).c_str());
  return 1;
}

struct AteArgs {
  std::string gt, est, align = "sim3", json, write_alignment;
  double max_dt = 0.01;
  double t_offset = 0.0;
  double gt_fps = 30.0;  // timestamps of a Redwood .log reference: frame index / fps
  int64_t segment_frames = 0;  // > 0: also the ATE with each piece of this many reference poses aligned alone
};

absl::StatusOr<Trajectory> ReadReference(const AteArgs& args) {
  if (absl::EndsWith(args.gt, ".log")) return ReadRedwoodLogTrajectory(args.gt, args.gt_fps);
  return ReadTumTrajectory(args.gt);
}

int RunAte(const AteArgs& args) {
  absl::StatusOr<TrajectoryAlignment> alignment = ParseTrajectoryAlignment(args.align);
  if (!alignment.ok()) return Fail("ate", alignment.status());
  TrajectoryEvaluationOptions options;
  options.alignment = *alignment;
  options.association.max_time_difference_s = args.max_dt;
  options.association.time_offset_s = args.t_offset;
  absl::StatusOr<Trajectory> reference = ReadReference(args);
  if (!reference.ok()) return Fail("ate", reference.status());
  absl::StatusOr<Trajectory> estimate = ReadTumTrajectory(args.est);
  if (!estimate.ok()) return Fail("ate", estimate.status());
  absl::StatusOr<TrajectoryEvaluation> result = EvaluateTrajectory(*reference, *estimate, options);
  if (!result.ok()) return Fail("ate", result.status());
  const ErrorStatistics& ate = result->ate_m;
  const ErrorStatistics& rpe = result->rpe_translation_m;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::printf("ate_rmse_m %s\n", Num(ate.rmse).c_str());
  std::printf("ate_mean_m %s\n", Num(ate.mean).c_str());
  std::printf("ate_median_m %s\n", Num(ate.median).c_str());
  std::printf("ate_std_m %s\n", Num(ate.std).c_str());
  std::printf("ate_min_m %s\n", Num(ate.min).c_str());
  std::printf("ate_max_m %s\n", Num(ate.max).c_str());
  std::printf("ate_sse_m2 %s\n", Num(ate.sse).c_str());
  std::printf("matched %lld\n", static_cast<long long>(result->matched()));
  std::printf("scale %s\n", Num(result->scale()).c_str());
  std::printf("rpe_trans_rmse_m %s\n", Num(rpe.count > 0 ? rpe.rmse : nan).c_str());
  std::printf("rpe_trans_mean_m %s\n", Num(rpe.count > 0 ? rpe.mean : nan).c_str());
  std::printf("rpe_pairs %lld\n", static_cast<long long>(rpe.count));
  if (!args.write_alignment.empty()) {
    // The same 4x4 format as hislam_run's mesh_gt_from_map.txt, so that a mesh in the estimate's frame (the
    // services' meshes) can be scored with `hislam_eval mesh --transform`.
    std::ofstream file(args.write_alignment);
    file << "# reference_from_estimate similarity (row-major 4x4): hislam_eval mesh --transform\n";
    const Eigen::Matrix4d m = result->reference_from_estimate.Matrix();
    for (int r = 0; r < 4; ++r)
      file << absl::StrFormat("%.9g %.9g %.9g %.9g\n", m(r, 0), m(r, 1), m(r, 2), m(r, 3));
    if (!file) return Fail("ate", absl::InternalError("cannot write " + args.write_alignment));
  }

  std::string segments_json;
  if (args.segment_frames > 0) {
    absl::StatusOr<std::vector<TrajectorySegment>> segments =
        EvaluateTrajectorySegments(*reference, *estimate, args.segment_frames, options);
    if (!segments.ok()) return Fail("ate", segments.status());
    for (const TrajectorySegment& segment : *segments) {
      const double rmse = segment.evaluated ? segment.evaluation.ate_m.rmse : std::nan("");
      std::printf("segment_ate_rmse_m %lld-%lld %s matched %lld\n",
                  static_cast<long long>(segment.first_reference),
                  static_cast<long long>(segment.last_reference), Num(rmse).c_str(),
                  static_cast<long long>(segment.evaluation.matched()));
      absl::StrAppend(&segments_json, segments_json.empty() ? "" : ", ",
                      "{\"first_reference\": ", segment.first_reference,
                      ", \"last_reference\": ", segment.last_reference,
                      ", \"matched\": ", segment.evaluation.matched(), ", \"ate_m\": ",
                      segment.evaluated ? StatsJson(segment.evaluation.ate_m) : std::string("null"), "}");
    }
    const ErrorStatistics pooled = PooledAte(*segments);
    std::printf("segments_ate_rmse_m %s\n", Num(pooled.count > 0 ? pooled.rmse : std::nan("")).c_str());
    segments_json =
        absl::StrCat(", \"segment_frames\": ", args.segment_frames, ", \"segments\": [", segments_json,
                     "], \"segments_ate_m\": ", pooled.count > 0 ? StatsJson(pooled) : std::string("null"));
  }

  const Eigen::Matrix4d t = result->reference_from_estimate.Matrix();
  std::string matrix;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) absl::StrAppend(&matrix, (r || c) ? ", " : "", JsonNum(t(r, c)));
  }
  const std::string json = absl::StrCat(
      "{\"reference\": ", JsonString(args.gt), ", \"estimate\": ", JsonString(args.est),
      ", \"alignment\": \"", TrajectoryAlignmentName(options.alignment),
      "\", \"max_dt_s\": ", JsonNum(args.max_dt), ", \"t_offset_s\": ", JsonNum(args.t_offset),
      ", \"reference_poses\": ", result->reference_poses, ", \"estimate_poses\": ", result->estimate_poses,
      ", \"matched\": ", result->matched(), ", \"scale\": ", JsonNum(result->scale()),
      ", \"reference_from_estimate\": [", matrix, "], \"ate_m\": ", StatsJson(ate),
      ", \"rpe_translation_m\": ", StatsJson(rpe), segments_json, "}");
  if (absl::Status status = WriteJson(args.json, json); !status.ok()) return Fail("ate", status);
  return 0;
}

struct MeshArgs {
  std::string est, gt, transform, json;
  std::string observed_from, observed_format = "auto";
  int observed_stride = 1;
  int64_t samples = 200000;
  double threshold = 0.05;
  uint64_t seed = 0;
};

int RunMesh(const MeshArgs& args) {
  MeshMetricsOptions options;
  options.num_samples = args.samples;
  options.threshold_m = args.threshold;
  options.seed = args.seed;
  if (!args.transform.empty()) {
    absl::StatusOr<Eigen::Matrix4d> transform = ReadTransformFile(args.transform);
    if (!transform.ok()) return Fail("mesh", transform.status());
    options.estimate_transform = *transform;
  }
  // Completion on the observed ground truth: the dataset's ground-truth depths and poses say which
  // ground-truth samples any frame saw.
  if (!args.observed_from.empty()) {
    options.ground_truth_mask =
        [&args](const std::vector<Eigen::Vector3d>& samples) -> absl::StatusOr<std::vector<bool>> {
      DatasetOptions dataset;
      dataset.load_depth = true;
      dataset.load_ground_truth = true;
      absl::StatusOr<std::unique_ptr<DatasetReader>> reader =
          CreateDatasetReader(args.observed_format, args.observed_from, dataset);
      if (!reader.ok()) return reader.status();
      ViewCoverageOptions coverage;
      coverage.view_stride = args.observed_stride;
      return ObservedPoints(samples, **reader, coverage);
    };
  }
  const Timer timer;
  absl::StatusOr<MeshMetrics> m = EvaluateMeshFiles(args.est, args.gt, options);
  if (!m.ok()) return Fail("mesh", m.status());
  // The share of the ground truth that completion was scored on (100 without --observed-from).
  const double observed_pct = 100.0 * static_cast<double>(m->ground_truth_scored_samples) /
                              static_cast<double>(m->ground_truth_samples);
  std::printf("acc_cm %.4f comp_cm %.4f comp_ratio_pct %.4f precision %.4f recall %.4f fscore %.4f\n",
              m->accuracy_cm, m->completion_cm, m->completion_ratio_pct, m->precision_pct, m->recall_pct,
              m->fscore_pct);
  if (!args.observed_from.empty()) {
    std::printf("gt_observed_pct %.4f gt_scored_samples %lld\n", observed_pct,
                static_cast<long long>(m->ground_truth_scored_samples));
  }
  std::fprintf(stderr, "hislam_eval mesh: %lld + %lld samples, %.3f s\n",
               static_cast<long long>(m->estimate_samples), static_cast<long long>(m->ground_truth_samples),
               timer.ElapsedSeconds());
  const std::string json = absl::StrCat(
      "{\"estimate\": ", JsonString(args.est), ", \"ground_truth\": ", JsonString(args.gt),
      ", \"samples\": ", args.samples, ", \"threshold_m\": ", JsonNum(args.threshold),
      ", \"seed\": ", args.seed, ", \"accuracy_cm\": ", JsonNum(m->accuracy_cm),
      ", \"completion_cm\": ", JsonNum(m->completion_cm),
      ", \"completion_ratio_pct\": ", JsonNum(m->completion_ratio_pct),
      ", \"precision_pct\": ", JsonNum(m->precision_pct), ", \"recall_pct\": ", JsonNum(m->recall_pct),
      ", \"fscore_pct\": ", JsonNum(m->fscore_pct),
      args.observed_from.empty() ? std::string()
                                 : absl::StrCat(", \"observed_from\": ", JsonString(args.observed_from),
                                                ", \"gt_observed_pct\": ", JsonNum(observed_pct),
                                                ", \"gt_scored_samples\": ", m->ground_truth_scored_samples),
      "}");
  if (absl::Status status = WriteJson(args.json, json); !status.ok()) return Fail("mesh", status);
  return 0;
}

struct DepthArgs {
  std::string est, gt, json;
  double est_scale = 6553.5, gt_scale = 6553.5;
  bool per_file = false;
  bool include_est_holes = false;
};

int RunDepth(const DepthArgs& args) {
  DepthL1Options options;
  options.estimate_units_per_meter = args.est_scale;
  options.ground_truth_units_per_meter = args.gt_scale;
  options.require_valid_estimate = !args.include_est_holes;
  absl::StatusOr<DepthL1Result> r = EvaluateDepthDirectories(args.est, args.gt, options);
  if (!r.ok()) return Fail("depth", r.status());
  if (args.per_file) {
    for (const DepthFileL1& f : r->files) {
      std::printf("file %s l1_cm %s valid_pixels %lld\n", f.name.c_str(), Num(f.l1_cm).c_str(),
                  static_cast<long long>(f.valid_pixels));
    }
  }
  std::printf("depth_l1_cm %s\n", Num(r->frame_mean_l1_cm).c_str());
  std::printf("depth_l1_pixel_mean_cm %s\n", Num(r->pixel_mean_l1_cm).c_str());
  std::printf("matched %lld\n", static_cast<long long>(r->matched_files()));
  std::printf("valid_pixels %lld\n", static_cast<long long>(r->valid_pixels));
  if (r->unmatched_estimate_files > 0 || r->unmatched_ground_truth_files > 0) {
    std::fprintf(stderr, "hislam_eval depth: %lld estimate and %lld ground-truth PNGs have no counterpart\n",
                 static_cast<long long>(r->unmatched_estimate_files),
                 static_cast<long long>(r->unmatched_ground_truth_files));
  }
  std::string files;
  for (const DepthFileL1& f : r->files) {
    absl::StrAppend(&files, files.empty() ? "" : ", ", "{\"name\": ", JsonString(f.name),
                    ", \"l1_cm\": ", JsonNum(f.l1_cm), ", \"valid_pixels\": ", f.valid_pixels, "}");
  }
  const std::string json = absl::StrCat(
      "{\"estimate_dir\": ", JsonString(args.est), ", \"ground_truth_dir\": ", JsonString(args.gt),
      ", \"estimate_units_per_meter\": ", JsonNum(args.est_scale),
      ", \"ground_truth_units_per_meter\": ", JsonNum(args.gt_scale),
      ", \"require_valid_estimate\": ", options.require_valid_estimate ? "true" : "false",
      ", \"depth_l1_cm\": ", JsonNum(r->frame_mean_l1_cm),
      ", \"depth_l1_pixel_mean_cm\": ", JsonNum(r->pixel_mean_l1_cm), ", \"matched\": ", r->matched_files(),
      ", \"valid_pixels\": ", r->valid_pixels,
      ", \"unmatched_estimate_files\": ", r->unmatched_estimate_files,
      ", \"unmatched_ground_truth_files\": ", r->unmatched_ground_truth_files, ", \"files\": [", files, "]}");
  if (absl::Status status = WriteJson(args.json, json); !status.ok()) return Fail("depth", status);
  return 0;
}

struct LoopArgs {
  std::string gt, loops, json;
  double max_distance = 1.0, max_angle = 45.0, max_dt = 0.01;
};

int RunLoops(const LoopArgs& args) {
  absl::StatusOr<Trajectory> reference = ReadTumTrajectory(args.gt);
  if (!reference.ok()) return Fail("loops", reference.status());
  absl::StatusOr<std::vector<LoopPair>> pairs = ReadLoopPairs(args.loops);
  if (!pairs.ok()) return Fail("loops", pairs.status());
  LoopMetricsOptions options;
  options.max_distance_m = args.max_distance;
  options.max_angle_deg = args.max_angle;
  options.max_time_difference_s = args.max_dt;
  absl::StatusOr<LoopMetrics> metrics = EvaluateLoops(*reference, *pairs, options);
  if (!metrics.ok()) return Fail("loops", metrics.status());
  std::string pairs_json;
  for (const LoopPairEvaluation& e : metrics->pairs) {
    std::printf("loop %s %s distance_m %s angle_deg %s %s\n", Num(e.pair.query_timestamp_ns * 1e-9).c_str(),
                Num(e.pair.match_timestamp_ns * 1e-9).c_str(), Num(e.distance_m).c_str(),
                Num(e.angle_deg).c_str(),
                !e.associated ? "unassociated"
                : e.is_true   ? "true"
                              : "false");
    absl::StrAppend(&pairs_json, pairs_json.empty() ? "" : ", ",
                    "{\"query_time_s\": ", JsonNum(e.pair.query_timestamp_ns * 1e-9),
                    ", \"match_time_s\": ", JsonNum(e.pair.match_timestamp_ns * 1e-9),
                    ", \"distance_m\": ", JsonNum(e.distance_m), ", \"angle_deg\": ", JsonNum(e.angle_deg),
                    ", \"associated\": ", e.associated ? "true" : "false",
                    ", \"true\": ", e.is_true ? "true" : "false", "}");
  }
  std::printf("loops %zu\ntrue_loops %lld\nfalse_loops %lld\nunassociated %lld\n", metrics->pairs.size(),
              static_cast<long long>(metrics->true_loops), static_cast<long long>(metrics->false_loops),
              static_cast<long long>(metrics->unassociated));
  const std::string json =
      absl::StrCat("{\"reference\": ", JsonString(args.gt), ", \"loops_file\": ", JsonString(args.loops),
                   ", \"max_distance_m\": ", JsonNum(args.max_distance),
                   ", \"max_angle_deg\": ", JsonNum(args.max_angle), ", \"loops\": ", metrics->pairs.size(),
                   ", \"true_loops\": ", metrics->true_loops, ", \"false_loops\": ", metrics->false_loops,
                   ", \"unassociated\": ", metrics->unassociated, ", \"pairs\": [", pairs_json, "]}");
  if (absl::Status status = WriteJson(args.json, json); !status.ok()) return Fail("loops", status);
  return 0;
}

}  // namespace
}  // namespace hislam

int main(int argc, char** argv) {
  using namespace hislam;
  CLI::App app{"HI-SLAM evaluation: trajectory (evo protocol), mesh (iMAP / NICE-SLAM protocol), depth L1"};
  app.require_subcommand(1);

  AteArgs ate;
  CLI::App* ate_cmd = app.add_subcommand(
      "ate", "ATE like `evo_ape tum GT EST -as` (and RPE like `evo_rpe tum GT EST -as`, delta 1 frame)");
  ate_cmd
      ->add_option("--gt", ate.gt,
                   "reference TUM trajectory (timestamp tx ty tz qx qy qz qw), or a Redwood/Open3D .log")
      ->required();
  ate_cmd->add_option("--gt-fps", ate.gt_fps, "frame rate of a .log reference: timestamp = frame index / fps")
      ->capture_default_str();
  ate_cmd->add_option("--est", ate.est, "estimated TUM trajectory")->required();
  ate_cmd->add_option("--align", ate.align, "alignment: sim3 (evo -as), se3 (evo -a) or none")
      ->capture_default_str();
  ate_cmd
      ->add_option("--max-dt", ate.max_dt, "max. timestamp difference for association, s (evo --t_max_diff)")
      ->capture_default_str();
  ate_cmd->add_option("--t-offset", ate.t_offset, "seconds added to the estimate's stamps (evo --t_offset)")
      ->capture_default_str();
  ate_cmd
      ->add_option("--segment-frames", ate.segment_frames,
                   "also the ATE with the reference cut into pieces of this many poses, each aligned alone "
                   "(references assembled from fragments, e.g. Open3D's 100-frame fragments); 0: off")
      ->capture_default_str()
      ->check(CLI::Validator(
          [](std::string& value) {
            const long long n = std::atoll(value.c_str());
            return n == 0 || n >= 3 ? std::string() : std::string("must be 0 or at least 3");
          },
          "0 or >= 3"));
  ate_cmd->add_option("--json", ate.json, "also write the results as JSON to this file");
  ate_cmd->add_option("--write-alignment", ate.write_alignment,
                      "write the fitted reference_from_estimate similarity (4x4) to this file");

  MeshArgs mesh;
  CLI::App* mesh_cmd =
      app.add_subcommand("mesh", "accuracy / completion / ratio / F-score (iMAP, NICE-SLAM)");
  mesh_cmd->add_option("--est", mesh.est, "reconstructed mesh (PLY)")->required();
  mesh_cmd->add_option("--gt", mesh.gt, "ground-truth mesh (PLY)")->required();
  mesh_cmd->add_option("--samples", mesh.samples, "points sampled on each mesh")->capture_default_str();
  mesh_cmd->add_option("--threshold", mesh.threshold, "distance threshold, m")->capture_default_str();
  mesh_cmd->add_option("--transform", mesh.transform,
                       "text file, 16 numbers: 4x4 gt_from_estimate, row-major");
  mesh_cmd->add_option("--seed", mesh.seed, "sampling seed")->capture_default_str();
  mesh_cmd->add_option("--observed-from", mesh.observed_from,
                       "score completion / recall on the ground truth this dataset's frames observe (its "
                       "ground-truth depths and poses); accuracy / precision stay against the whole mesh");
  mesh_cmd->add_option("--observed-format", mesh.observed_format, "format of --observed-from")
      ->capture_default_str();
  mesh_cmd->add_option("--observed-stride", mesh.observed_stride, "use every N-th frame of --observed-from")
      ->capture_default_str();
  mesh_cmd->add_option("--json", mesh.json, "also write the results as JSON to this file");

  LoopArgs loops;
  CLI::App* loops_cmd = app.add_subcommand(
      "loops", "detected loop pairs (hislam_run's loops.txt) checked against the ground-truth poses");
  loops_cmd->add_option("--gt", loops.gt, "reference TUM trajectory")->required();
  loops_cmd->add_option("--loops", loops.loops, "loops.txt of hislam_run --loop-closure on")->required();
  loops_cmd->add_option("--max-distance", loops.max_distance, "true loop: camera centres within this, m")
      ->capture_default_str();
  loops_cmd->add_option("--max-angle", loops.max_angle, "true loop: optical axes within this, degrees")
      ->capture_default_str();
  loops_cmd->add_option("--max-dt", loops.max_dt, "timestamp association tolerance, s")
      ->capture_default_str();
  loops_cmd->add_option("--json", loops.json, "also write the results as JSON to this file");

  DepthArgs depth;
  CLI::App* depth_cmd = app.add_subcommand("depth", "depth L1 in cm over two directories of 16-bit PNGs");
  depth_cmd->add_option("--est", depth.est, "directory of estimated depth PNGs")->required();
  depth_cmd->add_option("--gt", depth.gt, "directory of ground-truth depth PNGs (matched by file name)")
      ->required();
  depth_cmd->add_option("--est-scale", depth.est_scale, "estimate units per metre")->capture_default_str();
  depth_cmd->add_option("--gt-scale", depth.gt_scale, "ground-truth units per metre")->capture_default_str();
  depth_cmd->add_flag("--per-file", depth.per_file, "print one line per matched file");
  depth_cmd->add_flag("--include-est-holes", depth.include_est_holes,
                      "count pixels where only the ground truth is valid, as |0 - gt|");
  depth_cmd->add_option("--json", depth.json, "also write the results as JSON to this file");

  CLI11_PARSE(app, argc, argv);
  if (ate_cmd->parsed()) return RunAte(ate);
  if (mesh_cmd->parsed()) return RunMesh(mesh);
  if (depth_cmd->parsed()) return RunDepth(depth);
  if (loops_cmd->parsed()) return RunLoops(loops);
  return 2;
}
