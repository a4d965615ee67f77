// Uniform random points on a triangle mesh surface (area-weighted triangle choice, then a uniform point in
// the triangle), the sampling step of the iMAP / NICE-SLAM reconstruction metrics.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/io/mesh.h"

namespace hislam {

struct SurfaceSamplingOptions {
  int64_t num_samples = 200000;  // points to draw; must be >= 1
  // Random stream: the same (seed, stream) gives the same points whatever the thread count. Use different
  // streams for meshes that are sampled with one seed (the estimate and the ground truth).
  uint64_t seed = 0;
  uint64_t stream = 0;
  // Applied to the vertices (in double) before sampling; its upper-left 3x3 block may scale (areas follow).
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();

  absl::Status Validate() const;
};

// Uniform sample i uses three counter-based random numbers u0, u1, u2 in [0, 1): u0 picks the triangle by
// cumulative area, and the point is (1 - sqrt(u1)) A + sqrt(u1) (1 - u2) B + sqrt(u1) u2 C.
// Errors (prefixed with `name`): no faces, a face index out of range, a non-finite vertex, zero total area.
absl::StatusOr<std::vector<Eigen::Vector3d>> SampleSurface(const TriangleMesh& mesh,
                                                           const SurfaceSamplingOptions& options,
                                                           const std::string& name = "mesh");

// Total surface area after `transform` (same validation as SampleSurface, zero area allowed).
absl::StatusOr<double> SurfaceArea(const TriangleMesh& mesh,
                                   const Eigen::Matrix4d& transform = Eigen::Matrix4d::Identity(),
                                   const std::string& name = "mesh");

}  // namespace hislam
