#include "common/mapping/rendering_loss_kernels.h"

#include <c10/core/GradMode.h>
#include <c10/util/Exception.h>
#include <torch/autograd.h>

#include <initializer_list>
#include <string>

#include "absl/strings/str_cat.h"
#include "common/core/status_macros.h"
#include "common/mapping/kernel_launch.h"
#include "common/mapping/neural_field.h"
#include "common/mapping/rendering_loss_kernels_math.h"

namespace hislam {
namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;
namespace kernels = rendering_loss_kernels;

// Optional inputs travel through the autograd function as empty tensors (it cannot take undefined ones).
const float* DataOrNull(const torch::Tensor& t) { return t.numel() > 0 ? t.data_ptr<float>() : nullptr; }

void RunPass(kernels::Pass pass, const kernels::Args& args, const torch::Tensor& like) {
  if (like.is_cuda()) {
#ifdef HISLAM_WITH_CUDA
    return LaunchOnCurrentStream(like, "FusedRenderAndComputeLosses",
                                 [&](void* stream) { return kernels::LaunchPass(pass, args, stream); });
#else
    return LaunchOnCurrentStream(like, "FusedRenderAndComputeLosses",
                                 nullptr);  // fails: no kernels in this build
#endif
  }
  for (int64_t r = 0; r < args.rays; ++r) kernels::RayOne(args, r, pass);
}

class RenderingLossFunction : public torch::autograd::Function<RenderingLossFunction> {
 public:
  // Returns {total [], terms [5]}; the gradients of the total are computed here (the second pass) and saved.
  static variable_list forward(AutogradContext* ctx, torch::Tensor sdf, torch::Tensor rgb,
                               torch::Tensor gradient, torch::Tensor z, torch::Tensor target_colour,
                               torch::Tensor target_depth, torch::Tensor depth_variance,
                               torch::Tensor prior_normal, kernels::Args a) {
    // `a` carries the options; the arrays are set here.
    a.rays = z.size(0);
    a.samples = static_cast<int>(z.size(1));
    a.z = z.data_ptr<float>();
    a.sdf = sdf.data_ptr<float>();
    a.rgb = rgb.data_ptr<float>();
    a.gradient = DataOrNull(gradient);
    a.target_colour = target_colour.data_ptr<float>();
    a.target_depth = target_depth.data_ptr<float>();
    a.depth_variance = DataOrNull(depth_variance);
    a.prior_normal = DataOrNull(prior_normal);
    const auto floats = sdf.options();
    const torch::Tensor sums = torch::zeros({kernels::kSums}, floats);
    a.sums = sums.data_ptr<float>();
    RunPass(kernels::Pass::kCount, a, sdf);
    // Zeros: ray 0's thread writes them, and a batch without rays has none (its losses are 0).
    const torch::Tensor total = torch::zeros({}, floats);
    const torch::Tensor terms = torch::zeros({kernels::kTerms}, floats);
    const torch::Tensor grad_sdf = torch::empty_like(sdf);
    const torch::Tensor grad_rgb = torch::empty_like(rgb);
    const bool normals = a.gradient != nullptr && a.prior_normal != nullptr;
    const torch::Tensor grad_gradient = normals ? torch::empty_like(gradient) : torch::Tensor();
    a.counted_sums = sums.data_ptr<float>();
    a.sums = nullptr;
    a.total = total.data_ptr<float>();
    a.terms = terms.data_ptr<float>();
    a.grad_sdf = grad_sdf.data_ptr<float>();
    a.grad_rgb = grad_rgb.data_ptr<float>();
    a.grad_gradient = normals ? grad_gradient.data_ptr<float>() : nullptr;
    RunPass(kernels::Pass::kGradient, a, sdf);
    ctx->save_for_backward({grad_sdf, grad_rgb, grad_gradient});
    ctx->mark_non_differentiable({terms});
    return {total, terms};
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    TORCH_CHECK(!c10::GradMode::is_enabled(),
                "FusedRenderAndComputeLosses: its backward is not differentiable (create_graph)");
    const variable_list saved = ctx->get_saved_variables();
    variable_list out(9);
    if (grads[0].defined()) {
      const torch::Tensor g = grads[0];
      out[0] = saved[0] * g;
      out[1] = saved[1] * g;
      if (saved[2].defined()) out[2] = saved[2] * g;  // else the input was the empty placeholder
    }
    return out;
  }
};

bool Float32(const torch::Tensor& t, const torch::Device& device, std::initializer_list<int64_t> shape) {
  return t.defined() && t.scalar_type() == torch::kFloat32 && t.device() == device &&
         t.sizes() == c10::IntArrayRef(shape);
}

}  // namespace

bool RenderingLossKernelsBuilt() { return MappingKernelsBuilt(); }

bool FusedRenderingLossApplies(const VolumeRenderingOptions& rendering, const FusedRenderingLossInputs& in) {
  if (!in.z.defined() || in.z.dim() != 2) return false;
  const torch::Device device = in.z.device();
  const bool device_ok = in.z.is_cuda() ? (rendering.cuda_kernels && RenderingLossKernelsBuilt())
                                        : (in.z.is_cpu() && rendering.fused_arithmetic_on_cpu);
  if (!device_ok) return false;
  const int64_t rays = in.z.size(0), samples = in.z.size(1);
  if (samples < 1 || samples > kernels::kMaxSamples) return false;
  if (!Float32(in.z, device, {rays, samples}) || !Float32(in.sdf, device, {rays, samples}) ||
      !Float32(in.rgb, device, {rays, samples, 3}) || !Float32(in.target_colour, device, {rays, 3}) ||
      !Float32(in.target_depth, device, {rays})) {
    return false;
  }
  if (in.gradient.defined() && !Float32(in.gradient, device, {rays, samples, 3})) return false;
  if (in.depth_variance.defined() && !Float32(in.depth_variance, device, {rays})) return false;
  if (in.prior_normal.defined() && !Float32(in.prior_normal, device, {rays, 3})) return false;
  for (const torch::Tensor* t :
       {&in.z, &in.target_colour, &in.target_depth, &in.depth_variance, &in.prior_normal}) {
    if (t->defined() && t->requires_grad()) return false;
  }
  return true;
}

absl::StatusOr<MappingLosses> FusedRenderAndComputeLosses(const VolumeRenderingOptions& rendering,
                                                          const MappingLossOptions& losses,
                                                          const FusedRenderingLossInputs& in) {
  if (absl::Status s = rendering.Validate(); !s.ok()) return s;
  if (absl::Status s = losses.Validate(); !s.ok()) return s;
  if (!FusedRenderingLossApplies(rendering, in)) {
    return absl::InvalidArgumentError("FusedRenderAndComputeLosses: inputs the kernels do not take");
  }
  kernels::Args a;
  a.bell_width = static_cast<float>(rendering.bell_width_m);
  a.mask_beyond_first_surface = rendering.mask_beyond_first_surface;
  a.first_surface_margin = static_cast<float>(rendering.first_surface_margin_m);
  a.min_weight_sum = static_cast<float>(rendering.min_weight_sum);
  const double weights[kernels::kTerms] = {losses.colour_weight, losses.depth_weight, losses.normal_weight,
                                           losses.sdf_weight, losses.free_space_weight};
  for (int k = 0; k < kernels::kTerms; ++k) a.weight[k] = static_cast<float>(weights[k]);
  a.truncation = static_cast<float>(losses.truncation_m);
  a.min_depth_variance = static_cast<float>(losses.min_depth_variance);
  a.free_space_in_truncation_units = losses.free_space_in_truncation_units;
  try {
    const torch::Tensor absent = torch::empty({0}, in.z.options());
    auto contiguous = [&](const torch::Tensor& t) { return t.defined() ? t.contiguous() : absent; };
    const variable_list out = RenderingLossFunction::apply(
        contiguous(in.sdf), contiguous(in.rgb), contiguous(in.gradient), contiguous(in.z),
        contiguous(in.target_colour), contiguous(in.target_depth), contiguous(in.depth_variance),
        contiguous(in.prior_normal), a);
    MappingLosses result;
    result.total = out[0];
    result.colour = out[1].select(0, 0);
    result.depth = out[1].select(0, 1);
    result.normal = out[1].select(0, 2);
    result.sdf = out[1].select(0, 3);
    result.free_space = out[1].select(0, 4);
    return result;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("FusedRenderAndComputeLosses: ", e.what_without_backtrace()));
  }
}

absl::StatusOr<MappingLosses> RenderAndComputeLosses(const VolumeRenderingOptions& rendering,
                                                     const MappingLossOptions& losses,
                                                     const FusedRenderingLossInputs& in, bool* used_kernels) {
  const bool fused = FusedRenderingLossApplies(rendering, in);
  if (used_kernels != nullptr) *used_kernels = fused;
  if (fused) return FusedRenderAndComputeLosses(rendering, losses, in);
  const torch::Tensor normals = in.gradient.defined() ? SdfNormals(in.gradient) : torch::Tensor();
  ASSIGN_OR_RETURN(RenderedRays rendered, RenderRays(rendering, in.z, in.sdf, in.rgb, normals));
  MappingLossInputs li;
  li.rendered_colour = rendered.colour;
  li.target_colour = in.target_colour;
  li.rendered_depth = rendered.depth;
  li.target_depth = in.target_depth;
  li.depth_variance = in.depth_variance;
  li.rendered_normal = rendered.normal;
  li.prior_normal = in.prior_normal;
  li.ray_valid = rendered.valid;
  li.sample_depths = in.z;
  li.sample_sdf = in.sdf;
  return ComputeMappingLosses(losses, li);
}

}  // namespace hislam
