// The neural field of the mapper (Sec. III-C): hash grid h_hash + positional encoding gamma + SDF network
// (Eq. (2)) + colour network (Eq. (3)), one torch module whose parameters() are
// theta = {theta_hash, theta_sdf, theta_color} for the optimiser (use hash_grid() / sdf_network() /
// colour_network() to give them separate learning rates).
//
// Query() evaluates everything at world points and, on request, the SDF gradient w.r.t. the points with
// create_graph (the normal loss differentiates it again). Points outside the map box get the constant
// outside_sdf_m ("free space", no gradient) and are flagged in `inside`; their colour is still evaluated at
// the clamped position (harmless: their rendering weight is negligible).
//
// QuerySdf() / QueryColour() are gradient-free chunked evaluations for meshing.
#pragma once

#include <torch/nn/module.h>
#include <torch/types.h>

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/mapping/hash_grid.h"
#include "common/mapping/positional_encoding.h"
#include "common/mapping/sdf_network.h"

namespace hislam {

struct NeuralFieldOptions {
  HashGridOptions hash_grid;
  PositionalEncodingOptions positional_encoding;
  SdfNetworkOptions sdf;
  ColourNetworkOptions colour;
  // SDF reported outside the map box, metres. Default 0.10 (the truncation distance: free space).
  double outside_sdf_m = 0.10;
  // Points per chunk in QuerySdf() / QueryColour(). Default 65536 (a few tens of MB of intermediates).
  int64_t query_chunk_size = 65536;
  // Seed of the initial hash table and MLP weights (drawn from a generator of their own, not torch's global
  // one, so that a map is reproducible).
  uint64_t initialisation_seed = 0;
  // CUDA builds on a CUDA device: the whole query (encoding, both networks, the SDF gradient) and its
  // backward, including the double backward of the normal loss, as fused kernels (field_kernels.h) instead
  // of some four hundred autograd ops per mapping iteration. Used where the networks have the paper's shape
  // (two hidden layers of 32 units), the points do not require a gradient and hash_grid.cuda_kernels is on;
  // the tensor code (the CPU path and the reference) runs otherwise, or everywhere with false. Default true.
  bool cuda_kernels = true;
  // Tests only: run the fused kernels' arithmetic through host loops on CPU tensors. Default false.
  bool fused_arithmetic_on_cpu = false;

  absl::Status Validate() const;
};

struct FieldSamples {
  torch::Tensor sdf;       // [N] metres (outside_sdf_m outside the box)
  torch::Tensor feature;   // [N, feature_dim] (h of Eq. (2))
  torch::Tensor rgb;       // [N, 3] in [0, 1]
  torch::Tensor gradient;  // [N, 3] d sdf / d x (world), only when asked for; zero outside the box
  torch::Tensor inside;    // [N] bool
  bool fused = false;      // computed by the fused kernels (NeuralFieldOptions::cuda_kernels)
};

// Unit normals from SDF gradients [..., 3]: g / max(|g|, eps). Zero gradients give zero normals.
torch::Tensor SdfNormals(const torch::Tensor& gradient, double eps = 1e-8);

class NeuralField : public torch::nn::Module {
 public:
  // InvalidArgument for bad options or box. The field lives on `device`, float32.
  static absl::StatusOr<std::shared_ptr<NeuralField>> Create(const NeuralFieldOptions& options,
                                                             const AxisAlignedBox& box,
                                                             torch::Device device = torch::kCPU);

  // points: [N, 3] world metres on the field's device. need_gradient: also return the SDF gradient
  // w.r.t. the points, built with create_graph so that losses on it reach the parameters (this enables grad
  // mode locally; it cannot run under c10::InferenceMode). If the points require grad themselves (e.g. pose
  // refinement), the graph to them is kept. InvalidArgument for bad shapes or devices.
  absl::StatusOr<FieldSamples> Query(const torch::Tensor& points, bool need_gradient = false) const;

  // Gradient-free, chunked: SDF [N] / RGB [N, 3] at world points (any device: computed on the field's
  // device, returned on the points' device).
  absl::StatusOr<torch::Tensor> QuerySdf(const torch::Tensor& points) const;
  absl::StatusOr<torch::Tensor> QueryColour(const torch::Tensor& points) const;

  // A deep copy on the same device (HashGrid::Clone, the networks' weights copied): a fixed field to read
  // while this one trains on, e.g. for meshing outside a map's lock. Internal when the copy fails (out of
  // device memory).
  absl::StatusOr<std::shared_ptr<NeuralField>> Clone() const;

  // Whether Query() on these points runs through the fused kernels (NeuralFieldOptions::cuda_kernels).
  bool FusedKernelsApply(const torch::Tensor& points) const;

  const std::shared_ptr<HashGrid>& hash_grid() const { return hash_grid_; }
  const std::shared_ptr<SdfNetwork>& sdf_network() const { return sdf_network_; }
  const std::shared_ptr<ColourNetwork>& colour_network() const { return colour_network_; }
  const NeuralFieldOptions& options() const { return options_; }
  torch::Device device() const { return hash_grid_->table().device(); }
  // The effective configuration (grid levels, network sizes) for logging at start-up.
  std::string Describe() const;

 private:
  explicit NeuralField(const NeuralFieldOptions& options) : options_(options) {}
  // Unchecked evaluation; `x` must already be float32 on the field's device.
  FieldSamples Evaluate(const torch::Tensor& x, bool need_colour) const;
  // Through the fused kernels when they apply (see NeuralFieldOptions::cuda_kernels): samples with the
  // gradient when asked for; false when they do not apply. `x` float32 on the field's device.
  bool EvaluateFused(const torch::Tensor& x, bool need_gradient, FieldSamples* samples) const;
  // Gradient-free evaluation in chunks of options_.query_chunk_size: rgb [N,3] when colour, else sdf [N].
  absl::StatusOr<torch::Tensor> QueryChunked(const torch::Tensor& points, bool colour,
                                             const char* caller) const;
  absl::Status CheckPoints(const torch::Tensor& points, bool same_device) const;

  NeuralFieldOptions options_;
  std::shared_ptr<HashGrid> hash_grid_;
  std::shared_ptr<SdfNetwork> sdf_network_;
  std::shared_ptr<ColourNetwork> colour_network_;
};

}  // namespace hislam
