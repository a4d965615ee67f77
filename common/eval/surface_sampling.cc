#include "common/eval/surface_sampling.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/parallel.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

// SplitMix64 output function applied to a counter: a random-access stream, so samples can be drawn in
// parallel in any order and still be reproducible.
uint64_t SplitMix64(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

constexpr uint64_t kGolden = 0x9e3779b97f4a7c15ull;

double UniformAt(uint64_t key, uint64_t counter) {
  return static_cast<double>(SplitMix64(key + (counter + 1) * kGolden) >> 11) * 0x1.0p-53;
}

struct TransformedTriangles {
  std::vector<Eigen::Vector3d> vertices;  // transformed
  std::vector<double> cumulative_area;    // per face, inclusive prefix sums
};

absl::StatusOr<TransformedTriangles> Prepare(const TriangleMesh& mesh, const Eigen::Matrix4d& transform,
                                             const std::string& name, bool require_faces) {
  if (mesh.faces.empty() && require_faces) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": mesh has no faces"));
  }
  if (!transform.allFinite())
    return absl::InvalidArgumentError(absl::StrCat(name, ": transform is not finite"));
  TransformedTriangles prepared;
  prepared.vertices.resize(mesh.vertices.size());
  const Eigen::Matrix3d linear = transform.topLeftCorner<3, 3>();
  const Eigen::Vector3d offset = transform.topRightCorner<3, 1>();
  for (size_t v = 0; v < mesh.vertices.size(); ++v) {
    prepared.vertices[v] = linear * mesh.vertices[v].cast<double>() + offset;
  }
  const int64_t num_vertices = static_cast<int64_t>(mesh.vertices.size());
  prepared.cumulative_area.resize(mesh.faces.size());
  double total = 0.0;
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const Eigen::Vector3i& face = mesh.faces[f];
    for (int c = 0; c < 3; ++c) {
      if (face[c] < 0 || face[c] >= num_vertices) {
        return absl::InvalidArgumentError(
            absl::StrFormat("%s: face %d refers to vertex %d of %d", name, f, face[c], num_vertices));
      }
      if (!prepared.vertices[face[c]].allFinite()) {
        return absl::InvalidArgumentError(
            absl::StrFormat("%s: vertex %d (used by face %d) is not finite", name, face[c], f));
      }
    }
    const Eigen::Vector3d& a = prepared.vertices[face[0]];
    const Eigen::Vector3d& b = prepared.vertices[face[1]];
    const Eigen::Vector3d& c = prepared.vertices[face[2]];
    total += 0.5 * (b - a).cross(c - a).norm();
    prepared.cumulative_area[f] = total;
  }
  return prepared;
}

}  // namespace

absl::Status SurfaceSamplingOptions::Validate() const {
  if (num_samples < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("SurfaceSamplingOptions.num_samples must be >= 1, got %d", num_samples));
  }
  if (!transform.allFinite())
    return absl::InvalidArgumentError("SurfaceSamplingOptions.transform is not finite");
  return absl::OkStatus();
}

absl::StatusOr<double> SurfaceArea(const TriangleMesh& mesh, const Eigen::Matrix4d& transform,
                                   const std::string& name) {
  ASSIGN_OR_RETURN(const TransformedTriangles prepared,
                   Prepare(mesh, transform, name, /*require_faces=*/false));
  return prepared.cumulative_area.empty() ? 0.0 : prepared.cumulative_area.back();
}

absl::StatusOr<std::vector<Eigen::Vector3d>> SampleSurface(const TriangleMesh& mesh,
                                                           const SurfaceSamplingOptions& options,
                                                           const std::string& name) {
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(const TransformedTriangles prepared,
                   Prepare(mesh, options.transform, name, /*require_faces=*/true));
  const std::vector<double>& cumulative = prepared.cumulative_area;
  const double total = cumulative.back();
  if (!(total > 0.0) || !std::isfinite(total)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: surface area is %g (nothing to sample)", name, total));
  }
  // The last face with positive area: where rounding puts u0 * total at or past the end.
  const size_t last_face = std::lower_bound(cumulative.begin(), cumulative.end(), total) - cumulative.begin();

  const uint64_t key = SplitMix64(options.seed + kGolden) ^ SplitMix64(~options.stream * kGolden);
  std::vector<Eigen::Vector3d> samples(static_cast<size_t>(options.num_samples));
  ParallelFor(
      options.num_samples,
      [&](int64_t begin, int64_t end) {
        for (int64_t i = begin; i < end; ++i) {
          const uint64_t counter = 3 * static_cast<uint64_t>(i);
          const double u0 = UniformAt(key, counter);
          const double u1 = UniformAt(key, counter + 1);
          const double u2 = UniformAt(key, counter + 2);
          // First face whose cumulative area exceeds u0 * total: zero-area faces are never chosen.
          size_t f = std::upper_bound(cumulative.begin(), cumulative.end(), u0 * total) - cumulative.begin();
          if (f > last_face) f = last_face;
          const Eigen::Vector3i& face = mesh.faces[f];
          const double r1 = std::sqrt(u1);
          samples[i] = (1.0 - r1) * prepared.vertices[face[0]] +
                       r1 * (1.0 - u2) * prepared.vertices[face[1]] + r1 * u2 * prepared.vertices[face[2]];
        }
      },
      /*min_chunk=*/4096);
  return samples;
}

}  // namespace hislam
