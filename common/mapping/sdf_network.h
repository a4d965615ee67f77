// The two shallow decoders of the hybrid scene representation (Sec. III-C):
//   Eq. (2): s, h = f_sdf(gamma(x), h_hash(x))   the SDF network: SDF s (metres) and a geometric feature h;
//   Eq. (3): c = f_color(gamma(x), h)              the colour network: RGB in [0, 1].
// Both are MLPs with two hidden layers of 32 units (paper). Inputs are concatenated in the order written.
//
// Activation. The SDF network defaults to softplus (beta 100, as MonoSDF's SDF MLP): the normals are the
// SDF's gradient w.r.t. x, and the normal loss differentiates that gradient again w.r.t. the parameters.
// With ReLU the network's part of the gradient is piecewise constant in x (normals jump between linear
// regions and their second derivative is zero), softplus keeps it smooth. The colour network never needs
// derivatives w.r.t. x and defaults to ReLU.
//
// Initialisation. Hidden layers keep torch's default (Kaiming-uniform) initialisation. The SDF output's
// weights start at zero and its bias at initial_sdf_m (default 0.1 m = the truncation distance): the initial
// field is "free space everywhere", the state the free-space loss (Eq. (9)) drives unobserved space to, so
// no spurious surfaces exist before data arrives. Adam moves the zero weights in its first step.
#pragma once

#include <ATen/core/Generator.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/linear.h>
#include <torch/types.h>

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace hislam {

enum class MlpActivation { kRelu, kSoftplus };

struct SdfNetworkOptions {
  int64_t hidden_dim = 32;        // units per hidden layer (paper: 32)
  int64_t num_hidden_layers = 2;  // paper: 2
  int64_t feature_dim = 15;       // size of h (Co-SLAM's geo_feat_dim; the output layer has 1 + 15 units)
  MlpActivation activation = MlpActivation::kSoftplus;
  double softplus_beta = 100.0;  // softplus(x) = log(1 + exp(beta x)) / beta; close to ReLU, but smooth
  double initial_sdf_m = 0.10;   // initial SDF everywhere, metres (see the file comment)

  absl::Status Validate() const;
};

struct ColourNetworkOptions {
  int64_t hidden_dim = 32;  // paper: same architecture as the SDF network
  int64_t num_hidden_layers = 2;
  MlpActivation activation = MlpActivation::kRelu;
  double softplus_beta = 100.0;  // used with kSoftplus only

  absl::Status Validate() const;
};

struct SdfNetworkOutput {
  torch::Tensor sdf;      // [N] metres
  torch::Tensor feature;  // [N, feature_dim]
};

class SdfNetwork : public torch::nn::Module {
 public:
  // input_dim: channels of [gamma(x), h_hash(x)]. Initial weights from `generator` (a CPU one; torch's
  // default when undefined), with torch's default Linear distribution.
  static absl::StatusOr<std::shared_ptr<SdfNetwork>> Create(const SdfNetworkOptions& options,
                                                            int64_t input_dim,
                                                            const at::Generator& generator = at::Generator());
  // input: [N, input_dim] float. Throws c10::Error on a shape mismatch.
  SdfNetworkOutput Forward(const torch::Tensor& input) const;
  const SdfNetworkOptions& options() const { return options_; }
  // Hidden layers, then the output layer (for the fused kernels, field_kernels.h).
  const std::vector<torch::nn::Linear>& layers() const { return layers_; }

 private:
  SdfNetwork(const SdfNetworkOptions& options, int64_t input_dim, const at::Generator& generator);
  SdfNetworkOptions options_;
  std::vector<torch::nn::Linear> layers_;  // hidden layers, then the output layer (1 + feature_dim)
};

class ColourNetwork : public torch::nn::Module {
 public:
  // input_dim: channels of [gamma(x), h]. Initial weights as SdfNetwork's.
  static absl::StatusOr<std::shared_ptr<ColourNetwork>> Create(
      const ColourNetworkOptions& options, int64_t input_dim,
      const at::Generator& generator = at::Generator());
  // input: [N, input_dim]. Returns RGB [N, 3] in [0, 1] (sigmoid).
  torch::Tensor Forward(const torch::Tensor& input) const;
  const ColourNetworkOptions& options() const { return options_; }
  const std::vector<torch::nn::Linear>& layers() const { return layers_; }

 private:
  ColourNetwork(const ColourNetworkOptions& options, int64_t input_dim, const at::Generator& generator);
  ColourNetworkOptions options_;
  std::vector<torch::nn::Linear> layers_;
};

}  // namespace hislam
