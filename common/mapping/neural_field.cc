#include "common/mapping/neural_field.h"

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>
#include <c10/core/GradMode.h>
#include <c10/core/InferenceMode.h>
#include <c10/util/Exception.h>
#include <torch/csrc/autograd/autograd.h>

#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/status_macros.h"
#include "common/mapping/field_kernels.h"

namespace hislam {

absl::Status NeuralFieldOptions::Validate() const {
  RETURN_IF_ERROR(hash_grid.Validate());
  RETURN_IF_ERROR(positional_encoding.Validate());
  RETURN_IF_ERROR(sdf.Validate());
  RETURN_IF_ERROR(colour.Validate());
  if (!std::isfinite(outside_sdf_m)) {
    return absl::InvalidArgumentError(
        absl::StrCat("NeuralFieldOptions.outside_sdf_m must be finite, got ", outside_sdf_m));
  }
  if (query_chunk_size < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("NeuralFieldOptions.query_chunk_size must be >= 1, got ", query_chunk_size));
  }
  return absl::OkStatus();
}

torch::Tensor SdfNormals(const torch::Tensor& gradient, double eps) {
  // sqrt of a clamped squared norm: finite first and second derivatives also at g = 0.
  const torch::Tensor norm = (gradient * gradient).sum(-1, /*keepdim=*/true).clamp_min(eps * eps).sqrt();
  return gradient / norm;
}

absl::StatusOr<std::shared_ptr<NeuralField>> NeuralField::Create(const NeuralFieldOptions& options,
                                                                 const AxisAlignedBox& box,
                                                                 torch::Device device) {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(box.Validate());
  std::shared_ptr<NeuralField> field(new NeuralField(options));
  // The modules are built on the CPU (and moved below), so a CPU generator serves every device.
  const at::Generator generator = at::detail::createCPUGenerator(options.initialisation_seed);
  ASSIGN_OR_RETURN(field->hash_grid_, HashGrid::Create(options.hash_grid, box, torch::kCPU, generator));
  const int64_t pe_dim = options.positional_encoding.OutputDim();
  ASSIGN_OR_RETURN(field->sdf_network_,
                   SdfNetwork::Create(options.sdf, pe_dim + field->hash_grid_->output_dim(), generator));
  ASSIGN_OR_RETURN(field->colour_network_,
                   ColourNetwork::Create(options.colour, pe_dim + options.sdf.feature_dim, generator));
  try {
    field->register_module("hash_grid", field->hash_grid_);
    field->register_module("sdf_network", field->sdf_network_);
    field->register_module("colour_network", field->colour_network_);
    field->to(device);
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("NeuralField::Create: ", e.what_without_backtrace()));
  }
  return field;
}

namespace {

// Copies every parameter and buffer of `from` into the same-named one of `to` (same structure).
void CopyModuleTensors(const torch::nn::Module& from, torch::nn::Module* to) {
  at::NoGradGuard no_grad;
  const auto parameters = from.named_parameters();
  for (auto& item : to->named_parameters()) item.value().copy_(parameters[item.key()]);
  const auto buffers = from.named_buffers();
  for (auto& item : to->named_buffers()) item.value().copy_(buffers[item.key()]);
}

}  // namespace

absl::StatusOr<std::shared_ptr<NeuralField>> NeuralField::Clone() const {
  try {
    std::shared_ptr<NeuralField> copy(new NeuralField(options_));
    copy->hash_grid_ = hash_grid_->Clone();
    // Fresh networks of the same shape (their initial weights are overwritten, so any seed does).
    const at::Generator generator = at::detail::createCPUGenerator(0);
    const int64_t pe_dim = options_.positional_encoding.OutputDim();
    ASSIGN_OR_RETURN(copy->sdf_network_,
                     SdfNetwork::Create(options_.sdf, pe_dim + hash_grid_->output_dim(), generator));
    ASSIGN_OR_RETURN(copy->colour_network_,
                     ColourNetwork::Create(options_.colour, pe_dim + options_.sdf.feature_dim, generator));
    copy->register_module("hash_grid", copy->hash_grid_);
    copy->register_module("sdf_network", copy->sdf_network_);
    copy->register_module("colour_network", copy->colour_network_);
    copy->to(device());
    CopyModuleTensors(*sdf_network_, copy->sdf_network_.get());
    CopyModuleTensors(*colour_network_, copy->colour_network_.get());
    return copy;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("NeuralField::Clone: ", e.what_without_backtrace()));
  }
}

absl::Status NeuralField::CheckPoints(const torch::Tensor& points, bool same_device) const {
  if (!points.defined() || points.dim() != 2 || points.size(1) != 3) {
    return absl::InvalidArgumentError("NeuralField: points must be a defined [N, 3] tensor");
  }
  if (!points.is_floating_point())
    return absl::InvalidArgumentError("NeuralField: points must be floating point");
  if (same_device && points.device() != device()) {
    return absl::InvalidArgumentError(absl::StrCat("NeuralField: points are on ", points.device().str(),
                                                   " but the field is on ", device().str()));
  }
  return absl::OkStatus();
}

FieldSamples NeuralField::Evaluate(const torch::Tensor& x, bool need_colour) const {
  FieldSamples samples;
  const torch::Tensor u = hash_grid_->Normalize(x, &samples.inside);
  const torch::Tensor gamma = PositionalEncode(options_.positional_encoding, u);
  const torch::Tensor hash = hash_grid_->EncodeNormalized(u);
  const SdfNetworkOutput out = sdf_network_->Forward(at::cat({gamma, hash}, 1));  // Eq. (2)
  samples.sdf = out.sdf.masked_fill(samples.inside.logical_not(), options_.outside_sdf_m);
  samples.feature = out.feature;
  if (need_colour) samples.rgb = colour_network_->Forward(at::cat({gamma, out.feature}, 1));  // Eq. (3)
  return samples;
}

namespace {

// The fused kernels' view of `field` for points `x`; false where they do not apply (see
// NeuralFieldOptions::cuda_kernels).
bool MakeFusedParameters(const NeuralField& field, const torch::Tensor& x, FusedFieldParameters* p) {
  const NeuralFieldOptions& options = field.options();
  if (!x.defined() || x.requires_grad()) return false;
  if (x.is_cuda() ? !options.cuda_kernels : !options.fused_arithmetic_on_cpu) return false;
  // The fused query runs the hash grid's kernels too: hash_grid.cuda_kernels off means the tensor code.
  if (x.is_cuda() && !options.hash_grid.cuda_kernels) return false;
  const auto& sdf_layers = field.sdf_network()->layers();
  const auto& colour_layers = field.colour_network()->layers();
  if (sdf_layers.size() != 3 || colour_layers.size() != 3) return false;
  p->table = field.hash_grid()->table();
  FusedFieldSettings& settings = p->settings;
  for (const HashGridLevel& level : field.hash_grid()->levels()) settings.resolutions.push_back(level.resolution);
  for (int layer = 0; layer < 3; ++layer) {
    p->sdf_weight[layer] = sdf_layers[layer]->weight;
    p->sdf_bias[layer] = sdf_layers[layer]->bias;
    p->colour_weight[layer] = colour_layers[layer]->weight;
    p->colour_bias[layer] = colour_layers[layer]->bias;
  }
  auto activation = [](MlpActivation a) {
    return a == MlpActivation::kSoftplus ? field_kernels::Activation::kSoftplus
                                         : field_kernels::Activation::kRelu;
  };
  settings.sdf_activation = activation(options.sdf.activation);
  settings.colour_activation = activation(options.colour.activation);
  settings.sdf_beta = options.sdf.softplus_beta;
  settings.colour_beta = options.colour.softplus_beta;
  settings.positional_encoding = options.positional_encoding;
  settings.inv_extent = 1.0 / field.hash_grid()->max_extent_m();
  settings.outside_sdf_m = options.outside_sdf_m;
  return FusedFieldApplies(*p, x, /*cuda_kernels=*/true, /*on_cpu=*/true);
}

}  // namespace

bool NeuralField::FusedKernelsApply(const torch::Tensor& points) const {
  FusedFieldParameters p;
  return points.defined() && MakeFusedParameters(*this, points.to(torch::kFloat32), &p);
}

bool NeuralField::EvaluateFused(const torch::Tensor& x, bool need_gradient, FieldSamples* samples) const {
  FusedFieldParameters p;
  if (!MakeFusedParameters(*this, x, &p)) return false;
  const torch::Tensor u = hash_grid_->Normalize(x, &samples->inside);
  FusedFieldOutputs out = FusedFieldQuery(p, u, samples->inside, need_gradient);
  samples->sdf = std::move(out.sdf);
  samples->feature = std::move(out.feature);
  samples->rgb = std::move(out.rgb);
  if (need_gradient) samples->gradient = std::move(out.gradient);
  samples->fused = true;
  return true;
}

absl::StatusOr<FieldSamples> NeuralField::Query(const torch::Tensor& points, bool need_gradient) const {
  RETURN_IF_ERROR(CheckPoints(points, /*same_device=*/true));
  if (need_gradient && c10::InferenceMode::is_enabled()) {
    return absl::FailedPreconditionError(
        "NeuralField::Query: SDF gradients cannot be computed in inference mode");
  }
  try {
    c10::AutoGradMode grad_mode(need_gradient || c10::GradMode::is_enabled());
    torch::Tensor x = points.to(torch::kFloat32);
    FieldSamples samples;
    if (EvaluateFused(x, need_gradient, &samples)) return samples;
    if (need_gradient && !x.requires_grad()) x = x.detach().requires_grad_(true);
    samples = Evaluate(x, /*need_colour=*/true);
    if (need_gradient) {
      const std::vector<torch::Tensor> g =
          torch::autograd::grad({samples.sdf}, {x}, {at::ones_like(samples.sdf)}, /*retain_graph=*/true,
                                /*create_graph=*/true, /*allow_unused=*/true);
      samples.gradient = g[0].defined() ? g[0] : at::zeros_like(x);
    }
    return samples;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("NeuralField::Query: ", e.what_without_backtrace()));
  }
}

absl::StatusOr<torch::Tensor> NeuralField::QueryChunked(const torch::Tensor& points, bool colour,
                                                        const char* caller) const {
  RETURN_IF_ERROR(CheckPoints(points, /*same_device=*/false));
  try {
    at::NoGradGuard no_grad;
    const torch::Tensor x = points.to(device(), torch::kFloat32);
    std::vector<torch::Tensor> chunks;
    for (int64_t start = 0; start < x.size(0); start += options_.query_chunk_size) {
      const int64_t length = std::min(options_.query_chunk_size, x.size(0) - start);
      const torch::Tensor chunk = x.narrow(0, start, length);
      FieldSamples samples;
      if (!EvaluateFused(chunk, /*need_gradient=*/false, &samples)) samples = Evaluate(chunk, colour);
      chunks.push_back(colour ? samples.rgb : samples.sdf);
    }
    if (chunks.empty()) {
      return colour ? at::zeros({0, 3}, points.options().dtype(torch::kFloat32))
                    : at::zeros({0}, points.options().dtype(torch::kFloat32));
    }
    return at::cat(chunks, 0).to(points.device());
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("NeuralField::", caller, ": ", e.what_without_backtrace()));
  }
}

absl::StatusOr<torch::Tensor> NeuralField::QuerySdf(const torch::Tensor& points) const {
  return QueryChunked(points, /*colour=*/false, "QuerySdf");
}

absl::StatusOr<torch::Tensor> NeuralField::QueryColour(const torch::Tensor& points) const {
  return QueryChunked(points, /*colour=*/true, "QueryColour");
}

std::string NeuralField::Describe() const {
  const NeuralFieldOptions& o = options_;
  std::string text = hash_grid_->Describe();
  absl::StrAppendFormat(
      &text, "positional encoding: %d frequencies%s -> %d channels\n", o.positional_encoding.num_frequencies,
      o.positional_encoding.include_input ? " + input" : "", o.positional_encoding.OutputDim());
  absl::StrAppendFormat(&text, "sdf network: %d -> %d x %d (%s) -> 1 + %d, initial sdf %.3f m\n",
                        o.positional_encoding.OutputDim() + hash_grid_->output_dim(), o.sdf.num_hidden_layers,
                        o.sdf.hidden_dim, o.sdf.activation == MlpActivation::kSoftplus ? "softplus" : "relu",
                        o.sdf.feature_dim, o.sdf.initial_sdf_m);
  absl::StrAppendFormat(&text, "colour network: %d -> %d x %d (%s) -> 3 (sigmoid)\n",
                        o.positional_encoding.OutputDim() + o.sdf.feature_dim, o.colour.num_hidden_layers,
                        o.colour.hidden_dim,
                        o.colour.activation == MlpActivation::kSoftplus ? "softplus" : "relu");
  int64_t count = 0;
  for (const auto& p : parameters()) count += p.numel();
  absl::StrAppendFormat(&text, "parameters: %d on %s\n", count, device().str());
  return text;
}

}  // namespace hislam
