// Splitting meshes into size-limited MeshChunk messages and assembling them again.
#include "proto/wire/mesh_chunks.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "absl/strings/str_cat.h"
#include "tests/wire/wire_test_util.h"

namespace hislam::wire {
namespace {

using ::hislam::wire::testing::ThroughBytes;
using ::testing::HasSubstr;

// A random mesh; faces reference random vertices (topology does not matter to the chunking).
TriangleMesh MakeMesh(size_t vertices, size_t faces, bool colors, bool normals, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> uniform(-5.0f, 5.0f);
  std::uniform_int_distribution<int> index(0, static_cast<int>(std::max<size_t>(vertices, 1)) - 1);
  TriangleMesh mesh;
  mesh.vertices.reserve(vertices);
  for (size_t i = 0; i < vertices; ++i) {
    mesh.vertices.emplace_back(uniform(rng), uniform(rng), uniform(rng));
    if (colors) mesh.colors.emplace_back(rng() & 0xff, rng() & 0xff, rng() & 0xff);
    if (normals)
      mesh.normals.push_back(Eigen::Vector3f(uniform(rng), uniform(rng), uniform(rng)).normalized());
  }
  for (size_t i = 0; i < faces; ++i) mesh.faces.emplace_back(index(rng), index(rng), index(rng));
  return mesh;
}

void ExpectSameMesh(const TriangleMesh& a, const TriangleMesh& b) {
  ASSERT_EQ(a.vertices.size(), b.vertices.size());
  ASSERT_EQ(a.colors.size(), b.colors.size());
  ASSERT_EQ(a.normals.size(), b.normals.size());
  ASSERT_EQ(a.faces.size(), b.faces.size());
  EXPECT_TRUE(a.vertices == b.vertices);
  EXPECT_TRUE(a.colors == b.colors);
  EXPECT_TRUE(a.normals == b.normals);
  EXPECT_TRUE(a.faces == b.faces);
}

TEST(MeshChunksTest, MillionVertexMeshRoundTripsUnderFourMegabyteMessages) {
  const TriangleMesh mesh = MakeMesh(1'000'000, 2'000'000, true, true, 1);
  const absl::StatusOr<std::vector<v1::MeshChunk>> chunks = SplitMesh(mesh, kDefaultMaxMessageBytes, 17);
  ASSERT_TRUE(chunks.ok()) << chunks.status();
  // 27 bytes a vertex and 12 a face: 51 MB of payload, so at least 13 messages of 4 MiB.
  EXPECT_GE(chunks->size(), 13u);
  EXPECT_LE(chunks->size(), 14u);
  MeshAssembler assembler;
  for (const v1::MeshChunk& chunk : *chunks) {
    EXPECT_LE(chunk.ByteSizeLong(), kDefaultMaxMessageBytes);
    EXPECT_EQ(chunk.chunk_count(), chunks->size());
    ASSERT_TRUE(assembler.Add(ThroughBytes(chunk)).ok());
  }
  EXPECT_TRUE(assembler.Complete());
  EXPECT_EQ(assembler.mesh_version(), 17);
  const absl::StatusOr<TriangleMesh> back = assembler.Finish();
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameMesh(mesh, *back);
}

TEST(MeshChunksTest, EveryChunkRespectsTheBudgetForManySizes) {
  std::mt19937 rng(2);
  for (const size_t budget : {size_t{1024}, size_t{1500}, size_t{4096}, size_t{65536}}) {
    for (const bool colors : {false, true}) {
      for (const bool normals : {false, true}) {
        const TriangleMesh mesh = MakeMesh(3000 + rng() % 500, 5000 + rng() % 500, colors, normals, rng());
        const absl::StatusOr<std::vector<v1::MeshChunk>> chunks = SplitMesh(mesh, budget);
        ASSERT_TRUE(chunks.ok()) << chunks.status();
        size_t payload = 0;
        for (const v1::MeshChunk& chunk : *chunks) {
          EXPECT_LE(chunk.ByteSizeLong(), budget);
          payload += chunk.positions().size() + chunk.colors().size() + chunk.normals().size() +
                     chunk.faces().size();
        }
        // Chunks are nearly full: no more than one extra chunk beyond the payload / budget bound.
        EXPECT_LE(chunks->size(), payload / (budget - 200) + 2) << budget;
        const absl::StatusOr<TriangleMesh> back = AssembleMesh(*chunks);
        ASSERT_TRUE(back.ok()) << back.status();
        ExpectSameMesh(mesh, *back);
      }
    }
  }
}

TEST(MeshChunksTest, EmptyMeshAndPointCloudRoundTrip) {
  const absl::StatusOr<std::vector<v1::MeshChunk>> empty = SplitMesh(TriangleMesh(), kDefaultMaxMessageBytes);
  ASSERT_TRUE(empty.ok()) << empty.status();
  ASSERT_EQ(empty->size(), 1u);
  const absl::StatusOr<TriangleMesh> back = AssembleMesh(*empty);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(back->vertices.empty());
  EXPECT_TRUE(back->faces.empty());

  const TriangleMesh cloud = MakeMesh(5000, 0, true, false, 3);
  const absl::StatusOr<TriangleMesh> cloud_back = AssembleMesh(SplitMesh(cloud, 8192).value());
  ASSERT_TRUE(cloud_back.ok()) << cloud_back.status();
  ExpectSameMesh(cloud, *cloud_back);
}

TEST(MeshChunksTest, AssembleMeshAcceptsAnyOrder) {
  const TriangleMesh mesh = MakeMesh(2000, 3000, true, false, 4);
  std::vector<v1::MeshChunk> chunks = SplitMesh(mesh, 2048).value();
  ASSERT_GT(chunks.size(), 5u);
  std::mt19937 rng(5);
  std::shuffle(chunks.begin(), chunks.end(), rng);
  const absl::StatusOr<TriangleMesh> back = AssembleMesh(chunks);
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameMesh(mesh, *back);
}

TEST(MeshChunksTest, ReportsMissingAndDuplicateChunks) {
  const std::vector<v1::MeshChunk> chunks = SplitMesh(MakeMesh(2000, 3000, false, false, 6), 2048).value();
  ASSERT_GT(chunks.size(), 4u);

  std::vector<v1::MeshChunk> missing_middle = chunks;
  missing_middle.erase(missing_middle.begin() + 2);
  EXPECT_THAT(AssembleMesh(missing_middle).status().message(), HasSubstr("chunk 2 of"));
  EXPECT_THAT(AssembleMesh(missing_middle).status().message(), HasSubstr("is missing"));

  std::vector<v1::MeshChunk> missing_last = chunks;
  missing_last.pop_back();
  EXPECT_THAT(AssembleMesh(missing_last).status().message(),
              HasSubstr(absl::StrCat("chunk ", chunks.size() - 1, " is missing")));

  std::vector<v1::MeshChunk> duplicate = chunks;
  duplicate.push_back(chunks[1]);
  EXPECT_THAT(AssembleMesh(duplicate).status().message(), HasSubstr("chunk 1 appears more than once"));

  EXPECT_THAT(AssembleMesh({}).status().message(), HasSubstr("no chunks"));
}

TEST(MeshChunksTest, AssemblerRejectsOutOfOrderAndInconsistentChunks) {
  const std::vector<v1::MeshChunk> chunks = SplitMesh(MakeMesh(2000, 3000, true, true, 7), 4096).value();
  ASSERT_GT(chunks.size(), 3u);

  MeshAssembler skipped;
  ASSERT_TRUE(skipped.Add(chunks[0]).ok());
  const absl::Status skip = skipped.Add(chunks[2]);
  EXPECT_THAT(skip.message(), HasSubstr("out of order: expected chunk 1"));
  EXPECT_EQ(skipped.Add(chunks[1]), skip);  // the first error sticks
  EXPECT_FALSE(skipped.Finish().ok());

  MeshAssembler late_start;
  EXPECT_THAT(late_start.Add(chunks[1]).message(), HasSubstr("expected chunk 0 first"));

  MeshAssembler other_version;
  ASSERT_TRUE(other_version.Add(chunks[0]).ok());
  v1::MeshChunk next = chunks[1];
  next.set_mesh_version(99);
  EXPECT_THAT(other_version.Add(next).message(), HasSubstr("mesh-wide fields differ from chunk 0"));

  MeshAssembler incomplete;
  ASSERT_TRUE(incomplete.Add(chunks[0]).ok());
  EXPECT_FALSE(incomplete.Complete());
  EXPECT_THAT(incomplete.Finish().status().message(), HasSubstr("chunk 1 is missing"));

  EXPECT_THAT(MeshAssembler().Finish().status().message(), HasSubstr("no chunks"));
}

TEST(MeshChunksTest, AssemblerRejectsMalformedPayloads) {
  const std::vector<v1::MeshChunk> chunks = SplitMesh(MakeMesh(500, 800, true, true, 8), 4096).value();
  auto first_error = [](v1::MeshChunk chunk) {
    MeshAssembler assembler;
    return assembler.Add(chunk);
  };

  v1::MeshChunk truncated = chunks[0];
  truncated.mutable_positions()->pop_back();
  EXPECT_THAT(first_error(truncated).message(), HasSubstr("not a multiple of 12"));

  v1::MeshChunk fewer_colors = chunks[0];
  fewer_colors.mutable_colors()->resize(fewer_colors.colors().size() - 3);
  EXPECT_THAT(first_error(fewer_colors).message(), HasSubstr("colors has"));

  v1::MeshChunk nan_vertex = chunks[0];
  const float nan = std::numeric_limits<float>::quiet_NaN();
  nan_vertex.mutable_positions()->replace(12, 4, reinterpret_cast<const char*>(&nan), 4);
  EXPECT_THAT(first_error(nan_vertex).message(), HasSubstr("vertex 1 is not finite"));

  v1::MeshChunk wrong_offset = chunks[0];
  wrong_offset.set_vertex_offset(5);
  EXPECT_THAT(first_error(wrong_offset).message(), HasSubstr("vertex_offset 5, expected 0"));

  v1::MeshChunk bad_count = chunks[0];
  bad_count.set_chunk_count(0);
  EXPECT_THAT(first_error(bad_count).message(), HasSubstr("chunk_count must be >= 1"));

  // A face pointing past the last vertex, in the chunk that carries faces.
  std::vector<v1::MeshChunk> bad_face = chunks;
  v1::MeshChunk& with_faces = bad_face.back();
  ASSERT_FALSE(with_faces.faces().empty());
  const uint32_t too_large = 500;
  with_faces.mutable_faces()->replace(0, 4, reinterpret_cast<const char*>(&too_large), 4);
  EXPECT_THAT(AssembleMesh(bad_face).status().message(),
              HasSubstr("vertex index 500, not below vertex_count 500"));

  std::vector<v1::MeshChunk> too_many = chunks;
  too_many.back().mutable_faces()->append(std::string(12, '\0'));
  EXPECT_THAT(AssembleMesh(too_many).status().message(), HasSubstr("more than face_count 800"));
}

TEST(MeshChunksTest, SplitMeshRejectsBadInput) {
  EXPECT_THAT(SplitMesh(MakeMesh(10, 10, false, false, 9), 100).status().message(),
              HasSubstr("below the minimum"));

  TriangleMesh few_colors = MakeMesh(10, 10, true, false, 9);
  few_colors.colors.pop_back();
  EXPECT_THAT(SplitMesh(few_colors, 4096).status().message(), HasSubstr("9 colours for 10 vertices"));

  TriangleMesh bad_face = MakeMesh(10, 10, false, false, 9);
  bad_face.faces[4] = Eigen::Vector3i(0, 10, 1);
  EXPECT_THAT(SplitMesh(bad_face, 4096).status().message(), HasSubstr("face 4 has vertex index 10"));
  bad_face.faces[4] = Eigen::Vector3i(0, -1, 1);
  EXPECT_FALSE(SplitMesh(bad_face, 4096).ok());

  TriangleMesh nan_vertex = MakeMesh(10, 10, false, false, 9);
  nan_vertex.vertices[3].y() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THAT(SplitMesh(nan_vertex, 4096).status().message(), HasSubstr("vertex 3 is not finite"));
}

}  // namespace
}  // namespace hislam::wire
