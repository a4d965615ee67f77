#include "common/tracking/matcher_kernels.h"

#include <c10/util/Exception.h>

#include <string>

#ifdef HISLAM_WITH_CUDA
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>

#include "common/tracking/matcher_kernels_launch.h"
#endif

namespace hislam {

#ifdef HISLAM_WITH_CUDA

bool MatcherKernelsBuilt() { return true; }

bool MatcherKernelsApply(const torch::Tensor& example, int search_radius, int refine_stages, int patch_size) {
  return example.defined() && example.is_cuda() && example.scalar_type() == torch::kFloat32 &&
         search_radius >= 1 && search_radius <= matcher_kernels::kMaxSearchRadius && refine_stages >= 1 &&
         refine_stages <= matcher_kernels::kMaxRefineStages && patch_size >= 1 &&
         patch_size <= matcher_kernels::kMaxPatchSize;
}

namespace {

void* CurrentStream(const torch::Tensor& t) {
  return static_cast<void*>(c10::cuda::getCurrentCUDAStream(t.device().index()).stream());
}

void CheckLaunch(const std::string& error, const char* what) {
  TORCH_CHECK(error.empty(), what, ": ", error);
}

}  // namespace

SearchLevelOutput SearchLevelOnCuda(const torch::Tensor& volume, const torch::Tensor& centre,
                                    const torch::Tensor& start, int level, int64_t level_height,
                                    int64_t level_width, int radius, double prior_coefficient,
                                    bool want_distinct) {
  const c10::cuda::CUDAGuard guard(volume.device());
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
  CheckLaunch(matcher_kernels::LaunchSearchLevel(args, CurrentStream(v)), "SearchLevelOnCuda");
  return out;
}

RefineOutput RefineOnCuda(const std::vector<torch::Tensor>& templ, const std::vector<torch::Tensor>& target,
                          const torch::Tensor& templ_points, const torch::Tensor& initial, int stages,
                          int patch_size, int iterations, double max_step) {
  TORCH_CHECK(stages >= 1 && stages <= matcher_kernels::kMaxRefineStages &&
                  static_cast<int>(templ.size()) >= stages && static_cast<int>(target.size()) >= stages,
              "RefineOnCuda: bad stage count");
  const c10::cuda::CUDAGuard guard(initial.device());
  std::vector<torch::Tensor> keep;  // contiguous copies alive until the launch is queued
  matcher_kernels::RefineArgs args;
  for (int s = 0; s < stages; ++s) {
    keep.push_back(templ[s].contiguous());
    args.templ[s] = keep.back().data_ptr<float>();
    keep.push_back(target[s].contiguous());
    args.target[s] = keep.back().data_ptr<float>();
    TORCH_CHECK(templ[s].sizes() == target[s].sizes() && templ[s].dim() == 4 && templ[s].size(1) == 3,
                "RefineOnCuda: stage images must be [E,3,H,W] of equal size");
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
  CheckLaunch(matcher_kernels::LaunchRefine(args, CurrentStream(start)), "RefineOnCuda");
  return out;
}

#else  // !HISLAM_WITH_CUDA

bool MatcherKernelsBuilt() { return false; }

bool MatcherKernelsApply(const torch::Tensor&, int, int, int) { return false; }

SearchLevelOutput SearchLevelOnCuda(const torch::Tensor&, const torch::Tensor&, const torch::Tensor&, int,
                                    int64_t, int64_t, int, double, bool) {
  TORCH_CHECK(false, "SearchLevelOnCuda: this build has no CUDA kernels (HISLAM_WITH_CUDA off)");
}

RefineOutput RefineOnCuda(const std::vector<torch::Tensor>&, const std::vector<torch::Tensor>&,
                          const torch::Tensor&, const torch::Tensor&, int, int, int, double) {
  TORCH_CHECK(false, "RefineOnCuda: this build has no CUDA kernels (HISLAM_WITH_CUDA off)");
}

#endif  // HISLAM_WITH_CUDA

}  // namespace hislam
