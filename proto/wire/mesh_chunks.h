// Splitting a triangle mesh into MeshChunk messages that each fit a message-size limit (gRPC's default
// receive limit is 4 MiB), and putting it back together with full validation.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/io/mesh.h"
#include "hislam/v1/map.pb.h"

namespace hislam::wire {

// gRPC's default maximum receive message size.
inline constexpr size_t kDefaultMaxMessageBytes = 4 * 1024 * 1024;
// Smallest accepted chunk budget: room for the chunk's own fields plus a useful amount of data.
inline constexpr size_t kMinChunkBytes = 1024;

// Splits `mesh` into chunks whose serialized size (MeshChunk::ByteSizeLong) is at most max_bytes_per_chunk.
// Vertices go first, then faces, in consecutive ranges (see map.proto); an empty mesh gives one chunk.
// Errors: max_bytes_per_chunk < kMinChunkBytes, colours or normals that are neither empty nor one per vertex,
// more than 2^31 - 1 vertices, or a face index outside [0, vertex count).
absl::StatusOr<std::vector<v1::MeshChunk>> SplitMesh(const TriangleMesh& mesh, size_t max_bytes_per_chunk,
                                                     int64_t mesh_version = 0);

// Rebuilds a mesh from chunks arriving in order (as on a gRPC stream), checking each chunk as it comes so
// that the full set never has to be held as messages.
class MeshAssembler {
 public:
  // Chunks must come with chunk_index 0, 1, 2, ... and agree on the mesh-wide fields; the vertex and face
  // ranges must continue where the previous chunk stopped; positions and normals must be finite; face indices
  // must be below vertex_count. The first error is sticky: later calls return it again.
  absl::Status Add(const v1::MeshChunk& chunk);

  bool Complete() const;
  int64_t mesh_version() const { return mesh_version_; }

  // The mesh, once all chunk_count chunks have arrived; an error naming what is missing otherwise.
  // Leaves the assembler empty.
  absl::StatusOr<TriangleMesh> Finish();

 private:
  absl::Status AddUnchecked(const v1::MeshChunk& chunk);

  absl::Status error_;
  bool started_ = false;
  uint32_t next_index_ = 0;
  uint32_t chunk_count_ = 0;
  uint64_t vertex_count_ = 0;
  uint64_t face_count_ = 0;
  bool has_colors_ = false;
  bool has_normals_ = false;
  int64_t mesh_version_ = 0;
  TriangleMesh mesh_;
};

// Assembles a complete set of chunks given in any order: sorts by chunk_index and reports duplicate or
// missing chunks by index, then checks as MeshAssembler does.
absl::StatusOr<TriangleMesh> AssembleMesh(const std::vector<v1::MeshChunk>& chunks);

}  // namespace hislam::wire
