// hislam_bench_mapper: speed and accuracy of the neural map on a generated room (a benchmark, not a test).
//
//   hislam_bench_mapper [--device cpu|cuda] [--width 320 --height 240] [--frames 300] [--seed 7]
//                       [--keyframe-every 10] [--iterations-per-keyframe 10] [--final-iterations 0]
//                       [--rays 2048] [--voxel 0.02] [--log2-table-size 16] [--eval-samples 200000]
//                       [--mesh-out mesh.ply]
//
// The map is fed ground-truth poses and depths (the paper's GT-pose setting), one keyframe every
// --keyframe-every frames, running the online schedule (paper: 10 iterations per keyframe) after each one.
// Prints `key value` lines: mapping_ms_per_10_iterations (the paper's 74 ms figure), iterations, keyframes,
// mesh_extraction_ms (marching cubes + colours + culling), mesh vertices / faces, the reconstruction metrics
// against the generator's ground-truth mesh (accuracy_cm, completion_cm, completion_ratio_pct at 5 cm) and
// against its part the frames saw (seen_*),
// the rendered depth L1 at the keyframes (metres) and the peak resident memory of the process.
#include <sys/resource.h>
#include <torch/cuda.h>
#include <torch/types.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "common/camera/image_tensor.h"
#include "common/core/allocator.h"
#include "common/core/timer.h"
#include "common/eval/mesh_metrics.h"
#include "common/io/ply_io.h"
#include "common/mapping/neural_map.h"
#include "common/meshing/mesh_culling.h"
#include "common/synth/sequence.h"

namespace hislam {
namespace {

void Sync(torch::Device device) {
  if (device.is_cuda()) torch::cuda::synchronize();
}

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "hislam_bench_mapper: %s\n", status.ToString().c_str());
  return 1;
}

struct BenchArgs {
  std::string device = "cpu";
  int width = 320, height = 240, frames = 300, seed = 7, keyframe_every = 10;
  int iterations_per_keyframe = 10, final_iterations = 0, log2_table_size = 16;
  int64_t rays = 2048, eval_samples = 200000;
  int gt_cull_stride = 3;
  double voxel = 0.02;
  std::string mesh_out;
};

int Run(const BenchArgs& args) {
  TuneAllocatorForLargeTensors();
  const torch::Device device(args.device);
  if (device.is_cuda() && !torch::cuda::is_available()) return Fail(absl::FailedPreconditionError("no CUDA"));
  SynthOptions synth;
  synth.seed = args.seed;
  synth.num_frames = args.frames;
  synth.camera.width = args.width;
  synth.camera.height = args.height;
  auto sequence_or = SyntheticSequence::Create(synth);
  if (!sequence_or.ok()) return Fail(sequence_or.status());
  const SyntheticSequence& sequence = **sequence_or;
  std::vector<SynthFrame> keyframes;
  for (int i = 0; i < args.frames; i += args.keyframe_every) {
    auto frame = sequence.RenderFrame(i);
    if (!frame.ok()) return Fail(frame.status());
    keyframes.push_back(*std::move(frame));
  }

  NeuralMapOptions options;
  options.rays_per_iteration = args.rays;
  options.iterations_per_keyframe = args.iterations_per_keyframe;
  options.field.hash_grid.log2_table_size = args.log2_table_size;
  options.meshing.voxel_size = static_cast<float>(args.voxel);
  torch::manual_seed(static_cast<uint64_t>(args.seed));
  auto map_or = NeuralMap::Create(options, sequence.calibration(), device);
  if (!map_or.ok()) return Fail(map_or.status());
  NeuralMap& map = **map_or;

  double optimize_ms = 0.0;
  int64_t iterations = 0;
  MapIterationSummary last;
  for (size_t k = 0; k < keyframes.size(); ++k) {
    MapKeyframe keyframe;
    keyframe.id = static_cast<int64_t>(k);
    keyframe.world_from_camera = keyframes[k].world_from_camera;
    keyframe.image = RgbImageToTensor(keyframes[k].rgb);
    keyframe.depth = DepthImageToTensor(keyframes[k].depth);
    if (absl::Status s = map.UpsertKeyframe(keyframe); !s.ok()) return Fail(s);
    Sync(device);
    Timer timer;
    absl::StatusOr<MapIterationSummary> summary = map.RunPendingIterations();
    if (!summary.ok()) return Fail(summary.status());
    Sync(device);
    optimize_ms += timer.ElapsedMilliseconds();
    iterations += summary->iterations;
    if (summary->iterations > 0) last = *summary;
    std::fprintf(stderr, "keyframe %zu: %d iterations %.0f ms, loss %.4f\n", k, summary->iterations,
                 summary->milliseconds, summary->total);
  }
  if (args.final_iterations > 0) {
    Timer timer;
    absl::StatusOr<MapIterationSummary> summary = map.Optimize(args.final_iterations);
    if (!summary.ok()) return Fail(summary.status());
    Sync(device);
    optimize_ms += timer.ElapsedMilliseconds();
    iterations += summary->iterations;
    last = *summary;
  }
  Sync(device);
  Timer mesh_timer;
  absl::StatusOr<TriangleMesh> mesh = map.ExtractMesh();
  if (!mesh.ok()) return Fail(mesh.status());
  const double mesh_ms = mesh_timer.ElapsedMilliseconds();
  std::fprintf(stderr, "mesh: %.0f ms\n", mesh_ms);
  if (!args.mesh_out.empty()) {
    if (absl::Status s = WritePly(args.mesh_out, *mesh); !s.ok()) return Fail(s);
  }
  std::printf("device %s\n", device.str().c_str());
  std::printf("keyframes %zu\n", keyframes.size());
  std::printf("iterations %lld\n", static_cast<long long>(iterations));
  std::printf("bounds_growths %lld\n", static_cast<long long>(map.stats().bounds_growths));
  std::printf("mapping_ms_per_10_iterations %.2f\n", iterations > 0 ? 10.0 * optimize_ms / iterations : 0.0);
  std::printf("last_loss_total %.5f\n", last.total);
  std::printf("last_loss_sdf %.6f\n", last.sdf);
  std::printf("last_loss_colour %.5f\n", last.colour);
  std::printf("mesh_extraction_ms %.1f\n", mesh_ms);
  std::printf("mesh_vertices %zu\n", mesh->vertices.size());
  std::printf("mesh_faces %zu\n", mesh->faces.size());
  std::vector<std::pair<Se3d, const DepthImage*>> views;
  for (const SynthFrame& frame : keyframes) views.push_back({frame.world_from_camera, &frame.depth});
  absl::StatusOr<RenderedDepthError> depth_error = EvaluateRenderedDepth(map, views);
  if (!depth_error.ok()) return Fail(depth_error.status());
  std::printf("rendered_depth_l1_m %.4f\n", depth_error->l1_m);
  std::printf("rendered_depth_pixels %lld\n", static_cast<long long>(depth_error->pixels));
  if (args.eval_samples > 0 && !mesh->faces.empty()) {
    MeshMetricsOptions metrics_options;
    metrics_options.num_samples = args.eval_samples;
    const TriangleMesh truth = sequence.GroundTruthMesh();
    absl::StatusOr<MeshMetrics> metrics = EvaluateMesh(*mesh, truth, metrics_options);
    if (!metrics.ok()) return Fail(metrics.status());
    std::printf("accuracy_cm %.3f\n", metrics->accuracy_cm);
    std::printf("completion_cm %.3f\n", metrics->completion_cm);
    std::printf("completion_ratio_pct %.2f\n", metrics->completion_ratio_pct);
    // The ground truth restricted to the surfaces the camera saw (every --gt-cull-stride-th frame's frustum
    // and depth): the generator's room has surfaces no frame observes (object bottoms, most of the ceiling).
    if (args.gt_cull_stride > 0) {
      std::vector<SynthFrame> seen_frames;
      for (int i = 0; i < args.frames; i += args.gt_cull_stride) {
        auto frame = sequence.RenderFrame(i);
        if (!frame.ok()) return Fail(frame.status());
        seen_frames.push_back(*std::move(frame));
      }
      std::vector<CullingKeyframe> seen;
      for (const SynthFrame& f : seen_frames) seen.push_back({f.world_from_camera, &f.depth});
      absl::StatusOr<TriangleMesh> visible = CullMesh(truth, seen, sequence.calibration());
      if (!visible.ok()) return Fail(visible.status());
      absl::StatusOr<MeshMetrics> seen_metrics = EvaluateMesh(*mesh, *visible, metrics_options);
      if (!seen_metrics.ok()) return Fail(seen_metrics.status());
      std::printf("seen_accuracy_cm %.3f\n", seen_metrics->accuracy_cm);
      std::printf("seen_completion_cm %.3f\n", seen_metrics->completion_cm);
      std::printf("seen_completion_ratio_pct %.2f\n", seen_metrics->completion_ratio_pct);
    }
  }
  struct rusage usage;
  getrusage(RUSAGE_SELF, &usage);
  std::printf("peak_rss_mb %.1f\n", usage.ru_maxrss / 1024.0);
  return 0;
}

}  // namespace
}  // namespace hislam

int main(int argc, char** argv) {
  hislam::ApplyCudaAllocatorDefaults();  // before any CUDA tensor and thread
  hislam::BenchArgs args;
  CLI::App app{"Speed and accuracy of the HI-SLAM neural map on a generated room (ground-truth poses/depth)"};
  app.add_option("--device", args.device, "cpu or cuda")->capture_default_str();
  app.add_option("--width", args.width, "image width")->capture_default_str();
  app.add_option("--height", args.height, "image height")->capture_default_str();
  app.add_option("--frames", args.frames, "frames of the generated loop")->capture_default_str();
  app.add_option("--seed", args.seed, "generator seed")->capture_default_str();
  app.add_option("--keyframe-every", args.keyframe_every, "one keyframe every n frames")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--iterations-per-keyframe", args.iterations_per_keyframe, "online schedule (paper: 10)")
      ->capture_default_str();
  app.add_option("--final-iterations", args.final_iterations, "extra iterations before meshing")
      ->capture_default_str();
  app.add_option("--rays", args.rays, "rays per iteration (paper: 2048)")->capture_default_str();
  app.add_option("--voxel", args.voxel, "marching cubes voxel (m)")->capture_default_str();
  app.add_option("--log2-table-size", args.log2_table_size, "hash table size (log2)")->capture_default_str();
  app.add_option("--eval-samples", args.eval_samples, "points per mesh for the metrics (0: skip)")
      ->capture_default_str();
  app.add_option("--gt-cull-stride", args.gt_cull_stride,
                 "also evaluate against the ground truth seen by every n-th frame (0: skip)")
      ->capture_default_str();
  app.add_option("--mesh-out", args.mesh_out, "write the mesh here (PLY)");
  CLI11_PARSE(app, argc, argv);
  return hislam::Run(args);
}
