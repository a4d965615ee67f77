// PLY meshes and point clouds.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "common/io/mesh.h"

namespace hislam {

// Reads ascii, binary_little_endian and binary_big_endian PLY as written by common tools (Open3D, trimesh,
// MeshLab, Blender): vertex x y z of any numeric type, optional red green blue (uchar or float) and
// nx ny nz, faces as a list property named vertex_indices or vertex_index (polygons are fan-triangulated);
// unknown elements and properties are skipped. Errors name the file and what is wrong.
absl::StatusOr<TriangleMesh> ReadPly(const std::string& path);

// Writes binary_little_endian PLY with float positions, uchar colours and float normals when present, and
// faces as `list uchar int vertex_indices` (omitted when there are none, i.e. a point cloud).
absl::Status WritePly(const std::string& path, const TriangleMesh& mesh);

}  // namespace hislam
