#include "common/mapping/flat_adam.h"

#include <c10/util/Exception.h>

#include <cmath>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"

namespace hislam {
namespace {

absl::Status Invalid(const std::string& message) {
  return absl::InvalidArgumentError(absl::StrCat("FlatAdam::Create: ", message));
}

}  // namespace

absl::StatusOr<FlatAdam> FlatAdam::Create(std::vector<FlatAdamGroup> groups, const FlatAdamOptions& options) {
  if (!(options.beta1 >= 0.0 && options.beta1 < 1.0) || !(options.beta2 >= 0.0 && options.beta2 < 1.0)) {
    return Invalid("betas must be in [0, 1)");
  }
  if (!(options.eps > 0.0)) return Invalid("eps must be > 0");
  const torch::Tensor* first = nullptr;
  std::set<const void*> seen;
  int64_t total = 0;
  for (const FlatAdamGroup& group : groups) {
    if (!(group.learning_rate > 0.0) || !std::isfinite(group.learning_rate)) {
      return Invalid("learning rates must be finite and > 0");
    }
    for (const torch::Tensor& p : group.parameters) {
      if (!p.defined() || !p.requires_grad() || !p.is_leaf() || !p.is_floating_point()) {
        return Invalid("parameters must be defined floating leaf tensors that require gradients");
      }
      if (first == nullptr) first = &p;
      if (p.scalar_type() != first->scalar_type() || p.device() != first->device()) {
        return Invalid("parameters must share one dtype and one device");
      }
      if (!seen.insert(p.unsafeGetTensorImpl()).second) return Invalid("a parameter is listed twice");
      total += p.numel();
    }
  }
  if (first == nullptr || total == 0) return Invalid("no parameter values");

  FlatAdam adam;
  adam.options_ = options;
  try {
    const torch::NoGradGuard no_grad;
    const torch::TensorOptions opts = first->options().requires_grad(false);
    adam.values_ = torch::empty({total}, opts);
    adam.gradients_ = torch::zeros({total}, opts);
    adam.first_moment_ = torch::zeros({total}, opts);
    adam.second_moment_ = torch::zeros({total}, opts);
    int64_t offset = 0;
    for (FlatAdamGroup& group : groups) {
      Segment segment{offset, 0, group.learning_rate};
      for (torch::Tensor& p : group.parameters) {
        const int64_t n = p.numel();
        torch::Tensor values = adam.values_.narrow(0, offset, n);
        values.copy_(p.detach().reshape({-1}));
        // The parameter's data becomes the buffer's slice (what assigning `p.data` does in Python), so the
        // modules that own it see the optimiser's updates; its gradient is the gradient buffer's slice.
        p.set_data(values.view(p.sizes()));
        p.mutable_grad() = adam.gradients_.narrow(0, offset, n).view(p.sizes());
        offset += n;
        segment.size += n;
      }
      if (segment.size > 0) adam.segments_.push_back(segment);
    }
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("FlatAdam::Create: ", e.what_without_backtrace()));
  }
  return adam;
}

void FlatAdam::ZeroGrad() { gradients_.zero_(); }

void FlatAdam::DropGradientsIf(const torch::Tensor& drop) { gradients_.masked_fill_(drop, 0.0); }

void FlatAdam::Step() {
  const torch::NoGradGuard no_grad;
  ++steps_;
  const double t = static_cast<double>(steps_);
  const double bias_correction1 = 1.0 - std::pow(options_.beta1, t);
  const double bias_correction2 = 1.0 - std::pow(options_.beta2, t);
  for (const Segment& segment : segments_) {
    const torch::Tensor g = gradients_.narrow(0, segment.begin, segment.size);
    torch::Tensor m = first_moment_.narrow(0, segment.begin, segment.size);
    torch::Tensor v = second_moment_.narrow(0, segment.begin, segment.size);
    torch::Tensor p = values_.narrow(0, segment.begin, segment.size);
    // The same operations, in the same order, as torch::optim::Adam's step.
    m.mul_(options_.beta1).add_(g, 1.0 - options_.beta1);
    v.mul_(options_.beta2).addcmul_(g, g, 1.0 - options_.beta2);
    const torch::Tensor denominator = (v.sqrt() / std::sqrt(bias_correction2)).add_(options_.eps);
    p.addcdiv_(m, denominator, -segment.learning_rate / bias_correction1);
  }
}

}  // namespace hislam
