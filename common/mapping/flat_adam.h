// Adam (Kingma & Ba 2015) for the mapper, over parameters that live in one flat buffer: Create moves every
// parameter's values into a contiguous buffer and makes the parameter a view of it, and sets each
// parameter's gradient to a view of a second flat buffer, into which autograd then accumulates in place.
// Why: torch::optim::Adam runs its handful of element-wise kernels once per parameter tensor, and zeroing
// and masking the gradients one tensor at a time adds two more per tensor; with the hash table and the two
// MLPs' thirteen tensors that is over a hundred kernel launches per mapping iteration, which on a GPU cost
// more than the arithmetic. Here zeroing and masking are one kernel each and a step is eight per
// learning-rate group.
//
// The arithmetic per element is torch::optim::Adam's (no weight decay, no AMSGrad):
//   m <- beta1 m + (1 - beta1) g,   v <- beta2 v + (1 - beta2) g^2,
//   p <- p - lr / (1 - beta1^t) * m / (sqrt(v) / sqrt(1 - beta2^t) + eps),
// with one step count t for all parameters (every parameter gets a gradient each iteration; a step whose
// gradients were zeroed still counts, as torch's Adam counts a step with a zero gradient). A parameter's
// gradient must stay the buffer's view: do not reset it (torch's zero_grad(set_to_none) would); use ZeroGrad.
#pragma once

#include <torch/types.h>

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"

namespace hislam {

struct FlatAdamOptions {
  double beta1 = 0.9;    // torch's default
  double beta2 = 0.999;  // torch's default
  double eps = 1e-8;     // torch's default
};

struct FlatAdamGroup {
  std::vector<torch::Tensor> parameters;
  double learning_rate = 1e-3;
};

class FlatAdam {
 public:
  // The parameters: distinct leaf tensors that require gradients, of one floating dtype and one device.
  // Their values are kept; a gradient they had is dropped. InvalidArgument otherwise.
  static absl::StatusOr<FlatAdam> Create(std::vector<FlatAdamGroup> groups,
                                         const FlatAdamOptions& options = {});

  void ZeroGrad();
  // Zeroes every gradient where `drop` (a bool scalar on the parameters' device) is true, without reading it
  // on the host (so the caller need not wait for the device).
  void DropGradientsIf(const torch::Tensor& drop);
  void Step();

  int64_t steps() const { return steps_; }
  int64_t numel() const { return values_.numel(); }
  const torch::Tensor& gradients() const { return gradients_; }

 private:
  FlatAdam() = default;

  struct Segment {
    int64_t begin = 0, size = 0;
    double learning_rate = 0.0;
  };
  FlatAdamOptions options_;
  std::vector<Segment> segments_;
  torch::Tensor values_, gradients_, first_moment_, second_moment_;  // [numel], flat
  int64_t steps_ = 0;
};

}  // namespace hislam
