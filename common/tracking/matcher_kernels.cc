#include "common/tracking/matcher_kernels.h"

#include <c10/util/Exception.h>

#include <string>

#include "common/tracking/matcher_kernels_math.h"

#ifdef HISLAM_WITH_CUDA
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>
#endif

namespace hislam {
namespace {

#ifdef HISLAM_WITH_CUDA
constexpr bool kBuilt = true;

void* CurrentStream(const torch::Tensor& t) {
  return static_cast<void*>(c10::cuda::getCurrentCUDAStream(t.device().index()).stream());
}
#else
constexpr bool kBuilt = false;
#endif

void CheckDevice(const torch::Tensor& t, const char* what) {
  TORCH_CHECK(t.scalar_type() == torch::kFloat32, what, ": float32 tensors only");
  TORCH_CHECK(!t.is_cuda() || kBuilt, what, ": this build has no CUDA kernels (HISLAM_WITH_CUDA off)");
}

void Run(const matcher_kernels::SearchLevelArgs& args, const torch::Tensor& on) {
  if (!on.is_cuda()) {
    for (int64_t i = 0; i < args.edges * args.points; ++i) matcher_kernels::SearchLevelOne(args, i);
    return;
  }
#ifdef HISLAM_WITH_CUDA
  const c10::cuda::CUDAGuard guard(on.device());
  const std::string error = matcher_kernels::LaunchSearchLevel(args, CurrentStream(on));
  TORCH_CHECK(error.empty(), "FusedSearchLevel: ", error);
#endif
}

void Run(const matcher_kernels::RefineArgs& args, const torch::Tensor& on) {
  if (!on.is_cuda()) {
    for (int64_t i = 0; i < args.edges * args.points; ++i) {
      if (args.patch_size <= 8) {
        matcher_kernels::RefineOne<64>(args, i);
      } else {
        matcher_kernels::RefineOne<matcher_kernels::kMaxPatchSize * matcher_kernels::kMaxPatchSize>(args, i);
      }
    }
    return;
  }
#ifdef HISLAM_WITH_CUDA
  const c10::cuda::CUDAGuard guard(on.device());
  const std::string error = matcher_kernels::LaunchRefine(args, CurrentStream(on));
  TORCH_CHECK(error.empty(), "FusedRefine: ", error);
#endif
}

}  // namespace

bool MatcherKernelsBuilt() { return kBuilt; }

bool FusedMatcherApplies(const torch::Tensor& example, int search_radius, int refine_stages, int patch_size,
                         bool on_cpu) {
  const bool device = example.defined() && (example.is_cuda() ? kBuilt : on_cpu);
  return device && example.scalar_type() == torch::kFloat32 && search_radius >= 1 &&
         search_radius <= matcher_kernels::kMaxSearchRadius && refine_stages >= 1 &&
         refine_stages <= matcher_kernels::kMaxRefineStages && patch_size >= 1 &&
         patch_size <= matcher_kernels::kMaxPatchSize;
}

SearchLevelOutput FusedSearchLevel(const torch::Tensor& volume, const torch::Tensor& centre,
                                   const torch::Tensor& start, int level, int64_t level_height,
                                   int64_t level_width, int radius, double prior_coefficient,
                                   bool want_distinct) {
  CheckDevice(volume, "FusedSearchLevel");
  const torch::Tensor v = volume.contiguous(), c = centre.contiguous(), s = start.contiguous();
  SearchLevelOutput out;
  out.next_centre = torch::empty_like(c);
  if (want_distinct) out.distinct = torch::empty({c.size(0), c.size(1)}, c.options());
  matcher_kernels::SearchLevelArgs args;
  args.volume = v.data_ptr<float>();
  args.centre = c.data_ptr<float>();
  args.start = s.data_ptr<float>();
  args.next_centre = out.next_centre.data_ptr<float>();
  args.distinct = want_distinct ? out.distinct.data_ptr<float>() : nullptr;
  args.edges = c.size(0);
  args.points = c.size(1);
  args.level = level;
  args.level_height = static_cast<int>(level_height);
  args.level_width = static_cast<int>(level_width);
  args.radius = radius;
  args.prior_coefficient = static_cast<float>(prior_coefficient);
  TORCH_CHECK(radius >= 1 && radius <= matcher_kernels::kMaxSearchRadius, "FusedSearchLevel: bad radius");
  Run(args, v);
  return out;
}

RefineOutput FusedRefine(const std::vector<torch::Tensor>& templ, const std::vector<torch::Tensor>& target,
                         const torch::Tensor& templ_points, const torch::Tensor& initial, int stages,
                         int patch_size, int iterations, double max_step) {
  CheckDevice(initial, "FusedRefine");
  TORCH_CHECK(stages >= 1 && stages <= matcher_kernels::kMaxRefineStages &&
                  static_cast<int>(templ.size()) >= stages && static_cast<int>(target.size()) >= stages,
              "FusedRefine: bad stage count");
  TORCH_CHECK(patch_size >= 1 && patch_size <= matcher_kernels::kMaxPatchSize, "FusedRefine: bad patch size");
  std::vector<torch::Tensor> keep;  // contiguous copies alive until the launch is queued
  matcher_kernels::RefineArgs args;
  for (int s = 0; s < stages; ++s) {
    TORCH_CHECK(templ[s].sizes() == target[s].sizes() && templ[s].dim() == 4 && templ[s].size(1) == 3,
                "FusedRefine: stage images must be [E,3,H,W] of equal size");
    keep.push_back(templ[s].contiguous());
    args.templ[s] = keep.back().data_ptr<float>();
    keep.push_back(target[s].contiguous());
    args.target[s] = keep.back().data_ptr<float>();
    args.stage_height[s] = static_cast<int>(templ[s].size(2));
    args.stage_width[s] = static_cast<int>(templ[s].size(3));
  }
  const torch::Tensor points = templ_points.contiguous(), start = initial.contiguous();
  RefineOutput out;
  out.position = torch::empty_like(start);
  out.ncc = torch::empty({start.size(0), start.size(1)}, start.options());
  out.texture = torch::empty_like(start);
  args.stages = stages;
  args.templ_points = points.data_ptr<float>();
  args.initial = start.data_ptr<float>();
  args.position = out.position.data_ptr<float>();
  args.ncc = out.ncc.data_ptr<float>();
  args.texture = out.texture.data_ptr<float>();
  args.edges = start.size(0);
  args.points = start.size(1);
  args.patch_size = patch_size;
  args.iterations = iterations;
  args.max_step = static_cast<float>(max_step);
  Run(args, start);
  return out;
}

}  // namespace hislam
