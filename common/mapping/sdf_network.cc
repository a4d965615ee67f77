#include "common/mapping/sdf_network.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>

#include <cmath>
#include <string>

#include "absl/strings/str_cat.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

absl::Status ValidateMlp(const char* name, int64_t hidden_dim, int64_t num_hidden_layers,
                         MlpActivation activation, double softplus_beta) {
  if (hidden_dim < 1) {
    return absl::InvalidArgumentError(absl::StrCat(name, ".hidden_dim must be >= 1, got ", hidden_dim));
  }
  if (num_hidden_layers < 0 || num_hidden_layers > 16) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ".num_hidden_layers must be in [0, 16], got ", num_hidden_layers));
  }
  if (activation == MlpActivation::kSoftplus && (!std::isfinite(softplus_beta) || softplus_beta <= 0.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ".softplus_beta must be finite and > 0, got ", softplus_beta));
  }
  return absl::OkStatus();
}

std::vector<torch::nn::Linear> MakeLayers(torch::nn::Module* module, int64_t input_dim, int64_t hidden_dim,
                                          int64_t num_hidden_layers, int64_t output_dim,
                                          const at::Generator& generator) {
  std::vector<torch::nn::Linear> layers;
  int64_t in = input_dim;
  at::NoGradGuard no_grad;
  for (int64_t i = 0; i <= num_hidden_layers; ++i) {
    const int64_t out = i < num_hidden_layers ? hidden_dim : output_dim;
    torch::nn::Linear layer = module->register_module(absl::StrCat("linear", i), torch::nn::Linear(in, out));
    // torch's default Linear initialisation (Kaiming-uniform with a = sqrt(5) for the weight, which is
    // U(-1/sqrt(in), 1/sqrt(in)), and the same bound for the bias), drawn again from `generator` so that
    // a seeded map does not depend on torch's global random state.
    const double bound = 1.0 / std::sqrt(static_cast<double>(in));
    layer->weight.uniform_(-bound, bound, generator);
    layer->bias.uniform_(-bound, bound, generator);
    layers.push_back(layer);
    in = out;
  }
  return layers;
}

torch::Tensor Activate(const torch::Tensor& x, MlpActivation activation, double beta) {
  // threshold 20 / beta: softplus switches to the identity where beta x > 20 (exp overflow guard, as torch).
  return activation == MlpActivation::kSoftplus ? at::softplus(x, beta, 20.0) : at::relu(x);
}

torch::Tensor RunMlp(const std::vector<torch::nn::Linear>& layers, const torch::Tensor& input,
                     MlpActivation activation, double beta) {
  torch::Tensor x = input;
  for (size_t i = 0; i < layers.size(); ++i) {
    torch::nn::Linear layer = layers[i];  // a holder copy: forward() is non-const
    x = layer->forward(x);
    if (i + 1 < layers.size()) x = Activate(x, activation, beta);
  }
  return x;
}

}  // namespace

absl::Status SdfNetworkOptions::Validate() const {
  RETURN_IF_ERROR(ValidateMlp("SdfNetworkOptions", hidden_dim, num_hidden_layers, activation, softplus_beta));
  if (feature_dim < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("SdfNetworkOptions.feature_dim must be >= 0, got ", feature_dim));
  }
  if (!std::isfinite(initial_sdf_m)) {
    return absl::InvalidArgumentError(
        absl::StrCat("SdfNetworkOptions.initial_sdf_m must be finite, got ", initial_sdf_m));
  }
  return absl::OkStatus();
}

absl::Status ColourNetworkOptions::Validate() const {
  return ValidateMlp("ColourNetworkOptions", hidden_dim, num_hidden_layers, activation, softplus_beta);
}

SdfNetwork::SdfNetwork(const SdfNetworkOptions& options, int64_t input_dim, const at::Generator& generator)
    : options_(options) {
  layers_ = MakeLayers(this, input_dim, options.hidden_dim, options.num_hidden_layers,
                       1 + options.feature_dim, generator);
  // "Free space everywhere" at the start: the SDF row of the output layer is zero, its bias initial_sdf_m.
  at::NoGradGuard no_grad;
  torch::nn::Linear& out = layers_.back();
  out->weight[0].zero_();
  out->bias[0].fill_(options.initial_sdf_m);
}

absl::StatusOr<std::shared_ptr<SdfNetwork>> SdfNetwork::Create(const SdfNetworkOptions& options,
                                                               int64_t input_dim,
                                                               const at::Generator& generator) {
  RETURN_IF_ERROR(options.Validate());
  if (input_dim < 1)
    return absl::InvalidArgumentError(absl::StrCat("SdfNetwork: input_dim must be >= 1, got ", input_dim));
  try {
    return std::shared_ptr<SdfNetwork>(new SdfNetwork(options, input_dim, generator));
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("SdfNetwork::Create: ", e.what_without_backtrace()));
  }
}

SdfNetworkOutput SdfNetwork::Forward(const torch::Tensor& input) const {
  const torch::Tensor out = RunMlp(layers_, input, options_.activation, options_.softplus_beta);
  return {out.select(1, 0), out.narrow(1, 1, options_.feature_dim)};
}

ColourNetwork::ColourNetwork(const ColourNetworkOptions& options, int64_t input_dim,
                             const at::Generator& generator)
    : options_(options) {
  layers_ = MakeLayers(this, input_dim, options.hidden_dim, options.num_hidden_layers, 3, generator);
}

absl::StatusOr<std::shared_ptr<ColourNetwork>> ColourNetwork::Create(const ColourNetworkOptions& options,
                                                                     int64_t input_dim,
                                                                     const at::Generator& generator) {
  RETURN_IF_ERROR(options.Validate());
  if (input_dim < 1) {
    return absl::InvalidArgumentError(absl::StrCat("ColourNetwork: input_dim must be >= 1, got ", input_dim));
  }
  try {
    return std::shared_ptr<ColourNetwork>(new ColourNetwork(options, input_dim, generator));
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("ColourNetwork::Create: ", e.what_without_backtrace()));
  }
}

torch::Tensor ColourNetwork::Forward(const torch::Tensor& input) const {
  return at::sigmoid(RunMlp(layers_, input, options_.activation, options_.softplus_beta));
}

}  // namespace hislam
