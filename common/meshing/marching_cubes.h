// Marching cubes: the zero level set of a sampled signed distance field as an indexed triangle mesh.
//
// HI-SLAM's map (Sec. III-C) is a neural SDF; the meshes it evaluates (Sec. IV-B) are its zero level set.
// The paper does not name the extraction; this is marching cubes on a regular grid of field queries (2 cm by
// default here; GO-SLAM meshes at resolution 512), cutting the surface out of every cell whose corners
// change sign.
//
// Conventions used everywhere in this file:
//   - Negative SDF is inside (behind the surface), >= iso_level is outside; triangle normals (counter-
//     clockwise winding, right-hand rule) point towards positive SDF.
//   - NaN (or any non-finite value) marks an unobserved sample; a cell with such a corner produces no
//     triangles, so the mesh simply ends there.
//   - Vertices lie on grid edges (linear interpolation of the two end values) and are shared between the
//     cells around an edge: the output has no duplicated vertices. Vertices are ordered by their grid edge
//     (z, then y, then x of its lower end sample, then the axis) and faces by cell (z, y, x), so the output
//     is independent of the number of threads.
//   - Each cell's surface is built from closed loops of crossings on its boundary, triangulated without
//     chords on the cell faces (a chord there could coincide with the neighbour's). The few loops where that
//     is impossible (some of 8, 9 or 12 crossings, only with ambiguous faces) get a fan around an extra
//     vertex at the mean of their crossings; these cell vertices come after all edge vertices, by cell.
//   - Faces with four sign changes are resolved by the sign of the bilinear interpolant at the face's saddle
//     point (the "asymptotic decider"). Both cells sharing a face evaluate it from the same four values, so
//     the mesh is watertight: every edge of a surface that stays inside the observed grid is shared by
//     exactly two consistently oriented triangles.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/io/mesh.h"

namespace hislam {

// A dense grid of SDF samples.
struct SdfGrid {
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();    // samples per axis (nx, ny, nz); cells are dims - 1
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();  // world position of sample (0, 0, 0), m
  float voxel_size = 0.0f;                           // sample spacing, m; > 0
  std::vector<float> values;                         // x fastest: values[Index(x, y, z)]; NaN = unobserved

  int64_t Index(int x, int y, int z) const {
    return static_cast<int64_t>(x) +
           static_cast<int64_t>(dims.x()) * (y + static_cast<int64_t>(dims.y()) * z);
  }
  int64_t NumSamples() const {
    return static_cast<int64_t>(dims.x()) * dims.y() * static_cast<int64_t>(dims.z());
  }
  // origin + voxel_size * (x, y, z): the one formula used for sample positions (also by the chunked
  // extraction), so that chunked and dense results agree bit for bit.
  Eigen::Vector3f Position(int x, int y, int z) const;

  // OK when dims are >= 0, values has one entry per sample, origin is finite and voxel_size > 0.
  absl::Status Validate() const;
};

struct MarchingCubesOptions {
  float iso_level = 0.0f;  // level set to extract, in SDF units (m); finite

  absl::Status Validate() const;
};

// The level set of a dense grid. Colours and normals of the result are empty. Errors: invalid grid or
// options, more than 2^31 - 1 vertices.
absl::StatusOr<TriangleMesh> ExtractMesh(const SdfGrid& grid, const MarchingCubesOptions& options = {});

// SDF (or colour) of a batch of world points. The function must be deterministic per point (the same point
// gives the same value whatever else is in the batch); it is called from one thread at a time.
//   sdf: resize *sdf to points.size(); NaN where the field is unknown.
//   rgb: resize *rgb to points.size(); colours in [0, 1] (clamped).
using SdfFunction =
    std::function<absl::Status(const std::vector<Eigen::Vector3f>& points, std::vector<float>* sdf)>;
using ColorFunction = std::function<absl::Status(const std::vector<Eigen::Vector3f>& points,
                                                 std::vector<Eigen::Vector3f>* rgb)>;

struct ChunkedMeshingOptions {
  float voxel_size = 0.02f;                // grid spacing, m; > 0
  int chunk_voxels = 64;                   // cells per chunk side; >= 1
  float iso_level = 0.0f;                  // level set, SDF units; finite
  int64_t max_points_per_query = 1 << 20;  // largest batch handed to the SDF / colour function; >= 1

  absl::Status Validate() const;
};

// The grid ExtractMeshChunked samples: origin = bounds.min(), ceil(extent / voxel_size) + 1 samples per axis
// (so the grid covers the box). Errors: empty or non-finite bounds, invalid voxel size, more than 2^21
// samples along an axis or 2^40 in all.
absl::StatusOr<SdfGrid> MakeGridForBounds(const Eigen::AlignedBox3f& bounds, float voxel_size);

// Evaluates `sdf` at every sample of MakeGridForBounds(bounds, voxel_size) in batches of at most
// max_points_per_query points: the dense reference of ExtractMeshChunked, for small volumes.
absl::StatusOr<SdfGrid> SampleSdfGrid(const Eigen::AlignedBox3f& bounds, float voxel_size,
                                      const SdfFunction& sdf, int64_t max_points_per_query = 1 << 20);

// Marching cubes over the same grid as SampleSdfGrid without holding it in memory: the grid is cut into
// cubes of chunk_voxels cells; neighbouring chunks share one layer of samples, evaluated once (the copy of
// the shared layer is handed on), and vertices on shared edges are merged, so the result is seamless and
// equal to ExtractMesh(SampleSdfGrid(...)) (same vertices, same order, same faces). With `color`, vertex
// colours are queried at the final vertex positions. Errors from the callbacks are returned as they are;
// a callback that returns the wrong number of values is an InvalidArgument error.
absl::StatusOr<TriangleMesh> ExtractMeshChunked(const Eigen::AlignedBox3f& bounds, const SdfFunction& sdf,
                                                const ChunkedMeshingOptions& options = {},
                                                const ColorFunction& color = nullptr);

// Area-weighted vertex normals from the faces (unit length; zero for vertices of degenerate faces only).
void ComputeVertexNormals(TriangleMesh* mesh);

}  // namespace hislam
