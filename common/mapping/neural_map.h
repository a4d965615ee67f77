// The mapper of HI-SLAM (Sec. III-C): the neural field (neural_field.h) trained online from the keyframes.
//
// Keyframes. The map keeps its own copy of every keyframe it maps: pose, image, depth (metres of the map,
// any resolution up to the image's, 0 = invalid) and optionally the depth's relative variance. The caller
// upserts keyframes whenever the tracker changes them (every update step moves poses and depths) and calls
// SetPoses() after a global update, so each iteration uses the latest poses and depths (the paper's
// "instantly follows global updates": nothing is baked into the field's inputs).
//
// One iteration (Eq. (4)-(10)): rays_per_iteration pixels of the keyframes, a share certainty_fraction drawn
// in proportion to the depth certainty 1 / variance (the tracker's BA marginals), the rest uniform over all
// keyframe pixels; per ray 11 samples in the truncation band around the depth and 32 uniform between near and
// far (SampleDepthsAlongRays); the field's SDF and colour at the samples; bell-weight rendering; the five
// losses; one Adam step. The depth of a pixel is interpolated bilinearly on the depth grid over its valid
// neighbours (the tracker's depth lives at 1/8 resolution); its variance is the nearest cell's.
//
// Depth variance. The tracker's BA variances are relative (the BA has no residual variance). The map divides
// them by the median over all valid keyframe pixels, so a typical pixel weighs like an unweighted depth
// (variance 1 m^2 in Eq. (7)) and more certain pixels weigh up to 1 / min_relative_variance times more.
// Without variances every depth weighs 1.
//
// Online schedule (Sec. III-C): each new keyframe adds iterations_per_keyframe pending iterations and a
// global update (SetPoses) iterations_after_global_update; RunPendingIterations() runs them.
//
// Scene bounds. Fixed from the options, or grown: every keyframe's back-projected depths (robust 1st / 99th
// percentiles per axis, plus the camera centre) extend the observed bounds by bounds_margin_m. The hash grid
// keeps the normalisation of its first box (a cube of at least grown_normalization_extent_m around it), so
// when the observed bounds leave the field's box the box is
// grown by bounds_growth_m on the exceeded sides with the table and networks as they are (HashGrid::GrowBox;
// growths are counted in the stats). Queries outside the box are free space
// (NeuralFieldOptions::outside_sdf_m).
//
// Meshing: marching cubes of the SDF over the observed bounds plus two voxels (surfaces on the bounds' faces
// need grid vertices behind them) within the box, in chunks (marching_cubes.h), vertex colours
// from the colour network, faces not seen by any keyframe culled (mesh_culling.h: the keyframes' frustums and
// depths, the evaluation protocol of the paper's Sec. IV).
#pragma once

#include <ATen/core/Generator.h>
#include <torch/types.h>

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"
#include "common/geometry/se3.h"
#include "common/io/mesh.h"
#include "common/mapping/flat_adam.h"
#include "common/mapping/mapping_losses.h"
#include "common/mapping/neural_field.h"
#include "common/mapping/volume_rendering.h"
#include "common/meshing/marching_cubes.h"
#include "common/meshing/mesh_culling.h"

namespace hislam {

struct NeuralMapOptions {
  NeuralFieldOptions field;
  VolumeRenderingOptions rendering;
  // Band samples, uniform samples and the band half width (= truncation). near_m / far_m are the uniform
  // range; far_m is raised to the largest keyframe depth times far_margin when that is farther.
  DepthSampleOptions sampling;
  MappingLossOptions losses;

  // Pixels (rays) per iteration. Default 2048 (paper Sec. IV-A).
  int64_t rays_per_iteration = 2048;
  // Share of the rays drawn in proportion to 1 / depth variance (paper: half). Default 0.5.
  double certainty_fraction = 0.5;
  // Floor of the median-normalised depth variance (see the file comment). Default 0.1.
  double min_relative_variance = 0.1;
  // Online schedule (paper Sec. III-C): iterations per new keyframe (10) and after a global update (50).
  int iterations_per_keyframe = 10;
  int iterations_after_global_update = 50;
  // Adam learning rates of the hash table and of the two MLPs. Defaults 1e-2 and 1e-2 (Co-SLAM's Replica
  // settings, whose losses HI-SLAM adopts).
  double hash_grid_learning_rate = 1e-2;
  double network_learning_rate = 1e-2;
  // Depths beyond this (metres of the map) are treated as invalid. Default 10.
  double max_depth_m = 10.0;
  double far_margin = 1.2;

  // Scene bounds (see the file comment).
  bool fixed_bounds = false;
  AxisAlignedBox bounds;         // used when fixed_bounds
  double bounds_margin_m = 0.2;  // added to the observed bounds
  double bounds_growth_m = 1.0;  // extra room on a side the observed bounds exceeded (fewer growths)
  int64_t bounds_points_per_keyframe = 4096;  // depth pixels back-projected per keyframe for the bounds
  // Grown bounds: the hash grid normalises by a cube of at least this side around its first box
  // (HashGridOptions::min_extent_m), so that its coarse levels are sized for a room rather than for the first
  // view and the growth stays on their lattices. Default 8 m (rooms; larger scenes grow on hashed cells).
  double grown_normalization_extent_m = 8.0;

  // Mesh extraction (marching cubes voxel 2 cm) and culling.
  ChunkedMeshingOptions meshing;
  MeshCullingOptions culling;
  bool cull_mesh = true;

  // Seed of the ray sampler (pixels and the jitter along rays) and of the field's initial weights: on the
  // CPU the same input gives the same map, run after run.
  uint64_t seed = 0;

  absl::Status Validate() const;
};

// One keyframe as the map sees it.
struct MapKeyframe {
  int64_t id = 0;
  Se3d world_from_camera;
  // [3, H, W] uint8 RGB at the map's calibration. May be undefined for a keyframe the map holds already:
  // its stored image and normals stay. Why: a keyframe's image and prior never change while its pose and
  // depth do, and the map is re-fed every keyframe after each new one; without the image (and prior) a
  // re-fed keyframe costs its small depth grid instead of its image on the way to the device.
  torch::Tensor image;
  torch::Tensor depth;           // [h, w] float metres (0 or non-finite: invalid); h <= H, w <= W
  torch::Tensor depth_variance;  // [h, w] relative variance of the depth, optional (undefined: uniform)
  // [H, W, 3] float monocular normal prior in the camera frame (unit vectors, zero = none), optional. The
  // map rotates it into the world with the keyframe's current pose at every iteration (Eq. 13: "N is
  // transformed from the local coordinate frame to the global one using the currently estimated poses"),
  // so a global update turns the normals with the poses. Ignored when image is undefined.
  torch::Tensor normal_prior;
};

// The tracker's inverse depth [h, w] and its variance (optional) as a map depth in metres of the map:
// depth = scale / inverse_depth where inverse_depth > min_inverse_depth, else 0; variance by first-order
// propagation, var(d) = var(1/d) / inverse_depth^4 (relative, so the scale factor is dropped).
struct DepthFromInverse {
  torch::Tensor depth;
  torch::Tensor variance;  // undefined when the input variance is
};
DepthFromInverse DepthFromInverseDepth(const torch::Tensor& inverse_depth, const torch::Tensor& variance,
                                       double scale, double min_inverse_depth = 1e-3);

struct MapIterationSummary {
  int iterations = 0;
  double milliseconds = 0.0;
  // Unweighted loss terms and the total of the last iteration.
  double colour = 0.0, depth = 0.0, normal = 0.0, sdf = 0.0, free_space = 0.0, total = 0.0;
};

struct NeuralMapStats {
  int64_t iterations = 0;
  int64_t keyframes_added = 0;
  int64_t keyframes_removed = 0;
  int64_t global_updates = 0;
  int64_t bounds_growths = 0;  // the observed bounds outgrew the field's box, which was grown
  // Iterations whose field query and whose rendering with the losses ran through the fused kernels
  // (NeuralFieldOptions::cuda_kernels, VolumeRenderingOptions::cuda_kernels).
  int64_t fused_field_iterations = 0;
  int64_t fused_loss_iterations = 0;
  // Allocations of the keyframe stacks' storage (it doubles when it runs out, so a few per stack over a
  // whole sequence, not one per keyframe).
  int64_t stack_allocations = 0;
  double optimize_ms = 0.0;
};

// What extracting a mesh reads of a map, copied out of it: the field (deep-copied by
// NeuralMap::SnapshotForMeshing, so that the map may train on), the observed bounds and the keyframes' poses
// and depths on the host for culling. Taking one costs a copy of the field (milliseconds); meshing it costs
// seconds, which is why the mapper service meshes a snapshot outside its map's lock.
struct MeshSnapshot {
  std::shared_ptr<const NeuralField> field;
  Eigen::AlignedBox3d observed;
  std::vector<Se3d> keyframe_poses;  // world_from_camera, one per depth
  std::vector<DepthImage> keyframe_depths;
  CameraCalibration calibration;
  ChunkedMeshingOptions meshing;
  MeshCullingOptions culling;
  bool cull_mesh = true;
};

// The culled mesh of a snapshot, as NeuralMap::ExtractMesh. FailedPrecondition for a snapshot without a
// field or with empty bounds; errors of meshing and culling are passed on.
absl::StatusOr<TriangleMesh> ExtractMesh(const MeshSnapshot& snapshot);

class NeuralMap {
 public:
  // calibration: of the keyframe images (no distortion). InvalidArgument for bad options or calibration.
  static absl::StatusOr<std::unique_ptr<NeuralMap>> Create(const NeuralMapOptions& options,
                                                           const CameraCalibration& calibration,
                                                           torch::Device device = torch::kCPU);

  // Adds the keyframe, or replaces the one with the same id (its pose, image, depth, variance). A new id
  // owes iterations_per_keyframe iterations. InvalidArgument for a bad shape, dtype, or a depth grid that
  // differs from the other keyframes'; the map is unchanged then.
  absl::Status UpsertKeyframe(const MapKeyframe& keyframe);
  // NotFound for an unknown id.
  absl::Status RemoveKeyframe(int64_t id);
  // A global update: new poses for the given keyframes (unknown ids are NotFound, nothing changes then);
  // owes iterations_after_global_update iterations.
  absl::Status SetPoses(const std::vector<std::pair<int64_t, Se3d>>& world_from_camera);

  // `iterations` optimisation steps over the current keyframes. FailedPrecondition without keyframes;
  // Internal for a non-finite loss (reported after the iterations ran; that step's gradients were dropped,
  // so the field stays finite).
  absl::StatusOr<MapIterationSummary> Optimize(int iterations);
  // Runs the iterations the schedule owes (at most max_iterations when >= 0) and clears them.
  absl::StatusOr<MapIterationSummary> RunPendingIterations(int max_iterations = -1);
  int pending_iterations() const { return pending_iterations_; }

  // The culled mesh (see the file comment) with vertex colours and normals. FailedPrecondition without
  // keyframes; errors of meshing and culling are passed on.
  absl::StatusOr<TriangleMesh> ExtractMesh() const;
  // A snapshot for ExtractMesh(const MeshSnapshot&) with a copy of the field (NeuralField::Clone).
  // FailedPrecondition without keyframes.
  absl::StatusOr<MeshSnapshot> SnapshotForMeshing() const;

  // Depth rendered at a pose, metres of the map, on the calibration's grid subsampled by `stride` (pixel
  // centres x = stride * i + (stride - 1) / 2): the first zero crossing of the SDF along the ray, found with
  // `samples` uniform samples in [near, far] and refined linearly; 0 where the ray crosses no surface.
  absl::StatusOr<DepthImage> RenderDepth(const Se3d& world_from_camera, int stride = 4,
                                         int64_t samples = 256) const;

  // The box the field is defined on and the bounds observed so far (both empty before the first keyframe).
  AxisAlignedBox field_box() const;
  Eigen::AlignedBox3d observed_bounds() const { return observed_; }
  int64_t num_keyframes() const { return static_cast<int64_t>(keyframes_.size()); }
  bool has_keyframe(int64_t id) const { return keyframes_.count(id) > 0; }
  std::vector<int64_t> keyframe_ids() const;
  // The current world_from_camera of a keyframe; NotFound for an unknown id.
  absl::StatusOr<Se3d> KeyframePose(int64_t id) const;
  const NeuralMapStats& stats() const { return stats_; }
  const NeuralMapOptions& options() const { return options_; }
  const std::shared_ptr<NeuralField>& field() const { return field_; }
  torch::Device device() const { return device_; }

 private:
  struct Entry {
    Se3d world_from_camera;
    torch::Tensor image;         // [3, H, W] uint8 on the device
    torch::Tensor depth;         // [h, w] float on the device, 0 = invalid
    torch::Tensor depth_host;    // the same on the CPU: bounds and mesh culling read it without a download
    torch::Tensor variance;      // [h, w] float on the device, raw (undefined: none)
    torch::Tensor normals;       // [H, W, 3] int8 (n * 127) camera frame on the device (undefined: none)
    Eigen::AlignedBox3d bounds;  // of the back-projected depths (robust)
  };
  // Stacked per-keyframe tensors for sampling, rebuilt when keyframes change.
  struct Stacked {
    std::vector<int64_t> ids;
    torch::Tensor images;        // [K, H, W, 3] float in [0, 1]
    torch::Tensor depths;        // [K, h, w]
    torch::Tensor variances;     // [K, h, w] median-normalised, floored; +inf where the depth is invalid
    torch::Tensor certainty;     // [K * h * w] 1 / variance (0 where invalid)
    torch::Tensor rotations;     // [K, 3, 3] world_from_camera
    torch::Tensor translations;  // [K, 3]
    torch::Tensor normals;       // [K * H * W, 3] int8 camera-frame normal priors (zero rows: none)
    bool has_normals = false;    // any keyframe has a normal prior
    // What images, normals, depths and the raw variances are the first K rows of: storage of twice the
    // keyframes whenever it runs out, rewritten in place by each restack (see Restack for why).
    torch::Tensor image_storage, normal_storage, depth_storage, raw_variance_storage;
  };

  NeuralMap(const NeuralMapOptions& options, const CameraCalibration& calibration, torch::Device device);
  absl::Status CheckKeyframe(const MapKeyframe& keyframe) const;
  Eigen::AlignedBox3d KeyframeBounds(const Se3d& world_from_camera, const torch::Tensor& depth) const;
  // Creates or regrows the field so that it covers the observed bounds.
  absl::Status EnsureFieldCoversBounds();
  absl::Status CreateField(const AxisAlignedBox& box);
  void Restack();
  void RestackPoses();
  absl::StatusOr<MapIterationSummary> OptimizeImpl(int iterations);
  // copy_field: clone the field (a snapshot to mesh later) or share it (to mesh now).
  absl::StatusOr<MeshSnapshot> Snapshot(bool copy_field) const;

  NeuralMapOptions options_;
  CameraCalibration calibration_;
  torch::Device device_;
  std::map<int64_t, Entry> keyframes_;
  Eigen::AlignedBox3d observed_;  // union of keyframe bounds (empty at first)
  double far_m_ = 0.0;            // uniform sampling far plane in use
  std::shared_ptr<NeuralField> field_;
  std::unique_ptr<FlatAdam> optimizer_;
  Stacked stacked_;
  bool stacked_dirty_ = true;
  bool poses_dirty_ = true;
  int pending_iterations_ = 0;
  NeuralMapStats stats_;
  // CPU generator of the ray sampler, seeded from the options: the random numbers are drawn on the CPU and
  // moved to the device, so CPU and CUDA maps sample the same rays.
  at::Generator generator_;
};

// Mean |scale * rendered - reference| (metres) over the pixels where both are valid, rendering at each pose
// with NeuralMap::RenderDepth(pose, stride) and reading the reference depth (any image at the map's
// calibration) at the rendered pixel centres. scale brings map units into the reference's (1 when metric).
struct RenderedDepthError {
  double l1_m = 0.0;
  int64_t pixels = 0;
};
absl::StatusOr<RenderedDepthError> EvaluateRenderedDepth(
    const NeuralMap& map, const std::vector<std::pair<Se3d, const DepthImage*>>& views, double scale = 1.0,
    int stride = 4);

}  // namespace hislam
