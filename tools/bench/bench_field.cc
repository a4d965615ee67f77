// hislam_bench_field: one map-optimisation iteration of the neural field at the paper's settings (Sec. IV-A:
// 2048 rays x (11 + 32) samples, 16 levels, table 2^16, base 16, 4 cm finest cell, two 32-unit MLPs): sample
// depths, query the field with SDF gradients (normals), render, the five losses, backward, Adam step (the
// mapper's FlatAdam, or torch::optim::Adam with --torch-adam, to compare).
// Prints machine-readable `key value` lines; the timings are means over --iterations after --warmup.
// With --pipelined nothing synchronises inside the timed loop (the mapper's way) and only iteration_ms is
// measured, from the first timed iteration's start to the device finishing the last. forward_ms splits
// into query_ms (the field with its SDF gradient) and render_loss_ms. With
// --profile-iterations N (builds with the pipeline library), N more iterations run under the operator
// profiler and its tables follow (tools/bench/profile_print.h).
#include <torch/cuda.h>
#include <torch/optim/adam.h>
#include <torch/types.h>
#include <torch/utils.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <optional>
#include <string>

#include "common/core/allocator.h"
#include "common/core/timer.h"
#include "common/mapping/flat_adam.h"
#include "common/mapping/hash_grid_kernels.h"
#include "common/mapping/mapping_losses.h"
#include "common/mapping/neural_field.h"
#include "common/mapping/rendering_loss_kernels.h"
#include "common/mapping/volume_rendering.h"
#ifdef HISLAM_BENCH_PROFILE
#include "tools/bench/profile_print.h"
#endif

namespace {

void Sync(const torch::Device& device) {
  if (device.is_cuda()) torch::cuda::synchronize();
}

template <typename T>
T OrDie(absl::StatusOr<T> value) {
  if (!value.ok()) {
    std::fprintf(stderr, "hislam_bench_field: %s\n", value.status().ToString().c_str());
    std::exit(1);
  }
  return *std::move(value);
}

}  // namespace

int main(int argc, char** argv) {
  hislam::ApplyCudaAllocatorDefaults();  // before any CUDA tensor and thread
  using namespace hislam;
  std::string device_name = "cpu";
  int iterations = 10, warmup = 2;
  int64_t rays = 2048, log2_table_size = 16;
  CLI::App app{"Times forward + backward of the HI-SLAM neural field at the paper's mapping batch"};
  app.add_option("--device", device_name, "cpu or cuda")
      ->check(CLI::IsMember({"cpu", "cuda"}))
      ->capture_default_str();
  app.add_option("--iterations", iterations, "timed iterations")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--warmup", warmup, "untimed iterations first")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--rays", rays, "rays per iteration")->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--log2-table-size", log2_table_size, "hash table size per level (log2)")
      ->capture_default_str();
  bool tensor_hash_grid = false;
  app.add_flag("--tensor-hash-grid", tensor_hash_grid,
               "on CUDA, encode with the tensor code instead of the hash-grid kernels (HashGridOptions::"
               "cuda_kernels, default on)");
  bool tensor_field = false;
  app.add_flag("--tensor-field", tensor_field,
               "on CUDA, run the networks and the SDF gradient through autograd instead of the fused field "
               "kernels (NeuralFieldOptions::cuda_kernels, default on)");
  bool tensor_losses = false;
  app.add_flag("--tensor-losses", tensor_losses,
               "on CUDA, render and compute the losses through autograd instead of the fused kernels "
               "(VolumeRenderingOptions::cuda_kernels, default on)");
  bool pipelined = false;
  app.add_flag("--pipelined", pipelined,
               "no device synchronisation inside the timed loop (as the mapper runs its iterations): only "
               "iteration_ms is measured, over the whole loop; the loss is read once at the end");
  bool torch_adam = false;
  app.add_flag("--torch-adam", torch_adam,
               "step with torch::optim::Adam (one set of kernels per parameter tensor) instead of FlatAdam");
  int profile_iterations = 0, profile_top = 30;
#ifdef HISLAM_BENCH_PROFILE
  app.add_option("--profile-iterations", profile_iterations,
                 "iterations after the timed ones run under the operator profiler")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--profile-top", profile_top, "lines per profile table")->capture_default_str();
#endif
  CLI11_PARSE(app, argc, argv);
  if (device_name == "cuda" && !torch::cuda::is_available()) {
    std::fprintf(stderr, "hislam_bench_field: CUDA is not available\n");
    return 1;
  }
  const torch::Device device =
      device_name == "cuda" ? torch::Device(torch::kCUDA) : torch::Device(torch::kCPU);
  TuneAllocatorForLargeTensors();
  torch::manual_seed(1);

  // An 8 x 6 x 3 m room (Replica / ScanNet scale): finest level 200 cells.
  AxisAlignedBox box;
  box.min = Eigen::Vector3d(0.0, 0.0, 0.0);
  box.max = Eigen::Vector3d(8.0, 6.0, 3.0);
  NeuralFieldOptions field_options;
  field_options.hash_grid.log2_table_size = log2_table_size;
  field_options.hash_grid.cuda_kernels = !tensor_hash_grid;
  field_options.cuda_kernels = !tensor_field;
  auto field = OrDie(NeuralField::Create(field_options, box, device));
  std::unique_ptr<torch::optim::Adam> adam;
  std::optional<FlatAdam> flat_adam;
  if (torch_adam) {
    adam = std::make_unique<torch::optim::Adam>(field->parameters(), torch::optim::AdamOptions(1e-2));
  } else {
    flat_adam = OrDie(FlatAdam::Create({{field->parameters(), 1e-2}}));
  }
  VolumeRenderingOptions render_options;
  render_options.cuda_kernels = !tensor_losses;
  bool fused_losses = false;
  DepthSampleOptions sample_options;
  sample_options.far_m = 6.0;
  const MappingLossOptions loss_options;
  const int64_t samples = sample_options.SamplesPerRay();

  // Rays from a camera in the middle of the room; targets are random (only the cost matters here).
  const auto floats = torch::TensorOptions().dtype(torch::kFloat32).device(device);
  const torch::Tensor origin = torch::tensor({4.0f, 3.0f, 1.5f}, floats).view({1, 1, 3});
  const torch::Tensor direction = SdfNormals(torch::randn({rays, 3}, floats)).unsqueeze(1);
  const torch::Tensor target_depth = torch::rand({rays}, floats) * 2.0 + 0.5;
  FusedRenderingLossInputs targets;
  targets.target_colour = torch::rand({rays, 3}, floats);
  targets.target_depth = target_depth;
  targets.depth_variance = torch::rand({rays}, floats) * 1e-2 + 1e-3;
  targets.prior_normal = SdfNormals(torch::randn({rays, 3}, floats));

  double forward_ms = 0.0, query_ms = 0.0, backward_ms = 0.0, step_ms = 0.0, total_ms = 0.0;
  double last_loss = 0.0;
  torch::Tensor last_total;
  std::optional<Timer> loop_timer;
  for (int it = 0; it < warmup + iterations + profile_iterations; ++it) {
    if (it == warmup) {
      Sync(device);
      loop_timer.emplace();
    }
    if (pipelined && it == warmup + iterations) {
      Sync(device);
      total_ms = loop_timer->ElapsedMilliseconds();
    }
#ifdef HISLAM_BENCH_PROFILE
    if (profile_iterations > 0 && it == warmup + iterations) {
      if (absl::Status s = StartOperatorProfile(device.is_cuda()); !s.ok()) {
        std::fprintf(stderr, "hislam_bench_field: %s\n", s.ToString().c_str());
        return 1;
      }
    }
#endif
    if (!pipelined) Sync(device);
    Timer timer;
    const torch::Tensor z = OrDie(SampleDepthsAlongRays(sample_options, target_depth));
    const torch::Tensor points = (origin + direction * z.unsqueeze(-1)).reshape({-1, 3});
    const FieldSamples field_samples = OrDie(field->Query(points, /*need_gradient=*/true));
    if (!pipelined) Sync(device);
    const double t_query = timer.ElapsedMilliseconds();
    FusedRenderingLossInputs in = targets;
    in.z = z;
    in.sdf = field_samples.sdf.view({rays, samples});
    in.rgb = field_samples.rgb.view({rays, samples, 3});
    in.gradient = field_samples.gradient.view({rays, samples, 3});
    const MappingLosses losses =
        OrDie(RenderAndComputeLosses(render_options, loss_options, in, &fused_losses));
    if (!pipelined) Sync(device);
    const double t_forward = timer.ElapsedMilliseconds();
    if (adam != nullptr) {
      adam->zero_grad();
    } else {
      flat_adam->ZeroGrad();
    }
    losses.total.backward();
    if (!pipelined) Sync(device);
    const double t_backward = timer.ElapsedMilliseconds();
    if (adam != nullptr) {
      adam->step();
    } else {
      flat_adam->Step();
    }
    if (!pipelined) Sync(device);
    const double t_total = timer.ElapsedMilliseconds();
    if (!pipelined && it >= warmup && it < warmup + iterations) {
      forward_ms += t_forward;
      query_ms += t_query;
      backward_ms += t_backward - t_forward;
      step_ms += t_total - t_backward;
      total_ms += t_total;
    }
    if (!pipelined) last_loss = losses.total.item<double>();
    last_total = losses.total.detach();
  }
  if (pipelined) {
    if (profile_iterations == 0) {
      Sync(device);
      total_ms = loop_timer->ElapsedMilliseconds();
    }
    last_loss = last_total.item<double>();
  }
#ifdef HISLAM_BENCH_PROFILE
  std::vector<ProfiledEvent> profile_events;
  if (profile_iterations > 0) {
    absl::StatusOr<std::vector<ProfiledEvent>> events = StopOperatorProfile();
    if (!events.ok()) {
      std::fprintf(stderr, "hislam_bench_field: %s\n", events.status().ToString().c_str());
      return 1;
    }
    profile_events = *std::move(events);
  }
#endif
  int64_t parameters = 0;
  for (const auto& p : field->parameters()) parameters += p.numel();
  std::printf("device %s\n", device.str().c_str());
  std::printf(
      "hash_grid_kernels %d\n",
      FusedHashGridApplies(torch::zeros({1, 3}, floats), field->hash_grid()->table(), field_options.hash_grid)
          ? 1
          : 0);
  std::printf("field_kernels %d\n", field->FusedKernelsApply(torch::zeros({1, 3}, floats)) ? 1 : 0);
  std::printf("loss_kernels %d\n", fused_losses ? 1 : 0);
  std::printf("optimizer %s\n", torch_adam ? "torch_adam" : "flat_adam");
  std::printf("rays %lld\n", static_cast<long long>(rays));
  std::printf("samples_per_ray %lld\n", static_cast<long long>(samples));
  std::printf("points %lld\n", static_cast<long long>(rays * samples));
  std::printf("parameters %lld\n", static_cast<long long>(parameters));
  std::printf("iterations %d\n", iterations);
  std::printf("pipelined %d\n", pipelined ? 1 : 0);
  if (!pipelined) std::printf("forward_ms %.3f\n", forward_ms / iterations);
  if (!pipelined) {
    std::printf("query_ms %.3f\n", query_ms / iterations);
    std::printf("render_loss_ms %.3f\n", (forward_ms - query_ms) / iterations);
  }
  if (!pipelined) {
    std::printf("backward_ms %.3f\n", backward_ms / iterations);
    std::printf("adam_step_ms %.3f\n", step_ms / iterations);
  }
  std::printf("iteration_ms %.3f\n", total_ms / iterations);
  std::printf("ms_per_10_iterations %.2f\n", 10.0 * total_ms / iterations);
  std::printf("last_loss %.6g\n", last_loss);
#ifdef HISLAM_BENCH_PROFILE
  if (profile_iterations > 0)
    PrintProfile(profile_events, "profile_iterations", profile_iterations, profile_top);
#endif
  return 0;
}
