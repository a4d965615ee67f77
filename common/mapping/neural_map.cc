#include "common/mapping/neural_map.h"

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>
#include <c10/core/InferenceMode.h>
#include <c10/util/Exception.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "common/core/allocator.h"
#include "common/core/status_macros.h"
#include "common/core/timer.h"
#include "common/mapping/rendering_loss_kernels.h"

namespace hislam {
namespace {

bool Finite(double v) { return std::isfinite(v); }

absl::Status InvalidOption(const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat("NeuralMapOptions: ", what));
}

// Robust per-axis bounds of points [N, 3] (CPU float64): the q and 1 - q quantiles.
Eigen::AlignedBox3d QuantileBounds(const torch::Tensor& points, double q) {
  Eigen::AlignedBox3d box;
  if (points.size(0) == 0) return box;
  const torch::Tensor sorted = std::get<0>(points.sort(0));
  const int64_t n = points.size(0);
  const int64_t lo = std::clamp<int64_t>(static_cast<int64_t>(std::floor(q * (n - 1))), 0, n - 1);
  const int64_t hi = std::clamp<int64_t>(static_cast<int64_t>(std::ceil((1.0 - q) * (n - 1))), 0, n - 1);
  const auto a = sorted.accessor<double, 2>();
  box.extend(Eigen::Vector3d(a[lo][0], a[lo][1], a[lo][2]));
  box.extend(Eigen::Vector3d(a[hi][0], a[hi][1], a[hi][2]));
  return box;
}

torch::Tensor RotationTensor(const Se3d& pose) {
  const Eigen::Matrix3d r = pose.rotation().Matrix();
  torch::Tensor t = torch::empty({3, 3}, torch::kFloat64);
  auto a = t.accessor<double, 2>();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) a[i][j] = r(i, j);
  return t;
}

torch::Tensor TranslationTensor(const Se3d& pose) {
  const Eigen::Vector3d v = pose.translation();
  return torch::tensor({v.x(), v.y(), v.z()}, torch::kFloat64);
}

// Bilinear interpolation on grids [K, h, w] at continuous grid coordinates (gx, gy) [R] of keyframes k [R],
// over the valid (> 0, finite) neighbours only: the weights of invalid corners are dropped and the rest
// renormalised. Returns the value [R] (0 where no corner is valid).
torch::Tensor BilinearOverValid(const torch::Tensor& grids, const torch::Tensor& k, const torch::Tensor& gx,
                                const torch::Tensor& gy) {
  const int64_t h = grids.size(1), w = grids.size(2);
  const torch::Tensor flat = grids.reshape({-1});
  const torch::Tensor x0 = gx.floor(), y0 = gy.floor();
  const torch::Tensor fx = gx - x0, fy = gy - y0;
  torch::Tensor sum = torch::zeros_like(gx), weight = torch::zeros_like(gx);
  for (int dy = 0; dy < 2; ++dy) {
    for (int dx = 0; dx < 2; ++dx) {
      const torch::Tensor xi = (x0 + dx).to(torch::kInt64), yi = (y0 + dy).to(torch::kInt64);
      const torch::Tensor in = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h);
      const torch::Tensor index = (k * h + yi.clamp(0, h - 1)) * w + xi.clamp(0, w - 1);
      const torch::Tensor value = flat.index_select(0, index);
      const torch::Tensor valid = in & (value > 0) & torch::isfinite(value);
      const torch::Tensor wgt = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy) * valid.to(gx.scalar_type());
      sum = sum + wgt * torch::where(valid, value, torch::zeros_like(value));
      weight = weight + wgt;
    }
  }
  return torch::where(weight > 1e-6, sum / weight.clamp_min(1e-6), torch::zeros_like(sum));
}

}  // namespace

absl::Status NeuralMapOptions::Validate() const {
  RETURN_IF_ERROR(field.Validate());
  RETURN_IF_ERROR(rendering.Validate());
  RETURN_IF_ERROR(sampling.Validate());
  RETURN_IF_ERROR(losses.Validate());
  RETURN_IF_ERROR(meshing.Validate());
  RETURN_IF_ERROR(culling.Validate());
  if (rays_per_iteration < 1) return InvalidOption("rays_per_iteration must be >= 1");
  if (!(certainty_fraction >= 0.0 && certainty_fraction <= 1.0))
    return InvalidOption("certainty_fraction must be in [0, 1]");
  if (!(min_relative_variance > 0.0) || !Finite(min_relative_variance))
    return InvalidOption("min_relative_variance must be positive");
  if (iterations_per_keyframe < 0 || iterations_after_global_update < 0)
    return InvalidOption("iteration counts must be >= 0");
  if (!(hash_grid_learning_rate > 0.0) || !(network_learning_rate > 0.0) ||
      !Finite(hash_grid_learning_rate) || !Finite(network_learning_rate))
    return InvalidOption("learning rates must be positive");
  if (!(max_depth_m > 0.0) || !Finite(max_depth_m)) return InvalidOption("max_depth_m must be positive");
  if (!(far_margin >= 1.0) || !Finite(far_margin)) return InvalidOption("far_margin must be >= 1");
  if (fixed_bounds) RETURN_IF_ERROR(bounds.Validate());
  if (!(bounds_margin_m >= 0.0) || !(bounds_growth_m >= 0.0) || !Finite(bounds_margin_m) ||
      !Finite(bounds_growth_m))
    return InvalidOption("bounds margins must be >= 0");
  if (bounds_points_per_keyframe < 1) return InvalidOption("bounds_points_per_keyframe must be >= 1");
  if (!(grown_normalization_extent_m >= 0.0) || !Finite(grown_normalization_extent_m))
    return InvalidOption("grown_normalization_extent_m must be >= 0");
  return absl::OkStatus();
}

DepthFromInverse DepthFromInverseDepth(const torch::Tensor& inverse_depth, const torch::Tensor& variance,
                                       double scale, double min_inverse_depth) {
  DepthFromInverse out;
  const torch::Tensor inv = inverse_depth.to(torch::kFloat32);
  const torch::Tensor valid = (inv > min_inverse_depth) & torch::isfinite(inv);
  const torch::Tensor safe = torch::where(valid, inv, torch::ones_like(inv));
  out.depth = torch::where(valid, scale / safe, torch::zeros_like(inv));
  if (variance.defined()) {
    const torch::Tensor var = variance.to(torch::kFloat32) / safe.pow(4);
    out.variance = torch::where(valid, var, torch::full_like(var, std::numeric_limits<float>::infinity()));
  }
  return out;
}

NeuralMap::NeuralMap(const NeuralMapOptions& options, const CameraCalibration& calibration,
                     torch::Device device)
    : options_(options),
      calibration_(calibration),
      device_(device),
      generator_(at::detail::createCPUGenerator(options.seed)) {}

absl::StatusOr<std::unique_ptr<NeuralMap>> NeuralMap::Create(const NeuralMapOptions& options,
                                                             const CameraCalibration& calibration,
                                                             torch::Device device) {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(calibration.Validate());
  TuneAllocatorForLargeTensors();
  std::unique_ptr<NeuralMap> map(new NeuralMap(options, calibration, device));
  map->far_m_ = options.sampling.far_m;
  if (options.fixed_bounds) {
    map->observed_.extend(options.bounds.min);
    map->observed_.extend(options.bounds.max);
    RETURN_IF_ERROR(map->CreateField(options.bounds));
  }
  return map;
}

AxisAlignedBox NeuralMap::field_box() const {
  if (field_ == nullptr) return AxisAlignedBox{Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  return field_->hash_grid()->box();
}

std::vector<int64_t> NeuralMap::keyframe_ids() const {
  std::vector<int64_t> ids;
  for (const auto& [id, entry] : keyframes_) ids.push_back(id);
  return ids;
}

absl::StatusOr<Se3d> NeuralMap::KeyframePose(int64_t id) const {
  auto it = keyframes_.find(id);
  if (it == keyframes_.end()) return absl::NotFoundError(absl::StrCat("NeuralMap: unknown keyframe ", id));
  return it->second.world_from_camera;
}

absl::Status NeuralMap::CheckKeyframe(const MapKeyframe& keyframe) const {
  const std::string where = absl::StrCat("NeuralMap: keyframe ", keyframe.id, ": ");
  if (!keyframe.world_from_camera.AllFinite()) {
    return absl::InvalidArgumentError(where + "pose is not finite");
  }
  const torch::Tensor& image = keyframe.image;
  if (!image.defined()) {
    if (keyframes_.count(keyframe.id) == 0)
      return absl::InvalidArgumentError(where + "a new keyframe needs its image");
  } else if (image.dim() != 3 || image.size(0) != 3 || image.size(1) != calibration_.height ||
             image.size(2) != calibration_.width || image.scalar_type() != torch::kUInt8) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, "image must be [3, ", calibration_.height, ", ", calibration_.width, "] uint8"));
  }
  const torch::Tensor& depth = keyframe.depth;
  if (!depth.defined() || depth.dim() != 2 || depth.size(0) < 1 || depth.size(1) < 1 ||
      depth.size(0) > calibration_.height || depth.size(1) > calibration_.width ||
      !depth.is_floating_point()) {
    return absl::InvalidArgumentError(where + "depth must be a float [h, w] grid no larger than the image");
  }
  if (keyframe.depth_variance.defined() && keyframe.depth_variance.sizes() != depth.sizes()) {
    return absl::InvalidArgumentError(where + "depth_variance must have the depth's shape");
  }
  if (image.defined() && keyframe.normal_prior.defined() &&
      (keyframe.normal_prior.dim() != 3 || keyframe.normal_prior.size(0) != calibration_.height ||
       keyframe.normal_prior.size(1) != calibration_.width || keyframe.normal_prior.size(2) != 3 ||
       !keyframe.normal_prior.is_floating_point() ||
       !torch::isfinite(keyframe.normal_prior).all().item<bool>())) {
    return absl::InvalidArgumentError(absl::StrCat(where, "normal_prior must be a finite float [",
                                                   calibration_.height, ", ", calibration_.width, ", 3]"));
  }
  // Replacing the only keyframe may change the grid and the variance convention.
  const bool replaces_only_keyframe = keyframes_.size() == 1 && keyframes_.count(keyframe.id) == 1;
  if (!keyframes_.empty() && !replaces_only_keyframe) {
    const Entry& other = keyframes_.begin()->second;
    if (other.depth.sizes() != depth.sizes()) {
      return absl::InvalidArgumentError(absl::StrCat(where, "depth grid ", depth.size(1), "x", depth.size(0),
                                                     " differs from the map's ", other.depth.size(1), "x",
                                                     other.depth.size(0)));
    }
    if (other.variance.defined() != keyframe.depth_variance.defined()) {
      return absl::InvalidArgumentError(where + "either every keyframe has a depth variance or none has");
    }
  }
  return absl::OkStatus();
}

Eigen::AlignedBox3d NeuralMap::KeyframeBounds(const Se3d& world_from_camera,
                                              const torch::Tensor& depth) const {
  const int64_t h = depth.size(0), w = depth.size(1);
  const PinholeIntrinsics k =
      ScaleIntrinsics(calibration_.intrinsics, static_cast<double>(w) / calibration_.width,
                      static_cast<double>(h) / calibration_.height);
  const torch::Tensor d = depth.to(torch::kCPU, torch::kFloat64).reshape({-1});
  const int64_t stride = std::max<int64_t>(
      1, static_cast<int64_t>(std::ceil(static_cast<double>(h * w) / options_.bounds_points_per_keyframe)));
  const torch::Tensor index = torch::arange(0, h * w, stride, torch::kInt64);
  const torch::Tensor z = d.index_select(0, index);
  const torch::Tensor valid = (z > 0) & torch::isfinite(z) & (z <= options_.max_depth_m);
  const torch::Tensor idx = index.masked_select(valid);
  const torch::Tensor zz = z.masked_select(valid);
  const torch::Tensor x = (idx.remainder(w).to(torch::kFloat64) - k.cx) / k.fx * zz;
  const torch::Tensor y = (idx.div(w, "floor").to(torch::kFloat64) - k.cy) / k.fy * zz;
  const torch::Tensor camera = torch::stack({x, y, zz}, 1);
  const torch::Tensor world = camera.matmul(RotationTensor(world_from_camera).t()) +
                              TranslationTensor(world_from_camera).view({1, 3});
  Eigen::AlignedBox3d box = QuantileBounds(world, 0.01);
  box.extend(world_from_camera.translation());
  return box;
}

absl::Status NeuralMap::CreateField(const AxisAlignedBox& box) {
  NeuralFieldOptions field = options_.field;
  if (!options_.fixed_bounds) {
    field.hash_grid.min_extent_m =
        std::max(field.hash_grid.min_extent_m, options_.grown_normalization_extent_m);
  }
  field.initialisation_seed = options_.seed;
  ASSIGN_OR_RETURN(field_, NeuralField::Create(field, box, device_));
  std::vector<torch::Tensor> networks = field_->sdf_network()->parameters();
  for (const torch::Tensor& p : field_->colour_network()->parameters()) networks.push_back(p);
  ASSIGN_OR_RETURN(FlatAdam optimizer,
                   FlatAdam::Create({{field_->hash_grid()->parameters(), options_.hash_grid_learning_rate},
                                     {networks, options_.network_learning_rate}}));
  optimizer_ = std::make_unique<FlatAdam>(std::move(optimizer));
  return absl::OkStatus();
}

absl::Status NeuralMap::EnsureFieldCoversBounds() {
  if (options_.fixed_bounds || observed_.isEmpty()) return absl::OkStatus();
  const Eigen::Vector3d need_min = observed_.min().array() - options_.bounds_margin_m;
  const Eigen::Vector3d need_max = observed_.max().array() + options_.bounds_margin_m;
  if (field_ != nullptr) {
    const AxisAlignedBox have = field_->hash_grid()->box();
    if ((need_min.array() >= have.min.array()).all() && (need_max.array() <= have.max.array()).all())
      return absl::OkStatus();
    // Grow only the exceeded sides, with extra room, and keep the rest of the old box.
    AxisAlignedBox grown = have;
    for (int a = 0; a < 3; ++a) {
      if (need_min[a] < have.min[a]) grown.min[a] = need_min[a] - options_.bounds_growth_m;
      if (need_max[a] > have.max[a]) grown.max[a] = need_max[a] + options_.bounds_growth_m;
    }
    // The grid keeps its table and normalisation (HashGrid::GrowBox), so nothing learned is lost and no
    // retraining is owed; the new region is trained by the iterations of the keyframes that see it.
    RETURN_IF_ERROR(field_->hash_grid()->GrowBox(grown));
    ++stats_.bounds_growths;
    return absl::OkStatus();
  }
  AxisAlignedBox box{need_min, need_max};
  // A degenerate axis (a single flat keyframe) still needs a positive extent.
  for (int a = 0; a < 3; ++a) {
    if (box.max[a] - box.min[a] < 1e-3) {
      box.min[a] -= 0.5;
      box.max[a] += 0.5;
    }
  }
  return CreateField(box);
}

absl::Status NeuralMap::UpsertKeyframe(const MapKeyframe& keyframe) {
  RETURN_IF_ERROR(CheckKeyframe(keyframe));
  try {
    const auto existing = keyframes_.find(keyframe.id);
    const bool is_new = existing == keyframes_.end();
    Entry entry;
    entry.world_from_camera = keyframe.world_from_camera;
    if (keyframe.image.defined()) {
      entry.image = keyframe.image.to(device_).contiguous();
      if (keyframe.normal_prior.defined()) {
        // int8 keeps the direction within half a degree at a quarter of float's memory.
        entry.normals = (keyframe.normal_prior.to(device_, torch::kFloat32) * 127.0f)
                            .round()
                            .clamp(-127, 127)
                            .to(torch::kInt8)
                            .contiguous();
      }
    } else {
      entry.image = existing->second.image;  // CheckKeyframe: the map holds the keyframe
      entry.normals = existing->second.normals;
    }
    // The depth is cleaned on the CPU (it is small) and kept there too, so that its bounds and maximum
    // need no download from the device.
    torch::Tensor depth = keyframe.depth.to(torch::kCPU, torch::kFloat32);
    depth = torch::where(torch::isfinite(depth) & (depth > 0) & (depth <= options_.max_depth_m), depth,
                         torch::zeros_like(depth))
                .contiguous();
    entry.depth_host = depth;
    entry.depth = depth.to(device_);
    if (keyframe.depth_variance.defined())
      entry.variance = keyframe.depth_variance.to(device_, torch::kFloat32).contiguous();
    entry.bounds = KeyframeBounds(entry.world_from_camera, entry.depth_host);
    keyframes_[keyframe.id] = std::move(entry);
    observed_.extend(keyframes_[keyframe.id].bounds);
    const double max_depth = depth.max().item<double>();
    far_m_ = std::max(far_m_, std::min(options_.max_depth_m, max_depth) * options_.far_margin);
    if (is_new) {
      ++stats_.keyframes_added;
      pending_iterations_ += options_.iterations_per_keyframe;
    }
    stacked_dirty_ = true;
    return EnsureFieldCoversBounds();
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("NeuralMap::UpsertKeyframe: ", e.what_without_backtrace()));
  }
}

absl::Status NeuralMap::RemoveKeyframe(int64_t id) {
  if (keyframes_.erase(id) == 0) return absl::NotFoundError(absl::StrCat("NeuralMap: unknown keyframe ", id));
  ++stats_.keyframes_removed;
  stacked_dirty_ = true;
  return absl::OkStatus();
}

absl::Status NeuralMap::SetPoses(const std::vector<std::pair<int64_t, Se3d>>& world_from_camera) {
  for (const auto& [id, pose] : world_from_camera) {
    if (keyframes_.count(id) == 0)
      return absl::NotFoundError(absl::StrCat("NeuralMap: unknown keyframe ", id));
    if (!pose.AllFinite())
      return absl::InvalidArgumentError(absl::StrCat("NeuralMap: pose of keyframe ", id, " is not finite"));
  }
  for (const auto& [id, pose] : world_from_camera) {
    Entry& entry = keyframes_[id];
    entry.world_from_camera = pose;
    entry.bounds = KeyframeBounds(pose, entry.depth_host);
    observed_.extend(entry.bounds);
  }
  ++stats_.global_updates;
  pending_iterations_ += options_.iterations_after_global_update;
  poses_dirty_ = true;
  return EnsureFieldCoversBounds();
}

void NeuralMap::RestackPoses() {
  std::vector<torch::Tensor> rotations, translations;
  for (const int64_t id : stacked_.ids) {
    rotations.push_back(RotationTensor(keyframes_[id].world_from_camera));
    translations.push_back(TranslationTensor(keyframes_[id].world_from_camera));
  }
  stacked_.rotations = torch::stack(rotations).to(device_, torch::kFloat32);
  stacked_.translations = torch::stack(translations).to(device_, torch::kFloat32);
  poses_dirty_ = false;
}

namespace {

// The first `count` rows of *storage ([capacity, row_shape...]), which is replaced by storage for twice
// `count` rows (its contents dropped; ++*allocations) when it has fewer rows or another shape or type.
torch::Tensor Rows(torch::Tensor* storage, int64_t count, const std::vector<int64_t>& row_shape,
                   const torch::TensorOptions& options, int64_t* allocations) {
  const bool fits = storage->defined() && storage->size(0) >= count && storage->dtype() == options.dtype() &&
                    storage->device() == options.device() && storage->sizes().slice(1).vec() == row_shape;
  if (!fits) {
    std::vector<int64_t> shape = {std::max<int64_t>(2 * count, 8)};
    shape.insert(shape.end(), row_shape.begin(), row_shape.end());
    *storage = torch::empty(shape, options);
    ++*allocations;
  }
  return storage->narrow(0, 0, count);
}

}  // namespace

void NeuralMap::Restack() {
  // The stacked tensors are rewritten in place in storage that doubles when it runs out, instead of stacked
  // anew after every new keyframe: that asked the CUDA caching allocator for blocks one keyframe larger each
  // time (about 8 MB per keyframe with the temporaries at 512 x 384). Measured on an H100 it was not what
  // drove the GPU peak of long runs (the allocator's fragmented reserve was; see ApplyCudaAllocatorDefaults),
  // but it keeps the allocations per keyframe constant (NeuralMapStats::stack_allocations).
  stacked_.ids = keyframe_ids();
  TORCH_CHECK(!stacked_.ids.empty(), "NeuralMap::Restack: no keyframes");  // Optimize checks first
  const int64_t count = static_cast<int64_t>(stacked_.ids.size());
  const int64_t height = calibration_.height, width = calibration_.width;
  const auto on_device = torch::TensorOptions().device(device_);
  bool with_variance = true;
  stacked_.has_normals = false;
  for (const int64_t id : stacked_.ids) {
    const Entry& e = keyframes_[id];
    with_variance = with_variance && e.variance.defined();
    stacked_.has_normals = stacked_.has_normals || e.normals.defined();
  }
  const Entry& first = keyframes_[stacked_.ids.front()];
  const std::vector<int64_t> grid = {first.depth.size(0), first.depth.size(1)};
  stacked_.images = Rows(&stacked_.image_storage, count, {height, width, 3}, on_device.dtype(torch::kFloat32),
                         &stats_.stack_allocations);
  stacked_.depths =
      Rows(&stacked_.depth_storage, count, grid, on_device.dtype(torch::kFloat32), &stats_.stack_allocations);
  const torch::Tensor raw = with_variance ? Rows(&stacked_.raw_variance_storage, count, grid,
                                                 on_device.dtype(torch::kFloat32), &stats_.stack_allocations)
                                          : torch::Tensor();
  torch::Tensor normals = stacked_.has_normals
                              ? Rows(&stacked_.normal_storage, count, {height, width, 3},
                                     on_device.dtype(torch::kInt8), &stats_.stack_allocations)
                              : torch::Tensor();
  for (int64_t k = 0; k < count; ++k) {
    const Entry& e = keyframes_[stacked_.ids[k]];
    stacked_.images[k].copy_(e.image.permute({1, 2, 0}));  // uint8 [3, H, W] -> float [H, W, 3]
    stacked_.depths[k].copy_(e.depth);
    if (with_variance) raw[k].copy_(e.variance);
    if (stacked_.has_normals) {
      if (e.normals.defined()) {
        normals[k].copy_(e.normals);
      } else {
        normals[k].zero_();
      }
    }
  }
  stacked_.images.div_(255.0);
  stacked_.normals = stacked_.has_normals ? normals.reshape({-1, 3}) : torch::Tensor();
  const torch::Tensor valid = stacked_.depths > 0;
  const float inf = std::numeric_limits<float>::infinity();
  if (with_variance) {
    const torch::Tensor usable = valid & torch::isfinite(raw) & (raw > 0);
    const torch::Tensor values = raw.masked_select(usable);
    const double median = values.numel() > 0 ? values.median().item<double>() : 1.0;
    torch::Tensor relative = (raw / std::max(median, 1e-30)).clamp_min(options_.min_relative_variance);
    stacked_.variances = torch::where(usable, relative, torch::full_like(raw, inf));
  } else {
    stacked_.variances =
        torch::where(valid, torch::ones_like(stacked_.depths), torch::full_like(stacked_.depths, inf));
  }
  stacked_.certainty = stacked_.variances.reciprocal().reshape({-1});
  stacked_dirty_ = false;
  RestackPoses();
}

absl::StatusOr<MapIterationSummary> NeuralMap::Optimize(int iterations) {
  if (keyframes_.empty()) return absl::FailedPreconditionError("NeuralMap::Optimize: no keyframes");
  if (field_ == nullptr) return absl::FailedPreconditionError("NeuralMap::Optimize: no valid depth yet");
  try {
    return OptimizeImpl(iterations);
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("NeuralMap::Optimize: ", e.what_without_backtrace()));
  }
}

absl::StatusOr<MapIterationSummary> NeuralMap::OptimizeImpl(int iterations) {
  Timer timer;
  if (stacked_dirty_) Restack();
  if (poses_dirty_) RestackPoses();
  const int64_t k_count = stacked_.images.size(0);
  const int64_t height = calibration_.height, width = calibration_.width;
  const int64_t h = stacked_.depths.size(1), w = stacked_.depths.size(2);
  const int64_t rays = options_.rays_per_iteration;
  const double certainty_total = stacked_.certainty.sum().item<double>();
  const int64_t certain =
      certainty_total > 0.0 ? static_cast<int64_t>(std::llround(options_.certainty_fraction * rays)) : 0;
  const torch::Tensor cdf = certain > 0 ? (stacked_.certainty.cumsum(0) / certainty_total) : torch::Tensor();
  const PinholeIntrinsics& k = calibration_.intrinsics;
  DepthSampleOptions sampling = options_.sampling;
  sampling.far_m = std::max(sampling.far_m, far_m_);
  const int64_t samples = sampling.SamplesPerRay();

  // Random numbers of all iterations on the CPU generator (same rays on CPU and CUDA), in the order the
  // iterations use them, then to the device in one copy: a host-to-device copy waits for the device, so one
  // per call instead of four per iteration.
  std::vector<torch::Tensor> draws;
  for (int it = 0; it < iterations; ++it) {
    draws.push_back(torch::rand({rays, 4}, generator_, torch::kFloat32));
    const torch::Tensor jitter = DrawDepthSampleJitter(sampling, rays, torch::kFloat32, generator_);
    if (jitter.defined()) draws.push_back(jitter);
  }
  // [rays, iterations * columns]: iteration it's columns are 4 for the ray choice, then the jitter.
  const torch::Tensor random_all = iterations > 0 ? torch::cat(draws, 1).to(device_) : torch::Tensor();
  const int64_t columns = iterations > 0 ? random_all.size(1) / iterations : 0;

  // The rays of kBatchIterations iterations at once: they depend on the random numbers and the keyframes
  // only, not on the field, so the ray choice, the targets and the sample points (some sixty small ops) run
  // once per batch instead of once per iteration. Rows are iteration-major ([count * rays]), the numbers the
  // same as one iteration at a time. Batches are bounded so that a long call (the final iterations) does
  // not hold every iteration's sample points at once (about 1 MB per iteration).
  constexpr int kBatchIterations = 10;
  const int64_t uniform = rays - certain;
  const bool with_normals = stacked_.has_normals && options_.losses.normal_weight > 0.0;
  torch::Tensor all_z, all_points, all_colour, all_depth, all_variance, all_prior_normal;
  auto pick_rays = [&](int first_iteration, int count) -> absl::Status {
    // [count, rays, columns]: per iteration 4 columns for the ray choice, then the jitter.
    const torch::Tensor per_iteration = random_all.narrow(1, first_iteration * columns, count * columns)
                                            .reshape({rays, count, columns})
                                            .permute({1, 0, 2});
    const torch::Tensor random = per_iteration.narrow(2, 0, 4);
    const torch::Tensor jitter =
        columns > 4 ? per_iteration.narrow(2, 4, columns - 4).reshape({count * rays, columns - 4})
                    : torch::Tensor();
    // Uniform half: keyframe, then pixel centre.
    const torch::Tensor drawn_uniform = random.narrow(1, 0, uniform);  // [count, uniform, 4]
    torch::Tensor kf = (drawn_uniform.select(2, 0) * k_count).floor().clamp_max(k_count - 1);
    torch::Tensor px = (drawn_uniform.select(2, 1) * width).floor().clamp_max(width - 1);
    torch::Tensor py = (drawn_uniform.select(2, 2) * height).floor().clamp_max(height - 1);
    if (certain > 0) {
      // Certainty half: a depth cell by inverse-CDF sampling of 1 / variance, then a pixel inside it.
      const torch::Tensor r = random.narrow(1, uniform, certain);  // [count, certain, 4]
      const torch::Tensor cell =
          torch::searchsorted(cdf, r.select(2, 0).contiguous()).clamp_max(k_count * h * w - 1);
      const torch::Tensor ck = cell.div(h * w, "floor");
      const torch::Tensor rest = cell - ck * h * w;
      const torch::Tensor cy = rest.div(w, "floor").to(torch::kFloat32),
                          cx = (rest - rest.div(w, "floor") * w).to(torch::kFloat32);
      const torch::Tensor x =
          ((cx + r.select(2, 1)) * (static_cast<double>(width) / w)).floor().clamp(0, width - 1);
      const torch::Tensor y =
          ((cy + r.select(2, 2)) * (static_cast<double>(height) / h)).floor().clamp(0, height - 1);
      kf = torch::cat({kf, ck.to(torch::kFloat32)}, 1);
      px = torch::cat({px, x}, 1);
      py = torch::cat({py, y}, 1);
    }
    kf = kf.reshape({-1});
    px = px.reshape({-1});
    py = py.reshape({-1});
    const torch::Tensor kl = kf.to(torch::kInt64), xl = px.to(torch::kInt64), yl = py.to(torch::kInt64);
    const torch::Tensor pixel_index = (kl * height + yl) * width + xl;
    all_colour = stacked_.images.reshape({-1, 3}).index_select(0, pixel_index);
    // Depth grid coordinates of the pixel centre (pixel centres at integers on both grids).
    const torch::Tensor gx = (px + 0.5) * (static_cast<double>(w) / width) - 0.5;
    const torch::Tensor gy = (py + 0.5) * (static_cast<double>(h) / height) - 0.5;
    all_depth = BilinearOverValid(stacked_.depths, kl, gx, gy);
    const torch::Tensor nearest = (kl * h + gy.round().clamp(0, h - 1).to(torch::kInt64)) * w +
                                  gx.round().clamp(0, w - 1).to(torch::kInt64);
    const torch::Tensor variance = stacked_.variances.reshape({-1}).index_select(0, nearest);
    all_variance = torch::where(torch::isfinite(variance), variance, torch::ones_like(variance));

    // Rays in the world: direction with camera-z 1, so z along the ray is the depth-map quantity.
    const torch::Tensor camera_dir =
        torch::stack({(px - k.cx) / k.fx, (py - k.cy) / k.fy, torch::ones_like(px)}, 1);  // [n, 3]
    const torch::Tensor rotation = stacked_.rotations.index_select(0, kl);                // [n, 3, 3]
    const torch::Tensor direction = (rotation * camera_dir.unsqueeze(1)).sum(-1);         // [n, 3]
    const torch::Tensor origin = stacked_.translations.index_select(0, kl);
    ASSIGN_OR_RETURN(all_z, SampleDepthsAlongRaysWithJitter(sampling, all_depth, jitter));
    all_points = origin.unsqueeze(1) + direction.unsqueeze(1) * all_z.unsqueeze(-1);  // [n, S, 3]
    if (with_normals) {
      // The camera-frame prior turned into the world with the keyframe's current rotation.
      const torch::Tensor camera_normal =
          stacked_.normals.index_select(0, pixel_index).to(torch::kFloat32) / 127.0f;  // [n, 3]
      all_prior_normal = (rotation * camera_normal.unsqueeze(1)).sum(-1);
    }
    return absl::OkStatus();
  };

  MapIterationSummary summary;
  std::vector<torch::Tensor> totals;
  torch::Tensor last_terms;
  for (int it = 0; it < iterations; ++it) {
    if (it % kBatchIterations == 0)
      RETURN_IF_ERROR(pick_rays(it, std::min(kBatchIterations, iterations - it)));
    const int64_t first = (it % kBatchIterations) * rays;
    const torch::Tensor z = all_z.narrow(0, first, rays);
    const torch::Tensor points = all_points.narrow(0, first, rays).reshape({-1, 3});
    const torch::Tensor colour = all_colour.narrow(0, first, rays);
    const torch::Tensor depth = all_depth.narrow(0, first, rays);
    const torch::Tensor variance = all_variance.narrow(0, first, rays);
    // Eq. (13) needs the SDF gradient (rendered normals) only when some keyframe has a normal prior.
    const torch::Tensor prior_normal =
        with_normals ? all_prior_normal.narrow(0, first, rays) : torch::Tensor();
    ASSIGN_OR_RETURN(FieldSamples field, field_->Query(points, /*need_gradient=*/with_normals));
    if (field.fused) ++stats_.fused_field_iterations;
    const torch::Tensor sdf = field.sdf.view({rays, samples});
    FusedRenderingLossInputs in;
    in.z = z;
    in.sdf = sdf;
    in.rgb = field.rgb.view({rays, samples, 3});
    if (with_normals) in.gradient = field.gradient.reshape({rays, samples, 3});
    in.target_colour = colour;
    in.target_depth = depth;
    in.depth_variance = variance;
    in.prior_normal = prior_normal;
    bool fused_losses = false;
    ASSIGN_OR_RETURN(MappingLosses losses,
                     RenderAndComputeLosses(options_.rendering, options_.losses, in, &fused_losses));
    if (fused_losses) ++stats_.fused_loss_iterations;
    optimizer_->ZeroGrad();
    losses.total.backward();
    // A non-finite loss must not reach the field. Reading the loss here would wait for the device every
    // iteration, so the step's gradients are dropped on the device instead (the step then only decays
    // Adam's moments) and the losses are read once after the loop.
    optimizer_->DropGradientsIf(torch::isfinite(losses.total.detach()).logical_not());
    optimizer_->Step();
    ++stats_.iterations;
    totals.push_back(losses.total.detach());
    if (it + 1 == iterations) {
      last_terms = torch::stack({losses.colour.detach(), losses.depth.detach(), losses.normal.detach(),
                                 losses.sdf.detach(), losses.free_space.detach()});
    }
  }
  if (iterations > 0) {
    // One download for all iterations' losses.
    const torch::Tensor host_totals = torch::stack(totals).to(torch::kCPU, torch::kFloat64).contiguous();
    const torch::Tensor host_terms = last_terms.to(torch::kCPU, torch::kFloat64).contiguous();
    const double* total = host_totals.data_ptr<double>();
    for (int it = 0; it < iterations; ++it) {
      if (!std::isfinite(total[it])) {
        return absl::InternalError(absl::StrCat("NeuralMap::Optimize: non-finite loss at iteration ", it,
                                                " (its step's gradients were dropped)"));
      }
    }
    const double* terms = host_terms.data_ptr<double>();
    summary.iterations = iterations;
    summary.total = total[iterations - 1];
    summary.colour = terms[0];
    summary.depth = terms[1];
    summary.normal = terms[2];
    summary.sdf = terms[3];
    summary.free_space = terms[4];
  }
  summary.milliseconds = timer.ElapsedMilliseconds();
  stats_.optimize_ms += summary.milliseconds;
  return summary;
}

absl::StatusOr<MapIterationSummary> NeuralMap::RunPendingIterations(int max_iterations) {
  int count = pending_iterations_;
  if (max_iterations >= 0) count = std::min(count, max_iterations);
  if (count <= 0 || keyframes_.empty() || field_ == nullptr) return MapIterationSummary{};
  ASSIGN_OR_RETURN(MapIterationSummary summary, Optimize(count));
  pending_iterations_ -= count;
  return summary;
}

absl::StatusOr<MeshSnapshot> NeuralMap::Snapshot(bool copy_field) const {
  if (keyframes_.empty() || field_ == nullptr)
    return absl::FailedPreconditionError("NeuralMap: no keyframes to mesh");
  MeshSnapshot snapshot;
  if (copy_field) {
    ASSIGN_OR_RETURN(snapshot.field, field_->Clone());
  } else {
    snapshot.field = field_;
  }
  snapshot.observed = observed_;
  snapshot.calibration = calibration_;
  snapshot.meshing = options_.meshing;
  snapshot.culling = options_.culling;
  snapshot.cull_mesh = options_.cull_mesh;
  if (options_.cull_mesh) {
    try {
      for (const auto& [id, entry] : keyframes_) {
        const torch::Tensor& d = entry.depth_host;
        DepthImage image(static_cast<int>(d.size(1)), static_cast<int>(d.size(0)));
        std::copy(d.data_ptr<float>(), d.data_ptr<float>() + d.numel(), image.meters.begin());
        snapshot.keyframe_poses.push_back(entry.world_from_camera);
        snapshot.keyframe_depths.push_back(std::move(image));
      }
    } catch (const c10::Error& e) {
      return absl::InternalError(absl::StrCat("NeuralMap: keyframe depths: ", e.what_without_backtrace()));
    }
  }
  return snapshot;
}

absl::StatusOr<MeshSnapshot> NeuralMap::SnapshotForMeshing() const { return Snapshot(/*copy_field=*/true); }

absl::StatusOr<TriangleMesh> NeuralMap::ExtractMesh() const {
  ASSIGN_OR_RETURN(const MeshSnapshot snapshot, Snapshot(/*copy_field=*/false));
  return hislam::ExtractMesh(snapshot);
}

absl::StatusOr<TriangleMesh> ExtractMesh(const MeshSnapshot& snapshot) {
  if (snapshot.field == nullptr)
    return absl::FailedPreconditionError("ExtractMesh: the snapshot has no field");
  const NeuralField& field = *snapshot.field;
  const AxisAlignedBox box = field.hash_grid()->box();
  // The observed bounds are depth quantiles: the floor and the walls lie on their faces. Marching cubes needs
  // grid vertices on both sides of a surface, so the grid reaches two voxels beyond them (inside the field's
  // box). (Meshing the bare bounds cut the floor open wherever its SDF at the bottom grid layer came out
  // slightly positive.) Not more: beyond the quantiles lie the outliers of noisy tracker depths.
  const Eigen::Vector3d margin = Eigen::Vector3d::Constant(2.0 * snapshot.meshing.voxel_size);
  Eigen::AlignedBox3d bounds((snapshot.observed.min() - margin).cwiseMax(box.min),
                             (snapshot.observed.max() + margin).cwiseMin(box.max));
  if (bounds.isEmpty()) return absl::FailedPreconditionError("ExtractMesh: empty bounds");
  const Eigen::AlignedBox3f bounds_f(bounds.min().cast<float>(), bounds.max().cast<float>());
  auto to_tensor = [](const std::vector<Eigen::Vector3f>& points) {
    torch::Tensor t = torch::empty({static_cast<int64_t>(points.size()), 3}, torch::kFloat32);
    float* out = t.data_ptr<float>();
    for (size_t i = 0; i < points.size(); ++i) {
      out[3 * i] = points[i].x();
      out[3 * i + 1] = points[i].y();
      out[3 * i + 2] = points[i].z();
    }
    return t;
  };
  const SdfFunction sdf_fn = [&](const std::vector<Eigen::Vector3f>& points, std::vector<float>* sdf) {
    ASSIGN_OR_RETURN(torch::Tensor values, field.QuerySdf(to_tensor(points)));
    values = values.to(torch::kCPU, torch::kFloat32).contiguous();
    sdf->assign(values.data_ptr<float>(), values.data_ptr<float>() + values.numel());
    return absl::OkStatus();
  };
  const ColorFunction colour_fn = [&](const std::vector<Eigen::Vector3f>& points,
                                      std::vector<Eigen::Vector3f>* rgb) {
    ASSIGN_OR_RETURN(torch::Tensor values, field.QueryColour(to_tensor(points)));
    values = values.to(torch::kCPU, torch::kFloat32).contiguous();
    const float* v = values.data_ptr<float>();
    rgb->resize(points.size());
    for (size_t i = 0; i < points.size(); ++i)
      (*rgb)[i] = Eigen::Vector3f(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
    return absl::OkStatus();
  };
  ASSIGN_OR_RETURN(TriangleMesh mesh, ExtractMeshChunked(bounds_f, sdf_fn, snapshot.meshing, colour_fn));
  if (snapshot.cull_mesh && !mesh.faces.empty()) {
    std::vector<CullingKeyframe> culling;
    for (size_t k = 0; k < snapshot.keyframe_depths.size(); ++k)
      culling.push_back({snapshot.keyframe_poses[k], &snapshot.keyframe_depths[k]});
    ASSIGN_OR_RETURN(mesh, CullMesh(mesh, culling, snapshot.calibration, snapshot.culling));
  }
  ComputeVertexNormals(&mesh);
  return mesh;
}

absl::StatusOr<RenderedDepthError> EvaluateRenderedDepth(
    const NeuralMap& map, const std::vector<std::pair<Se3d, const DepthImage*>>& views, double scale,
    int stride) {
  RenderedDepthError error;
  double sum = 0.0;
  for (const auto& [pose, reference] : views) {
    ASSIGN_OR_RETURN(DepthImage rendered, map.RenderDepth(pose, stride));
    for (int y = 0; y < rendered.height; ++y) {
      for (int x = 0; x < rendered.width; ++x) {
        const int rx = x * stride + (stride - 1) / 2, ry = y * stride + (stride - 1) / 2;
        if (rx >= reference->width || ry >= reference->height) continue;
        const double r = rendered.at(x, y) * scale, g = reference->at(rx, ry);
        if (r > 0.0 && g > 0.0) {
          sum += std::abs(r - g);
          ++error.pixels;
        }
      }
    }
  }
  if (error.pixels > 0) error.l1_m = sum / error.pixels;
  return error;
}

absl::StatusOr<DepthImage> NeuralMap::RenderDepth(const Se3d& world_from_camera, int stride,
                                                  int64_t samples) const {
  if (field_ == nullptr) return absl::FailedPreconditionError("NeuralMap::RenderDepth: no field yet");
  if (stride < 1 || samples < 2)
    return absl::InvalidArgumentError("NeuralMap::RenderDepth: bad stride or samples");
  const int out_w = calibration_.width / stride, out_h = calibration_.height / stride;
  if (out_w < 1 || out_h < 1) return absl::InvalidArgumentError("NeuralMap::RenderDepth: stride too large");
  try {
    c10::InferenceMode guard;
    const auto floats = torch::TensorOptions().dtype(torch::kFloat32).device(device_);
    const PinholeIntrinsics& k = calibration_.intrinsics;
    const double offset = (stride - 1) / 2.0;
    const torch::Tensor xs = torch::arange(out_w, floats) * stride + offset;
    const torch::Tensor ys = torch::arange(out_h, floats) * stride + offset;
    const std::vector<torch::Tensor> grid = torch::meshgrid({ys, xs}, "ij");
    const torch::Tensor camera_dir =
        torch::stack({(grid[1] - k.cx) / k.fx, (grid[0] - k.cy) / k.fy, torch::ones_like(grid[0])}, -1)
            .reshape({-1, 3});
    const torch::Tensor rotation = RotationTensor(world_from_camera).to(device_, torch::kFloat32);
    const torch::Tensor direction = camera_dir.matmul(rotation.t());
    const torch::Tensor origin = TranslationTensor(world_from_camera).to(device_, torch::kFloat32);
    const double near = options_.sampling.near_m, far = std::max(options_.sampling.far_m, far_m_);
    const torch::Tensor z = torch::linspace(near, far, samples, floats);  // [S]
    const int64_t rays = direction.size(0);
    const int64_t chunk = std::max<int64_t>(1, options_.field.query_chunk_size / samples);
    std::vector<torch::Tensor> depths;
    for (int64_t start = 0; start < rays; start += chunk) {
      const int64_t n = std::min(chunk, rays - start);
      const torch::Tensor d = direction.narrow(0, start, n);
      const torch::Tensor points =
          (origin.view({1, 1, 3}) + d.unsqueeze(1) * z.view({1, -1, 1})).reshape({-1, 3});
      ASSIGN_OR_RETURN(torch::Tensor sdf, field_->QuerySdf(points));
      sdf = sdf.view({n, samples});
      // First front-to-back sign change s_i > 0 >= s_{i+1}, linear interpolation of its depth.
      const torch::Tensor a = sdf.narrow(1, 0, samples - 1), b = sdf.narrow(1, 1, samples - 1);
      const torch::Tensor crossing = (a > 0) & (b <= 0);
      const torch::Tensor any = crossing.any(1);
      const torch::Tensor first = crossing.to(torch::kFloat32).argmax(1);  // first true
      const torch::Tensor sa = a.gather(1, first.unsqueeze(1)).squeeze(1);
      const torch::Tensor sb = b.gather(1, first.unsqueeze(1)).squeeze(1);
      const torch::Tensor za = z.index_select(0, first), zb = z.index_select(0, first + 1);
      const torch::Tensor zc = za + (zb - za) * sa / (sa - sb).clamp_min(1e-12);
      depths.push_back(torch::where(any, zc, torch::zeros_like(zc)));
    }
    const torch::Tensor all = torch::cat(depths).to(torch::kCPU).contiguous();
    DepthImage image(out_w, out_h);
    std::copy(all.data_ptr<float>(), all.data_ptr<float>() + all.numel(), image.meters.begin());
    return image;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("NeuralMap::RenderDepth: ", e.what_without_backtrace()));
  }
}

}  // namespace hislam
