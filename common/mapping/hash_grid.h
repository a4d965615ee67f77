// Multi-resolution hash encoding of 3-D points (Instant-NGP, Mueller et al. 2022), the h_theta_hash of the
// HI-SLAM hybrid scene representation (Sec. III-C, Eq. (2)).
//
// Geometry. The scene is an axis-aligned box in world metres. Points are normalised isotropically by the
// box's largest extent E: u = (x - box.min) / E, so u lies in [0, extent_i / E] per axis (inside [0, 1]) and
// every level has cubic cells. (With HashGridOptions::min_extent_m above the largest extent, E is that and
// the box sits in the middle of the cube: u = (x - (centre - E / 2)) / E.) Level l has resolution N_l cells
// along E (vertices 0..N_l), with
//   N_0 = base_resolution, N_{L-1} = ceil(E / finest_cell_size_m) (at least N_0),
//   N_l = floor(N_0 * b^l), b = exp((ln N_{L-1} - ln N_0) / (L - 1)) (the per-level growth factor).
// A level whose (N_l + 1)^3 vertices fit the table is indexed densely (x + R y + R^2 z, R = N_l + 1, no
// collisions); finer levels use the spatial hash (x * 1) xor (y * 2654435761) xor (z * 805459861) modulo the
// table size (a power of two, so the modulo is a mask). Features of the 8 cell corners are interpolated
// trilinearly and the levels concatenated: [N, L * F].
//
// Differentiability. Everything is torch tensor code, so autograd gives gradients w.r.t. the table (for
// Adam) and w.r.t. the input points: the trilinear weights are polynomials in the fractional position, the
// cell index (floor) is piecewise constant. The gradient w.r.t. x is itself differentiable (double backward),
// which the normal loss needs (Eq. (5) normals are SDF gradients). The gradient is discontinuous across cell
// faces (trilinear interpolation is C0), as in Instant-NGP.
//
// Outside the box. Points are clamped to the box for the lookup and reported in a mask; the caller (the
// neural field) decides what outside means (free space).
//
// Growing. GrowBox() enlarges the box without touching what was learned: the normalisation (origin and
// scale E fixed at creation, see Geometry) and the level resolutions stay fixed, so every point keeps its
// cells and table rows; the grown box only widens the range of valid points, whose normalised coordinates
// may then leave [0, 1]. Cells there exist on every level (hashed; a dense level hashes its vertices off the
// lattice into the rows the lattice leaves unused), so the finest cell stays finest_cell_size_m. Beyond
// [0, 1] the positional encoding (period 1 in u, positional_encoding.h) repeats except for its raw term,
// which is why the mapper normalises by a room-sized cube that the growth rarely leaves.
//
// HashGridEncode() is a free function over tensors so that a fused CUDA kernel can replace it later without
// changing the module.
#pragma once

#include <ATen/core/Generator.h>
#include <torch/nn/module.h>
#include <torch/types.h>

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace hislam {

// An axis-aligned box in world coordinates, metres. Valid when max > min on every axis.
struct AxisAlignedBox {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Ones();

  Eigen::Vector3d Extent() const { return max - min; }
  absl::Status Validate() const;
};

struct HashGridOptions {
  // Number of resolution levels L. Default 16 (paper Sec. IV-A).
  int64_t num_levels = 16;
  // Features per level F. Default 2 (Instant-NGP, GO-SLAM). The encoding has L * F channels.
  int64_t features_per_level = 2;
  // Table entries per level T = 2^log2_table_size. Default 16 (rooms); the paper uses 19 for the apartment.
  int64_t log2_table_size = 16;
  // Cells along the box's largest extent at the coarsest level. Default 16 (paper).
  int64_t base_resolution = 16;
  // Cell size of the finest level, metres: its resolution is ceil(largest extent / this). Default 0.04
  // (paper).
  double finest_cell_size_m = 0.04;
  // The normalisation scale E is at least this (metres): a smaller box is centred in a cube of this side.
  // A box that will grow (HashGrid::GrowBox) then keeps its growth on the levels' lattices, and the coarse
  // levels' cells are sized for the scene rather than for its first view. Default 0 (E = the box's largest
  // extent).
  double min_extent_m = 0.0;
  // Table entries start uniform in [-init_scale, init_scale]. Default 1e-4 (Instant-NGP).
  double init_scale = 1e-4;
  // On a CUDA device, encode with the fused kernels of hash_grid_kernels.h (forward, both gradients and
  // their derivatives for the normal loss, one launch each) instead of the tensor code, which stays the CPU
  // path and the reference. Default true: their CUDA test
  // (HashGridTest.FusedEncodingMatchesTheTensorCodeUpToTheDoubleBackward/Cuda) passed on an H100
  // (2026-12-22), and they took hislam_bench_field from 10.3 to 7.4 ms per iteration there. No effect on
  // CPU tensors or in builds without HISLAM_WITH_CUDA.
  bool cuda_kernels = true;
  // Tests only: run the kernels' arithmetic through host loops on CPU tensors. Default false.
  bool fused_arithmetic_on_cpu = false;

  absl::Status Validate() const;
};

// One level of the grid, for logging and tests.
struct HashGridLevel {
  int64_t resolution = 0;    // cells along the box's largest extent (vertices 0..resolution)
  double cell_size_m = 0.0;  // largest extent / resolution
  bool dense = false;        // (resolution + 1)^3 <= table size: one entry per vertex, no hashing
};

// Per-level resolutions (N_l above) for the options and a box's largest extent (metres).
std::vector<int64_t> HashGridResolutions(const HashGridOptions& options, double max_extent_m);

// Table rows of the 8 corners of the cell holding each point, and their trilinear weights (for tests and
// tools; HashGridEncode uses a corner-major layout internally, these are permuted views of it).
struct HashGridCorners {
  torch::Tensor indices;  // [N, L, 8] int64, row within the level's table, in [0, T)
  torch::Tensor weights;  // [N, L, 8] float, sum 1 per point and level; differentiable w.r.t. the points
};

// unit_points: [N, 3] float normalised coordinates ([0, 1] for the box at creation; outside it, see
// "Growing"). resolutions: [L] int64, on the points' device. table_size: T. Corner c = (dx, dy, dz) is at
// index c = dx + 2 dy + 4 dz.
HashGridCorners HashGridCornerIndices(const torch::Tensor& unit_points, const torch::Tensor& resolutions,
                                      int64_t table_size);

// The encoding: [N, L * F] (level-major: level l occupies columns l*F .. l*F + F - 1). table: [L, T, F]
// float, same device as the points. Throws c10::Error on shape or device mismatch (programmer error).
torch::Tensor HashGridEncode(const torch::Tensor& unit_points, const torch::Tensor& table,
                             const torch::Tensor& resolutions);

struct HashGridEncoding {
  torch::Tensor features;  // [N, L * F]
  torch::Tensor inside;    // [N] bool: the point lies in the box (closed); outside points were clamped
};

// The module: one [L, T, F] parameter "table" (every level gets T rows; dense levels use the first
// (N_l + 1)^3). Box and resolutions are buffers, so module->to(device) moves everything.
class HashGrid : public torch::nn::Module {
 public:
  // InvalidArgument for bad options or box. The module is on `device`, float32.
  // The table's initial values come from `generator` (a CPU one; torch's default when undefined).
  static absl::StatusOr<std::shared_ptr<HashGrid>> Create(const HashGridOptions& options,
                                                          const AxisAlignedBox& box,
                                                          torch::Device device = torch::kCPU,
                                                          const at::Generator& generator = at::Generator());

  // points: [N, 3] world metres (any float dtype; computed in float32) on the module's device.
  // Throws c10::Error on a bad shape.
  HashGridEncoding Encode(const torch::Tensor& points) const;

  // Enlarges the box (which must contain the current one) keeping the table and the normalisation (see
  // "Growing" above). InvalidArgument for an invalid or smaller box.
  absl::Status GrowBox(const AxisAlignedBox& box);

  // A deep copy on the same device: the same options, box and normalisation, the table's current values,
  // no autograd history and no tensor shared with this grid (training one leaves the other as it was).
  // Throws c10::Error when the device is out of memory.
  std::shared_ptr<HashGrid> Clone() const;

  // World points -> isotropically normalised coordinates clamped to the box ([N, 3], see the file comment);
  // `inside` (if not null) gets the [N] bool mask of points in the box.
  torch::Tensor Normalize(const torch::Tensor& points, torch::Tensor* inside = nullptr) const;

  // Encoding of already normalised coordinates (Normalize()'s output).
  torch::Tensor EncodeNormalized(const torch::Tensor& unit_points) const;

  int64_t output_dim() const { return options_.num_levels * options_.features_per_level; }
  int64_t table_size() const { return int64_t{1} << options_.log2_table_size; }
  const torch::Tensor& table() const { return table_; }
  const std::vector<HashGridLevel>& levels() const { return levels_; }
  const HashGridOptions& options() const { return options_; }
  const AxisAlignedBox& box() const { return box_; }
  // The normalisation's scale E: the largest extent of the box at creation, or min_extent_m (GrowBox keeps
  // it).
  double max_extent_m() const { return max_extent_m_; }
  // One line per level: resolution, cell size, dense or hashed (for logging the effective configuration).
  std::string Describe() const;

 private:
  HashGrid(const HashGridOptions& options, const AxisAlignedBox& box, const at::Generator& generator);

  HashGridOptions options_;
  AxisAlignedBox box_;      // the current (possibly grown) box
  Eigen::Vector3d origin_;  // box.min at creation: the normalisation's origin
  double max_extent_m_ = 1.0;
  std::vector<HashGridLevel> levels_;
  torch::Tensor table_;        // [L, T, F] parameter
  torch::Tensor resolutions_;  // [L] int64 buffer
  torch::Tensor box_min_;      // [3] float buffer: origin_
  torch::Tensor unit_min_;     // [3] float buffer: the current box's min, normalised
  torch::Tensor unit_max_;     // [3] float buffer: the current box's max, normalised
};

}  // namespace hislam
