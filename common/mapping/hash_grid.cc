#include "common/mapping/hash_grid.h"

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>
#include <c10/util/Exception.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/mapping/hash_grid_kernels.h"

namespace hislam {
namespace {

// Instant-NGP's hash primes (the first is 1 so that the x coordinate keeps coherence in memory).
constexpr int64_t kPrimeY = 2654435761LL;
constexpr int64_t kPrimeZ = 805459861LL;

// The largest table we accept: 2^26 rows per level (L * 2^26 * F floats is already gigabytes).
constexpr int64_t kMaxLog2TableSize = 26;

// A float [3] tensor (CPU) holding v.
torch::Tensor FloatVector(const Eigen::Vector3d& v) {
  return at::tensor(
      std::vector<float>{static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z())},
      torch::TensorOptions().dtype(torch::kFloat32));
}

}  // namespace

absl::Status AxisAlignedBox::Validate() const {
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(min[i]) || !std::isfinite(max[i]) || !(max[i] > min[i])) {
      return absl::InvalidArgumentError(absl::StrCat(
          "AxisAlignedBox: axis ", i, " must have finite min < max, got [", min[i], ", ", max[i], "]"));
    }
  }
  return absl::OkStatus();
}

absl::Status HashGridOptions::Validate() const {
  if (num_levels < 1 || num_levels > 64) {
    return absl::InvalidArgumentError(
        absl::StrCat("HashGridOptions.num_levels must be in [1, 64], got ", num_levels));
  }
  if (features_per_level < 1 || features_per_level > 64) {
    return absl::InvalidArgumentError(
        absl::StrCat("HashGridOptions.features_per_level must be in [1, 64], got ", features_per_level));
  }
  if (log2_table_size < 1 || log2_table_size > kMaxLog2TableSize) {
    return absl::InvalidArgumentError(absl::StrCat("HashGridOptions.log2_table_size must be in [1, ",
                                                   kMaxLog2TableSize, "], got ", log2_table_size));
  }
  if (base_resolution < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("HashGridOptions.base_resolution must be >= 1, got ", base_resolution));
  }
  if (!std::isfinite(finest_cell_size_m) || finest_cell_size_m <= 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("HashGridOptions.finest_cell_size_m must be finite and > 0, got ", finest_cell_size_m));
  }
  if (!std::isfinite(min_extent_m) || min_extent_m < 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("HashGridOptions.min_extent_m must be finite and >= 0, got ", min_extent_m));
  }
  if (!std::isfinite(init_scale) || init_scale < 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("HashGridOptions.init_scale must be finite and >= 0, got ", init_scale));
  }
  return absl::OkStatus();
}

std::vector<int64_t> HashGridResolutions(const HashGridOptions& options, double max_extent_m) {
  const int64_t levels = options.num_levels;
  const double base = static_cast<double>(options.base_resolution);
  // ceil with a relative tolerance so that e.g. 8.0 / 0.04 = 200.0000001 gives 200 cells, not 201.
  const double ratio = max_extent_m / options.finest_cell_size_m;
  const double finest = std::max(base, std::ceil(ratio * (1.0 - 1e-9)));
  std::vector<int64_t> resolutions(levels, options.base_resolution);
  if (levels == 1) return resolutions;
  const double growth = std::exp((std::log(finest) - std::log(base)) / static_cast<double>(levels - 1));
  for (int64_t l = 0; l < levels; ++l) {
    const double r = std::floor(base * std::pow(growth, static_cast<double>(l)) * (1.0 + 1e-9));
    resolutions[l] = std::max<int64_t>(1, static_cast<int64_t>(r));
  }
  resolutions[levels - 1] = static_cast<int64_t>(finest);
  return resolutions;
}

namespace {

// Corner rows and weights in corner-major layout [8, N, L] (corner c = dx + 2 dy + 4 dz). Every large tensor
// has the points and levels innermost and the small corner / axis dimensions outermost: the broadcasts and
// their backward reductions then run over long contiguous rows. (With [N, L, 8] layouts and per-corner
// slices, the CPU spent most of the double backward in reductions over size-2 axes and in select_backward
// allocating full-size zero gradients.)
HashGridCorners CornerMajorCorners(const torch::Tensor& unit_points, const torch::Tensor& resolutions,
                                   int64_t table_size) {
  TORCH_CHECK(unit_points.dim() == 2 && unit_points.size(1) == 3, "HashGrid: points must be [N, 3]");
  TORCH_CHECK(resolutions.dim() == 1 && resolutions.scalar_type() == torch::kInt64,
              "HashGrid: resolutions must be [L] int64");
  TORCH_CHECK(table_size >= 1, "HashGrid: table_size must be >= 1");
  TORCH_CHECK(unit_points.device() == resolutions.device(), "HashGrid: points and resolutions on one device");
  const int64_t n = unit_points.size(0);
  const int64_t levels = resolutions.size(0);
  const torch::Tensor& u = unit_points;
  const torch::Tensor res_f = resolutions.to(u.scalar_type()).view({1, levels});
  // (lower, upper) selectors over a leading axis of size 2: vertex offset {0, 1}, weight t -> {1 - t, t}.
  const torch::Tensor vertex_offset = at::arange(2, resolutions.options()).view({2, 1, 1});
  const torch::Tensor weight_sign = (vertex_offset * 2 - 1).to(u.scalar_type());  // {-1, 1}
  const torch::Tensor weight_base = (1 - vertex_offset).to(u.scalar_type());      // {1, 0}

  // Per axis: scaled position [N, L], the cell's lower vertex, the fractional position t (the last cell of
  // the unit cube is closed at u = 1, t = 1). floor() is piecewise constant, so t carries the whole
  // derivative w.r.t. the points. Factors [2, N, L] = (1 - t, t); vertex coordinates [2, N, L] = (lower,
  // lower + 1). Coordinates outside [0, 1] (a grown box) give vertices outside the lattice.
  torch::Tensor factors[3], coords[3];
  for (int64_t axis = 0; axis < 3; ++axis) {
    const torch::Tensor scaled = u.select(1, axis).unsqueeze(1) * res_f;
    const torch::Tensor floored = at::floor(scaled.detach());
    // Only u = 1 exactly takes the last cell (t = 1); beyond it (a grown box) the next cell begins.
    const torch::Tensor lower = at::where(scaled.detach() == res_f, res_f - 1.0, floored);
    const torch::Tensor t = scaled - lower;
    factors[axis] = weight_base + weight_sign * t.unsqueeze(0);
    coords[axis] = lower.to(torch::kInt64).unsqueeze(0) + vertex_offset;
  }
  // Broadcast z over the first, y over the second, x over the third of three size-2 axes: flattening them
  // gives c = 4 dz + 2 dy + dx.
  auto spread = [&](const torch::Tensor& t, int64_t axis) {
    std::vector<int64_t> shape = {1, 1, 1, n, levels};
    shape[2 - axis] = 2;
    return t.view(shape);
  };
  const torch::Tensor weights =
      (spread(factors[2], 2) * spread(factors[1], 1) * spread(factors[0], 0)).reshape({8, n, levels});

  const torch::Tensor cx = spread(coords[0], 0), cy = spread(coords[1], 1), cz = spread(coords[2], 2);
  // Dense: one row per vertex of the (N_l + 1)^3 lattice.
  const torch::Tensor side = (resolutions + 1).view({1, 1, 1, 1, levels});
  const torch::Tensor dense_index = cx + side * (cy + side * cz);
  // Hashed: xor of coordinate * prime, modulo the table size. For a power-of-two size the modulo is a mask
  // (also for negative coordinates, in two's complement); otherwise the non-negative remainder.
  // A dense level's vertices off its lattice (a box grown beyond the unit cube) are hashed into the rows the
  // lattice leaves unused, the top 2^k rows with 2^k <= T - (N_l + 1)^3 (again a mask), so that training the
  // grown region does not disturb the lattice; when the lattice fills the table exactly, into the whole
  // table. Per level, hashed vertices therefore go to row offset + (mixed & mask).
  const torch::Tensor mixed = at::bitwise_xor(at::bitwise_xor(cx, cy * kPrimeY), cz * kPrimeZ);
  const torch::Tensor lattice_rows = side * side * side;
  const torch::Tensor dense_level = lattice_rows <= table_size;
  const torch::Tensor spare_rows = (table_size - lattice_rows).clamp_min(1);
  const torch::Tensor spare_pow2 = at::where(
      dense_level & (lattice_rows < table_size),
      at::pow(2.0, at::floor(at::log2(spare_rows.to(torch::kFloat64)))).to(torch::kInt64),
      at::zeros_like(spare_rows));
  const bool power_of_two = (table_size & (table_size - 1)) == 0;
  torch::Tensor hashed_index;
  if (power_of_two) {
    const torch::Tensor offset = at::where(spare_pow2 > 0, table_size - spare_pow2, at::zeros_like(spare_pow2));
    const torch::Tensor mask = at::where(spare_pow2 > 0, spare_pow2 - 1, at::full_like(spare_pow2, table_size - 1));
    hashed_index = offset + at::bitwise_and(mixed, mask);
  } else {
    hashed_index = at::where(spare_pow2 > 0, (table_size - spare_pow2) + at::bitwise_and(mixed, spare_pow2 - 1),
                             at::remainder(mixed, table_size));
  }
  auto within = [&](const torch::Tensor& c) { return (c >= 0) & (c < side); };
  const torch::Tensor on_lattice = dense_level & within(cx) & within(cy) & within(cz);
  const torch::Tensor index = at::where(on_lattice, dense_index, hashed_index).reshape({8, n, levels});
  return {index, weights};
}

}  // namespace

HashGridCorners HashGridCornerIndices(const torch::Tensor& unit_points, const torch::Tensor& resolutions,
                                      int64_t table_size) {
  const HashGridCorners corner_major = CornerMajorCorners(unit_points, resolutions, table_size);
  return {corner_major.indices.permute({1, 2, 0}), corner_major.weights.permute({1, 2, 0})};
}

torch::Tensor HashGridEncode(const torch::Tensor& unit_points, const torch::Tensor& table,
                             const torch::Tensor& resolutions) {
  TORCH_CHECK(table.dim() == 3, "HashGridEncode: table must be [L, T, F]");
  TORCH_CHECK(resolutions.dim() == 1 && resolutions.size(0) == table.size(0),
              "HashGridEncode: resolutions must have one entry per table level");
  TORCH_CHECK(unit_points.device() == table.device() && resolutions.device() == table.device(),
              "HashGridEncode: points, table and resolutions must be on one device");
  const int64_t levels = table.size(0), rows = table.size(1), features = table.size(2);
  const int64_t n = unit_points.size(0);
  // Large batches in chunks: the corner indices and weights are 8 * N * L elements per tensor (90 MB of
  // int64 at the paper's 2048 x 43 points), and allocations beyond the allocator's mmap threshold (32 MiB,
  // allocator.h) are fresh pages each time; on the CPU the page faults cost about a third of the encoding.
  // Chunks of at most 2^21 corner entries stay on the reused heap. Autograd sees one graph per chunk.
  const int64_t max_points = std::max<int64_t>(1, (int64_t{1} << 21) / (8 * levels));
  if (n > max_points && unit_points.device().is_cpu()) {
    std::vector<torch::Tensor> parts;
    for (int64_t start = 0; start < n; start += max_points) {
      parts.push_back(HashGridEncode(unit_points.narrow(0, start, std::min(max_points, n - start)), table,
                                     resolutions));
    }
    return at::cat(parts, 0);
  }
  const HashGridCorners corners = CornerMajorCorners(unit_points.to(table.scalar_type()), resolutions, rows);
  // One gather over all levels: level l's rows start at l * T of the flattened table. Each feature is
  // gathered into its own long row ([F, 8 * N * L]), so that the interpolation below runs over long rows.
  const torch::Tensor level_offset = (at::arange(levels, resolutions.options()) * rows).view({1, 1, levels});
  const torch::Tensor flat_index = (corners.indices + level_offset).reshape({-1});  // [8 * N * L]
  const torch::Tensor entries = table.reshape({-1});  // [L * T * F], row (l * T + t) * F + f
  // One 1-D gather per feature row: the backward of a 1-D index_select is a plain scatter-add loop, while
  // libtorch 1.13's CPU backward of a gather along dim 1 of a 2-D tensor dispatches one tiny add per index
  // (8 * N * L of them), which made the CPU backward 3x slower than the forward.
  std::vector<torch::Tensor> rows_gathered;
  rows_gathered.reserve(features);
  const torch::Tensor first_entry = flat_index * features;
  for (int64_t f = 0; f < features; ++f) rows_gathered.push_back(entries.index_select(0, first_entry + f));
  const torch::Tensor gathered = at::stack(rows_gathered).view({features, 8, n * levels});
  // Trilinear interpolation: sum over the 8 corners.
  const torch::Tensor interpolated =
      (gathered * corners.weights.view({1, 8, n * levels})).sum(1);  // [F, N*L]
  return interpolated.view({features, n, levels}).permute({1, 2, 0}).reshape({n, levels * features});
}

HashGrid::HashGrid(const HashGridOptions& options, const AxisAlignedBox& box, const at::Generator& generator)
    : options_(options), box_(box), origin_(box.min) {
  const Eigen::Vector3d extent = box.Extent();
  max_extent_m_ = extent.maxCoeff();
  if (options.min_extent_m > max_extent_m_) {
    max_extent_m_ = options.min_extent_m;
    origin_ = 0.5 * (box.min + box.max) - Eigen::Vector3d::Constant(0.5 * max_extent_m_);
  }
  const Eigen::Vector3d unit_min = (box.min - origin_) / max_extent_m_;
  const Eigen::Vector3d unit_max = (box.max - origin_) / max_extent_m_;
  const std::vector<int64_t> resolutions = HashGridResolutions(options, max_extent_m_);
  const int64_t rows = table_size();
  for (const int64_t r : resolutions) {
    HashGridLevel level;
    level.resolution = r;
    level.cell_size_m = max_extent_m_ / static_cast<double>(r);
    level.dense = (r + 1) * (r + 1) * (r + 1) <= rows;
    levels_.push_back(level);
  }
  const auto floats = torch::TensorOptions().dtype(torch::kFloat32);
  table_ =
      register_parameter("table", at::empty({options.num_levels, rows, options.features_per_level}, floats)
                                      .uniform_(-options.init_scale, options.init_scale, generator));
  resolutions_ = register_buffer("resolutions", at::tensor(resolutions, torch::kInt64));
  box_min_ = register_buffer("box_min", FloatVector(origin_));
  unit_min_ = register_buffer("unit_min", FloatVector(unit_min));
  unit_max_ = register_buffer("unit_max", FloatVector(unit_max));
}

absl::StatusOr<std::shared_ptr<HashGrid>> HashGrid::Create(const HashGridOptions& options,
                                                           const AxisAlignedBox& box, torch::Device device,
                                                           const at::Generator& generator) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (absl::Status s = box.Validate(); !s.ok()) return s;
  try {
    std::shared_ptr<HashGrid> grid(new HashGrid(options, box, generator));
    grid->to(device);
    return grid;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("HashGrid::Create: ", e.what_without_backtrace()));
  }
}

std::shared_ptr<HashGrid> HashGrid::Clone() const {
  // The constructor's random table is overwritten below, so any seed does; a generator of its own keeps
  // torch's global one untouched.
  std::shared_ptr<HashGrid> copy(new HashGrid(options_, box_, at::detail::createCPUGenerator(0)));
  // A grown grid keeps the normalisation of its creation box, which the constructor derived from box_.
  copy->origin_ = origin_;
  copy->max_extent_m_ = max_extent_m_;
  copy->levels_ = levels_;
  copy->to(table_.device());
  at::NoGradGuard no_grad;
  copy->table_.copy_(table_);
  copy->resolutions_.copy_(resolutions_);
  copy->box_min_.copy_(box_min_);
  copy->unit_min_.copy_(unit_min_);
  copy->unit_max_.copy_(unit_max_);
  return copy;
}

torch::Tensor HashGrid::Normalize(const torch::Tensor& points, torch::Tensor* inside) const {
  TORCH_CHECK(points.dim() == 2 && points.size(1) == 3, "HashGrid: points must be [N, 3]");
  const torch::Tensor u = (points.to(torch::kFloat32) - box_min_) / max_extent_m_;
  if (inside != nullptr) *inside = ((u >= unit_min_) & (u <= unit_max_)).all(1);
  return at::minimum(at::maximum(u, unit_min_), unit_max_);
}

absl::Status HashGrid::GrowBox(const AxisAlignedBox& box) {
  if (absl::Status s = box.Validate(); !s.ok()) return s;
  if ((box.min.array() > box_.min.array()).any() || (box.max.array() < box_.max.array()).any()) {
    return absl::InvalidArgumentError("HashGrid::GrowBox: the new box must contain the current one");
  }
  try {
    at::NoGradGuard no_grad;
    const torch::Tensor unit_min = FloatVector((box.min - origin_) / max_extent_m_).to(unit_min_.device());
    const torch::Tensor unit_max = FloatVector((box.max - origin_) / max_extent_m_).to(unit_max_.device());
    unit_min_.copy_(unit_min);
    unit_max_.copy_(unit_max);
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("HashGrid::GrowBox: ", e.what_without_backtrace()));
  }
  box_ = box;
  return absl::OkStatus();
}

torch::Tensor HashGrid::EncodeNormalized(const torch::Tensor& unit_points) const {
  if (FusedHashGridApplies(unit_points, table_, options_)) {
    std::vector<int64_t> resolutions;
    for (const HashGridLevel& level : levels_) resolutions.push_back(level.resolution);
    return FusedHashGridEncode(unit_points, table_, resolutions);
  }
  return HashGridEncode(unit_points, table_, resolutions_);
}

HashGridEncoding HashGrid::Encode(const torch::Tensor& points) const {
  HashGridEncoding encoding;
  const torch::Tensor u = Normalize(points, &encoding.inside);
  encoding.features = EncodeNormalized(u);
  return encoding;
}

std::string HashGrid::Describe() const {
  std::string text = absl::StrFormat("hash grid: %d levels x %d features, table 2^%d, normalisation %.3f m\n",
                                     options_.num_levels, options_.features_per_level,
                                     options_.log2_table_size, max_extent_m_);
  for (size_t l = 0; l < levels_.size(); ++l) {
    absl::StrAppendFormat(&text, "  level %2d: resolution %5d, cell %.4f m, %s\n", l, levels_[l].resolution,
                          levels_[l].cell_size_m, levels_[l].dense ? "dense" : "hashed");
  }
  return text;
}

}  // namespace hislam
