// PLY meshes and point clouds.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/io/mesh.h"

namespace hislam {

// Reads ascii, binary_little_endian and binary_big_endian PLY as written by common tools (Open3D, trimesh,
// MeshLab, Blender): vertex x y z of any numeric type, optional red green blue (uchar or float) and
// nx ny nz, faces as a list property named vertex_indices or vertex_index (polygons are fan-triangulated);
// unknown elements and properties are skipped. Also accepted: colours named r g b or diffuse_red ..., stored
// as any integer type (ushort is scaled by 1/257) or float in [0, 1]; normals named normal_x normal_y
// normal_z. Errors (naming the file, and the header line or element record) for: a malformed header, data
// that ends early, face indices outside [0, vertex count), non-integer index lists, no vertex element or no x
// y z, and a face element placed before the vertex element.
absl::StatusOr<TriangleMesh> ReadPly(const std::string& path);
// The same on bytes in memory; `name` is used in error messages.
absl::StatusOr<TriangleMesh> DecodePly(const uint8_t* data, size_t size,
                                       const std::string& name = "<memory>");

// Writes binary_little_endian PLY with float positions, uchar colours and float normals when present, and
// faces as `list uchar int vertex_indices` (omitted when there are none, i.e. a point cloud).
absl::Status WritePly(const std::string& path, const TriangleMesh& mesh);
// The bytes WritePly writes. Mismatched colour / normal counts and out-of-range face indices are errors.
absl::StatusOr<std::vector<uint8_t>> EncodePly(const TriangleMesh& mesh);

}  // namespace hislam
