#include "proto/wire/mesh_chunks.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "absl/strings/str_cat.h"
#include "common/core/check.h"
#include "proto/wire/packed_array.h"

namespace hislam::wire {
namespace {

// The arrays are copied as raw memory, so their element types must be packed.
static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float), "Vector3f must be 3 packed floats");
static_assert(sizeof(Eigen::Vector3i) == 3 * sizeof(int32_t), "Vector3i must be 3 packed int32");
static_assert(sizeof(Color3u8) == 3, "Color3u8 must be 3 packed bytes");

// Upper bound on a chunk's serialized size apart from the array payloads: 9 scalar fields of at most
// 1 tag byte + 10 varint bytes, and 4 bytes fields of 1 tag byte + at most 10 length bytes, is 143.
constexpr size_t kChunkOverheadBytes = 160;
constexpr size_t kFaceBytes = 3 * sizeof(uint32_t);
constexpr uint64_t kMaxVertices = static_cast<uint64_t>(std::numeric_limits<int32_t>::max());
// Reserve no more than this many elements on the word of a header (a malformed one could claim billions).
constexpr uint64_t kMaxReserve = uint64_t{1} << 22;

size_t VertexBytes(bool has_colors, bool has_normals) {
  return 3 * sizeof(float) + (has_colors ? 3 : 0) + (has_normals ? 3 * sizeof(float) : 0);
}

bool AllFinite(const float* values, size_t count) {
  for (size_t i = 0; i < count; ++i) {
    if (!std::isfinite(values[i])) return false;
  }
  return true;
}

}  // namespace

absl::StatusOr<std::vector<v1::MeshChunk>> SplitMesh(const TriangleMesh& mesh, size_t max_bytes_per_chunk,
                                                     int64_t mesh_version) {
  if (max_bytes_per_chunk < kMinChunkBytes) {
    return absl::InvalidArgumentError(absl::StrCat("SplitMesh: max_bytes_per_chunk ", max_bytes_per_chunk,
                                                   " is below the minimum ", kMinChunkBytes));
  }
  const size_t vertex_count = mesh.vertices.size();
  const size_t face_count = mesh.faces.size();
  if (vertex_count > kMaxVertices) {
    return absl::InvalidArgumentError(
        absl::StrCat("SplitMesh: ", vertex_count, " vertices exceed the 32-bit index limit ", kMaxVertices));
  }
  if (!mesh.colors.empty() && mesh.colors.size() != vertex_count) {
    return absl::InvalidArgumentError(absl::StrCat("SplitMesh: ", mesh.colors.size(), " colours for ",
                                                   vertex_count, " vertices (must be 0 or one per vertex)"));
  }
  if (!mesh.normals.empty() && mesh.normals.size() != vertex_count) {
    return absl::InvalidArgumentError(absl::StrCat("SplitMesh: ", mesh.normals.size(), " normals for ",
                                                   vertex_count, " vertices (must be 0 or one per vertex)"));
  }
  for (size_t i = 0; i < vertex_count; ++i) {
    if (!mesh.vertices[i].allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("SplitMesh: vertex ", i, " is not finite"));
    }
  }
  for (size_t i = 0; i < face_count; ++i) {
    const Eigen::Vector3i& face = mesh.faces[i];
    for (int k = 0; k < 3; ++k) {
      if (face[k] < 0 || static_cast<size_t>(face[k]) >= vertex_count) {
        return absl::InvalidArgumentError(absl::StrCat("SplitMesh: face ", i, " has vertex index ", face[k],
                                                       " outside [0, ", vertex_count, ")"));
      }
    }
  }
  const bool has_colors = !mesh.colors.empty();
  const bool has_normals = !mesh.normals.empty();
  if (has_normals && !AllFinite(mesh.normals.data()->data(), 3 * vertex_count)) {
    return absl::InvalidArgumentError("SplitMesh: a normal is not finite");
  }
  const size_t vertex_bytes = VertexBytes(has_colors, has_normals);
  const size_t payload_budget = max_bytes_per_chunk - kChunkOverheadBytes;

  std::vector<v1::MeshChunk> chunks;
  size_t vertex_offset = 0, face_offset = 0;
  do {
    size_t budget = payload_budget;
    const size_t vertices = std::min(vertex_count - vertex_offset, budget / vertex_bytes);
    budget -= vertices * vertex_bytes;
    // Faces only once every vertex is out, so that the ranges stay two simple sequences.
    const size_t faces = vertex_offset + vertices == vertex_count
                             ? std::min(face_count - face_offset, budget / kFaceBytes)
                             : 0;

    v1::MeshChunk& chunk = chunks.emplace_back();
    chunk.set_mesh_version(mesh_version);
    chunk.set_chunk_index(static_cast<uint32_t>(chunks.size() - 1));
    chunk.set_vertex_count(vertex_count);
    chunk.set_face_count(face_count);
    chunk.set_has_colors(has_colors);
    chunk.set_has_normals(has_normals);
    chunk.set_vertex_offset(vertex_offset);
    chunk.set_face_offset(face_offset);
    if (vertices > 0) {
      AppendLittleEndian(mesh.vertices[vertex_offset].data(), 3 * vertices, chunk.mutable_positions());
      if (has_colors) {
        chunk.set_colors(reinterpret_cast<const char*>(mesh.colors[vertex_offset].data()), 3 * vertices);
      }
      if (has_normals) {
        AppendLittleEndian(mesh.normals[vertex_offset].data(), 3 * vertices, chunk.mutable_normals());
      }
    }
    if (faces > 0) {
      // Indices were checked to be non-negative above, so reading them as uint32 keeps their values.
      AppendLittleEndian(reinterpret_cast<const uint32_t*>(mesh.faces[face_offset].data()), 3 * faces,
                         chunk.mutable_faces());
    }
    vertex_offset += vertices;
    face_offset += faces;
  } while (vertex_offset < vertex_count || face_offset < face_count);

  for (v1::MeshChunk& chunk : chunks) {
    chunk.set_chunk_count(static_cast<uint32_t>(chunks.size()));
    HISLAM_CHECK(chunk.ByteSizeLong() <= max_bytes_per_chunk);
  }
  return chunks;
}

absl::Status MeshAssembler::Add(const v1::MeshChunk& chunk) {
  if (!error_.ok()) return error_;
  error_ = AddUnchecked(chunk);
  return error_;
}

absl::Status MeshAssembler::AddUnchecked(const v1::MeshChunk& chunk) {
  const std::string field = absl::StrCat("MeshChunk ", chunk.chunk_index(), " of ", chunk.chunk_count(),
                                         " (mesh_version ", chunk.mesh_version(), ")");
  auto error = [&field](const std::string& what) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": ", what));
  };

  if (chunk.chunk_count() == 0) return error("chunk_count must be >= 1");
  if (chunk.chunk_index() >= chunk.chunk_count()) return error("chunk_index must be < chunk_count");
  if (!started_) {
    if (chunk.chunk_index() != 0) {
      return error(absl::StrCat("expected chunk 0 first, got chunk ", chunk.chunk_index()));
    }
    if (chunk.vertex_count() > kMaxVertices) {
      return error(absl::StrCat("vertex_count ", chunk.vertex_count(), " exceeds the limit ", kMaxVertices));
    }
    started_ = true;
    chunk_count_ = chunk.chunk_count();
    vertex_count_ = chunk.vertex_count();
    face_count_ = chunk.face_count();
    has_colors_ = chunk.has_colors();
    has_normals_ = chunk.has_normals();
    mesh_version_ = chunk.mesh_version();
    mesh_ = TriangleMesh();
    mesh_.vertices.reserve(std::min(vertex_count_, kMaxReserve));
    if (has_colors_) mesh_.colors.reserve(std::min(vertex_count_, kMaxReserve));
    if (has_normals_) mesh_.normals.reserve(std::min(vertex_count_, kMaxReserve));
    mesh_.faces.reserve(std::min(face_count_, kMaxReserve));
  } else {
    if (next_index_ >= chunk_count_)
      return error(absl::StrCat("all ", chunk_count_, " chunks were already added"));
    if (chunk.chunk_index() != next_index_) {
      return error(absl::StrCat("out of order: expected chunk ", next_index_));
    }
    if (chunk.chunk_count() != chunk_count_ || chunk.vertex_count() != vertex_count_ ||
        chunk.face_count() != face_count_ || chunk.has_colors() != has_colors_ ||
        chunk.has_normals() != has_normals_ || chunk.mesh_version() != mesh_version_) {
      return error(absl::StrCat("mesh-wide fields differ from chunk 0 (mesh_version ", mesh_version_,
                                ", chunk_count ", chunk_count_, ", vertex_count ", vertex_count_,
                                ", face_count ", face_count_, ", has_colors ", has_colors_, ", has_normals ",
                                has_normals_, ")"));
    }
  }

  const size_t vertices_so_far = mesh_.vertices.size();
  const size_t faces_so_far = mesh_.faces.size();
  if (chunk.vertex_offset() != vertices_so_far) {
    return error(absl::StrCat("vertex_offset ", chunk.vertex_offset(), ", expected ", vertices_so_far));
  }
  if (chunk.face_offset() != faces_so_far) {
    return error(absl::StrCat("face_offset ", chunk.face_offset(), ", expected ", faces_so_far));
  }
  const std::string& positions = chunk.positions();
  if (positions.size() % (3 * sizeof(float)) != 0) {
    return error(absl::StrCat("positions has ", positions.size(), " bytes, not a multiple of 12"));
  }
  const size_t vertices = positions.size() / (3 * sizeof(float));
  if (vertices_so_far + vertices > vertex_count_) {
    return error(absl::StrCat("holds vertices up to ", vertices_so_far + vertices,
                              ", more than vertex_count ", vertex_count_));
  }
  const size_t expected_colors = has_colors_ ? 3 * vertices : 0;
  if (chunk.colors().size() != expected_colors) {
    return error(absl::StrCat("colors has ", chunk.colors().size(), " bytes, expected ", expected_colors));
  }
  const size_t expected_normals = has_normals_ ? 3 * sizeof(float) * vertices : 0;
  if (chunk.normals().size() != expected_normals) {
    return error(absl::StrCat("normals has ", chunk.normals().size(), " bytes, expected ", expected_normals));
  }
  const std::string& faces_bytes = chunk.faces();
  if (faces_bytes.size() % kFaceBytes != 0) {
    return error(absl::StrCat("faces has ", faces_bytes.size(), " bytes, not a multiple of 12"));
  }
  const size_t faces = faces_bytes.size() / kFaceBytes;
  if (faces_so_far + faces > face_count_) {
    return error(
        absl::StrCat("holds faces up to ", faces_so_far + faces, ", more than face_count ", face_count_));
  }

  // Decode into the tail, then check; on error the assembler is dead anyway (the error is sticky).
  mesh_.vertices.resize(vertices_so_far + vertices);
  if (vertices > 0) ReadLittleEndian(positions, 0, 3 * vertices, mesh_.vertices[vertices_so_far].data());
  for (size_t i = vertices_so_far; i < vertices_so_far + vertices; ++i) {
    if (!mesh_.vertices[i].allFinite()) return error(absl::StrCat("vertex ", i, " is not finite"));
  }
  if (has_colors_) {
    mesh_.colors.resize(vertices_so_far + vertices);
    if (vertices > 0) std::memcpy(mesh_.colors[vertices_so_far].data(), chunk.colors().data(), 3 * vertices);
  }
  if (has_normals_) {
    mesh_.normals.resize(vertices_so_far + vertices);
    if (vertices > 0)
      ReadLittleEndian(chunk.normals(), 0, 3 * vertices, mesh_.normals[vertices_so_far].data());
    for (size_t i = vertices_so_far; i < vertices_so_far + vertices; ++i) {
      if (!mesh_.normals[i].allFinite()) return error(absl::StrCat("normal of vertex ", i, " is not finite"));
    }
  }
  mesh_.faces.resize(faces_so_far + faces);
  if (faces > 0) {
    ReadLittleEndian(faces_bytes, 0, 3 * faces,
                     reinterpret_cast<uint32_t*>(mesh_.faces[faces_so_far].data()));
  }
  for (size_t i = faces_so_far; i < faces_so_far + faces; ++i) {
    for (int k = 0; k < 3; ++k) {
      // Read as uint32: an index >= 2^31 shows up negative here, and vertex_count_ < 2^31.
      const uint32_t index = static_cast<uint32_t>(mesh_.faces[i][k]);
      if (index >= vertex_count_) {
        return error(absl::StrCat("face ", i, " has vertex index ", index, ", not below vertex_count ",
                                  vertex_count_));
      }
    }
  }
  ++next_index_;
  return absl::OkStatus();
}

bool MeshAssembler::Complete() const { return error_.ok() && started_ && next_index_ == chunk_count_; }

absl::StatusOr<TriangleMesh> MeshAssembler::Finish() {
  if (!error_.ok()) return error_;
  if (!started_) return absl::InvalidArgumentError("MeshAssembler: no chunks were added");
  if (next_index_ != chunk_count_) {
    return absl::InvalidArgumentError(absl::StrCat("MeshAssembler (mesh_version ", mesh_version_, "): got ",
                                                   next_index_, " of ", chunk_count_, " chunks; chunk ",
                                                   next_index_, " is missing"));
  }
  if (mesh_.vertices.size() != vertex_count_ || mesh_.faces.size() != face_count_) {
    return absl::InvalidArgumentError(absl::StrCat("MeshAssembler (mesh_version ", mesh_version_, "): all ",
                                                   chunk_count_, " chunks hold ", mesh_.vertices.size(),
                                                   " of ", vertex_count_, " vertices and ",
                                                   mesh_.faces.size(), " of ", face_count_, " faces"));
  }
  TriangleMesh mesh = std::move(mesh_);
  *this = MeshAssembler();
  return mesh;
}

absl::StatusOr<TriangleMesh> AssembleMesh(const std::vector<v1::MeshChunk>& chunks) {
  if (chunks.empty()) return absl::InvalidArgumentError("AssembleMesh: no chunks");
  std::vector<const v1::MeshChunk*> sorted;
  sorted.reserve(chunks.size());
  for (const v1::MeshChunk& chunk : chunks) sorted.push_back(&chunk);
  std::stable_sort(sorted.begin(), sorted.end(), [](const v1::MeshChunk* a, const v1::MeshChunk* b) {
    return a->chunk_index() < b->chunk_index();
  });
  for (size_t i = 0; i < sorted.size(); ++i) {
    const uint32_t index = sorted[i]->chunk_index();
    if (i > 0 && index == sorted[i - 1]->chunk_index()) {
      return absl::InvalidArgumentError(
          absl::StrCat("AssembleMesh: chunk ", index, " appears more than once"));
    }
    if (index != i) {
      return absl::InvalidArgumentError(
          absl::StrCat("AssembleMesh: chunk ", i, " of ", sorted[0]->chunk_count(), " is missing"));
    }
  }
  MeshAssembler assembler;
  for (const v1::MeshChunk* chunk : sorted) {
    const absl::Status status = assembler.Add(*chunk);
    if (!status.ok()) return absl::Status(status.code(), absl::StrCat("AssembleMesh: ", status.message()));
  }
  absl::StatusOr<TriangleMesh> mesh = assembler.Finish();
  if (!mesh.ok())
    return absl::Status(mesh.status().code(), absl::StrCat("AssembleMesh: ", mesh.status().message()));
  return mesh;
}

}  // namespace hislam::wire
