#include "tests/test_util/scratch_dir.h"
#include "common/io/ply_io.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "common/core/timer.h"
#include "common/io/image_codec.h"

namespace hislam {
namespace {

std::string TempPath(const std::string& name) {
  const std::string dir = hislam::testing::ScratchDir("hislam_io_ply_test").string();
  std::filesystem::create_directories(dir);
  return dir + "/" + name;
}

std::string WriteBytes(const std::string& name, const std::vector<uint8_t>& bytes) {
  const std::string path = TempPath(name);
  EXPECT_TRUE(WriteFileBytes(path, bytes).ok());
  return path;
}

std::string WriteText(const std::string& name, const std::string& text) {
  return WriteBytes(name, std::vector<uint8_t>(text.begin(), text.end()));
}

TriangleMesh MakeMesh(int vertices, int faces, bool colors, bool normals, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> uniform(-10.0f, 10.0f);
  TriangleMesh mesh;
  for (int i = 0; i < vertices; ++i) {
    mesh.vertices.emplace_back(uniform(rng), uniform(rng), uniform(rng));
    if (colors) mesh.colors.emplace_back(rng() % 256, rng() % 256, rng() % 256);
    if (normals) {
      mesh.normals.push_back(Eigen::Vector3f(uniform(rng), uniform(rng), uniform(rng)).normalized());
    }
  }
  for (int f = 0; f < faces; ++f) {
    mesh.faces.emplace_back(rng() % vertices, rng() % vertices, rng() % vertices);
  }
  return mesh;
}

template <typename T>
void ExpectSameElements(const std::vector<T>& a, const std::vector<T>& b, const char* what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  // One comparison per element, reported once: gtest assertions per element would dominate a 1.5M test.
  const auto mismatch = std::mismatch(a.begin(), a.end(), b.begin());
  EXPECT_TRUE(mismatch.first == a.end()) << what << " differ first at " << (mismatch.first - a.begin());
}

void ExpectSameMesh(const TriangleMesh& a, const TriangleMesh& b) {
  ExpectSameElements(a.vertices, b.vertices, "vertices");
  ExpectSameElements(a.colors, b.colors, "colors");
  ExpectSameElements(a.normals, b.normals, "normals");
  ExpectSameElements(a.faces, b.faces, "faces");
}

TEST(PlyIoTest, RoundTripsMeshWithColorsAndNormals) {
  const TriangleMesh mesh = MakeMesh(500, 900, true, true, 1);
  const std::string path = TempPath("mesh.ply");
  ASSERT_TRUE(WritePly(path, mesh).ok());
  absl::StatusOr<TriangleMesh> read = ReadPly(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_TRUE(read->HasColors());
  EXPECT_TRUE(read->HasNormals());
  ExpectSameMesh(mesh, *read);
  // The header is the documented binary little-endian layout.
  absl::StatusOr<std::vector<uint8_t>> bytes = ReadFileBytes(path);
  ASSERT_TRUE(bytes.ok());
  const std::string head(bytes->begin(), bytes->begin() + 40);
  EXPECT_TRUE(absl::StartsWith(head, "ply\nformat binary_little_endian 1.0\n")) << head;
  const size_t header_size = std::string(bytes->begin(), bytes->end()).find("end_header\n") + 11;
  EXPECT_EQ(bytes->size(), header_size + 500 * 27 + 900 * 13);
}

TEST(PlyIoTest, RoundTripsPointCloudAndPlainMesh) {
  const TriangleMesh cloud = MakeMesh(300, 0, true, false, 2);
  const std::string path = TempPath("cloud.ply");
  ASSERT_TRUE(WritePly(path, cloud).ok());
  absl::StatusOr<TriangleMesh> read = ReadPly(path);
  ASSERT_TRUE(read.ok()) << read.status();
  ExpectSameMesh(cloud, *read);
  const std::vector<uint8_t> bytes = *ReadFileBytes(path);
  EXPECT_FALSE(absl::StrContains(std::string(bytes.begin(), bytes.end()), "element face"));

  const TriangleMesh plain = MakeMesh(50, 70, false, false, 3);
  ASSERT_TRUE(WritePly(path, plain).ok());
  read = ReadPly(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_FALSE(read->HasColors());
  EXPECT_FALSE(read->HasNormals());
  ExpectSameMesh(plain, *read);

  ASSERT_TRUE(WritePly(path, TriangleMesh()).ok());
  read = ReadPly(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_TRUE(read->vertices.empty());
}

TEST(PlyIoTest, WritesAndReadsMillionsOfVerticesQuickly) {
  const TriangleMesh cloud = MakeMesh(1500000, 0, true, true, 4);
  const std::string path = TempPath("big.ply");
  Timer timer;
  absl::StatusOr<std::vector<uint8_t>> bytes = EncodePly(cloud);
  const double encode_ms = timer.ElapsedMilliseconds();
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  timer.Restart();
  ASSERT_TRUE(WritePly(path, cloud).ok());
  const double write_ms = timer.ElapsedMilliseconds();
  timer.Restart();
  absl::StatusOr<TriangleMesh> decoded = DecodePly(bytes->data(), bytes->size());
  const double decode_ms = timer.ElapsedMilliseconds();
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  timer.Restart();
  absl::StatusOr<TriangleMesh> read = ReadPly(path);
  const double read_ms = timer.ElapsedMilliseconds();
  ASSERT_TRUE(read.ok()) << read.status();
  ExpectSameMesh(cloud, *read);
  std::printf(
      "PLY, 1.5M coloured vertices with normals (%zu MB): encode %.1f ms, write file %.1f ms, "
      "decode %.1f ms, read file %.1f ms\n",
      bytes->size() >> 20, encode_ms, write_ms, decode_ms, read_ms);
  // Generous bounds for a shared CI core; a per-value stream writer or reader is several times slower.
  EXPECT_LT(encode_ms, 500.0);
  EXPECT_LT(decode_ms, 1000.0);
}

TEST(PlyIoTest, ReadsAsciiWithQuadsExtraPropertiesAndElements) {
  const std::string path = WriteText("ascii.ply",
                                     "ply\r\n"
                                     "format ascii 1.0\r\n"
                                     "comment made by hand\r\n"
                                     "obj_info some tool\r\n"
                                     "element vertex 5\r\n"
                                     "property double x\r\n"
                                     "property float  y\r\n"
                                     "property int z\r\n"
                                     "property float confidence\r\n"
                                     "property list uchar float junk\r\n"
                                     "property uchar red\r\n"
                                     "property uchar green\r\n"
                                     "property uchar blue\r\n"
                                     "property uchar alpha\r\n"
                                     "element face 3\r\n"
                                     "property uchar flags\r\n"
                                     "property list uchar int vertex_indices\r\n"
                                     "property float quality\r\n"
                                     "element edge 2\r\n"
                                     "property int vertex1\r\n"
                                     "property int vertex2\r\n"
                                     "property list int uint extra\r\n"
                                     "end_header\r\n"
                                     "0 0 0 0.5 2 1.5 2.5 255 0 0 255\r\n"
                                     "1.5 0 0 0.5 0 255 0 128 0\r\n"
                                     "1 1 0 0.5 1 9 0 255 0 0\r\n"
                                     "0 1.25 -3 0.5 0 1 2 3 4\r\n"
                                     "+2 2 2 0.5 0 10 20 30 40\r\n"
                                     "7 4 0 1 2 3 0.5\r\n"    // a quad: two triangles
                                     "7 3 4 3 2 1.0\r\n"      // a triangle
                                     "7 5 0 1 2 3 4 0.0\r\n"  // a pentagon: three triangles
                                     "0 1 2 5 6\r\n"
                                     "1 2 0\r\n");
  absl::StatusOr<TriangleMesh> mesh = ReadPly(path);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->vertices.size(), 5u);
  EXPECT_EQ(mesh->vertices[1], Eigen::Vector3f(1.5f, 0, 0));
  EXPECT_EQ(mesh->vertices[3], Eigen::Vector3f(0, 1.25f, -3));
  EXPECT_EQ(mesh->vertices[4], Eigen::Vector3f(2, 2, 2));
  ASSERT_TRUE(mesh->HasColors());
  EXPECT_FALSE(mesh->HasNormals());
  EXPECT_EQ(mesh->colors[0], Color3u8(255, 0, 0));
  EXPECT_EQ(mesh->colors[1], Color3u8(255, 0, 128));
  EXPECT_EQ(mesh->colors[2], Color3u8(0, 255, 0));
  EXPECT_EQ(mesh->colors[3], Color3u8(1, 2, 3));
  EXPECT_EQ(mesh->colors[4], Color3u8(10, 20, 30));
  const std::vector<Eigen::Vector3i> expected = {{0, 1, 2}, {0, 2, 3}, {4, 3, 2},
                                                 {0, 1, 2}, {0, 2, 3}, {0, 3, 4}};
  ASSERT_EQ(mesh->faces.size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) EXPECT_EQ(mesh->faces[i], expected[i]) << i;
}

TEST(PlyIoTest, ReadsFloatColorsAliasesAndVertexIndexName) {
  const std::string path = WriteText("aliases.ply",
                                     "ply\n"
                                     "format ascii 1.0\n"
                                     "element vertex 3\n"
                                     "property float32 x\n"
                                     "property float32 y\n"
                                     "property float32 z\n"
                                     "property float32 normal_x\n"
                                     "property float32 normal_y\n"
                                     "property float32 normal_z\n"
                                     "property float diffuse_red\n"
                                     "property float diffuse_green\n"
                                     "property float diffuse_blue\n"
                                     "element face 1\n"
                                     "property list uint8 uint32 vertex_index\n"
                                     "end_header\n"
                                     "0 0 0 0 0 1 1.0 0.5 0.0\n"
                                     "1 0 0 0 1 0 -0.2 1.7 0.25\n"
                                     "0 1 0 1 0 0 0.1 0.2 0.3\n"
                                     "3 2 1 0\n");
  absl::StatusOr<TriangleMesh> mesh = ReadPly(path);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_TRUE(mesh->HasNormals());
  EXPECT_EQ(mesh->normals[1], Eigen::Vector3f(0, 1, 0));
  ASSERT_TRUE(mesh->HasColors());
  EXPECT_EQ(mesh->colors[0], Color3u8(255, 128, 0));  // 127.5 rounds up
  EXPECT_EQ(mesh->colors[1], Color3u8(0, 255, 64));   // clamped
  EXPECT_EQ(mesh->colors[2], Color3u8(26, 51, 77));
  ASSERT_EQ(mesh->faces.size(), 1u);
  EXPECT_EQ(mesh->faces[0], Eigen::Vector3i(2, 1, 0));
}

// A big-endian binary PLY assembled byte by byte, with types the writer never uses.
class BigEndianWriter {
 public:
  template <typename T>
  void Put(T value) {
    uint8_t raw[sizeof(T)];
    std::memcpy(raw, &value, sizeof(T));
    const uint16_t probe = 1;
    if (*reinterpret_cast<const uint8_t*>(&probe) == 1) std::reverse(raw, raw + sizeof(T));
    bytes.insert(bytes.end(), raw, raw + sizeof(T));
  }
  std::vector<uint8_t> bytes;
};

std::vector<uint8_t> BigEndianPly(int index_of_last_corner) {
  const std::string header =
      "ply\n"
      "format binary_big_endian 1.0\n"
      "comment vertex positions as double, colours as ushort, faces as ushort/int16 lists\n"
      "element material 2\n"
      "property float shininess\n"
      "property list uint int8 name\n"
      "element vertex 4\n"
      "property double x\n"
      "property double y\n"
      "property double z\n"
      "property short temperature\n"
      "property ushort red\n"
      "property ushort green\n"
      "property ushort blue\n"
      "property float nx\n"
      "property float ny\n"
      "property float nz\n"
      "element face 2\n"
      "property list ushort int16 vertex_indices\n"
      "property uint8 tag\n"
      "end_header\n";
  BigEndianWriter w;
  w.bytes.assign(header.begin(), header.end());
  // Two materials with lists of 3 and 0 chars.
  w.Put<float>(1.5f);
  w.Put<uint32_t>(3);
  w.Put<int8_t>('a');
  w.Put<int8_t>('b');
  w.Put<int8_t>('c');
  w.Put<float>(2.5f);
  w.Put<uint32_t>(0);
  const double positions[4][3] = {{0.1, 0.2, 0.3}, {1e3, -2.5, 0}, {-7, 8, 9}, {0, 0, 1e-3}};
  for (int i = 0; i < 4; ++i) {
    for (double p : positions[i]) w.Put<double>(p);
    w.Put<int16_t>(-300);
    w.Put<uint16_t>(static_cast<uint16_t>(257 * (10 * i)));
    w.Put<uint16_t>(65535);
    w.Put<uint16_t>(0);
    w.Put<float>(0.0f);
    w.Put<float>(static_cast<float>(i));
    w.Put<float>(-1.0f);
  }
  w.Put<uint16_t>(4);  // a quad
  for (int index : {0, 1, 2, 3}) w.Put<int16_t>(static_cast<int16_t>(index));
  w.Put<uint8_t>(9);
  w.Put<uint16_t>(3);
  for (int index : {3, 2, index_of_last_corner}) w.Put<int16_t>(static_cast<int16_t>(index));
  w.Put<uint8_t>(9);
  return w.bytes;
}

TEST(PlyIoTest, ReadsBigEndianBinary) {
  absl::StatusOr<TriangleMesh> mesh = ReadPly(WriteBytes("big_endian.ply", BigEndianPly(1)));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->vertices.size(), 4u);
  EXPECT_EQ(mesh->vertices[0], Eigen::Vector3f(0.1f, 0.2f, 0.3f));
  EXPECT_EQ(mesh->vertices[1], Eigen::Vector3f(1e3f, -2.5f, 0));
  EXPECT_EQ(mesh->vertices[3], Eigen::Vector3f(0, 0, 1e-3f));
  ASSERT_TRUE(mesh->HasColors());
  EXPECT_EQ(mesh->colors[2], Color3u8(20, 255, 0));  // 16-bit colours scaled to 8 bits
  ASSERT_TRUE(mesh->HasNormals());
  EXPECT_EQ(mesh->normals[2], Eigen::Vector3f(0, 2, -1));
  const std::vector<Eigen::Vector3i> expected = {{0, 1, 2}, {0, 2, 3}, {3, 2, 1}};
  ASSERT_EQ(mesh->faces.size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) EXPECT_EQ(mesh->faces[i], expected[i]) << i;
}

void ExpectPlyError(const std::string& path, const std::string& expected) {
  absl::StatusOr<TriangleMesh> mesh = ReadPly(path);
  ASSERT_FALSE(mesh.ok()) << path;
  EXPECT_TRUE(absl::StrContains(mesh.status().message(), path)) << mesh.status();
  EXPECT_TRUE(absl::StrContains(mesh.status().message(), expected))
      << "expected '" << expected << "' in: " << mesh.status();
}

TEST(PlyIoTest, RejectsOutOfRangeIndices) {
  ExpectPlyError(WriteBytes("index4.ply", BigEndianPly(4)),
                 "refers to vertex 4, but there are only 4 vertices");
  ExpectPlyError(WriteBytes("index_negative.ply", BigEndianPly(-1)), "refers to vertex -1");
  const std::string ascii =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n";
  ExpectPlyError(WriteText("index_ascii.ply", ascii + "3 0 1 3\n"), "refers to vertex 3");
  ExpectPlyError(WriteText("index_fraction.ply", ascii + "3 0 1 1.5\n"), "malformed in element 'face'");

  TriangleMesh mesh = MakeMesh(3, 1, false, false, 5);
  mesh.faces[0] = Eigen::Vector3i(0, 1, 3);
  const absl::Status status = WritePly(TempPath("bad_out.ply"), mesh);
  ASSERT_FALSE(status.ok());
  EXPECT_TRUE(absl::StrContains(status.message(), "refers to vertex 3")) << status;
  mesh = MakeMesh(3, 1, true, false, 6);
  mesh.colors.pop_back();
  EXPECT_FALSE(WritePly(TempPath("bad_colors.ply"), mesh).ok());
}

TEST(PlyIoTest, RejectsTruncatedFilesAtEveryLength) {
  const TriangleMesh mesh = MakeMesh(20, 30, true, true, 7);
  const std::string path = TempPath("full.ply");
  ASSERT_TRUE(WritePly(path, mesh).ok());
  const std::vector<uint8_t> bytes = *ReadFileBytes(path);
  for (size_t length = 0; length < bytes.size(); ++length) {
    // A copy of exactly `length` bytes, so that reading past it is caught by the sanitizers as well.
    const std::vector<uint8_t> cut(bytes.begin(), bytes.begin() + length);
    absl::StatusOr<TriangleMesh> read = DecodePly(cut.data(), cut.size(), "cut.ply");
    ASSERT_FALSE(read.ok()) << "length " << length << " of " << bytes.size();
    ASSERT_TRUE(absl::StrContains(read.status().message(), "cut.ply")) << read.status();
  }
  ExpectPlyError(WriteBytes("cut_body.ply", std::vector<uint8_t>(bytes.begin(), bytes.end() - 5)),
                 "ends early or is malformed in element 'face' (record 29 of 30)");
  // Ascii: a missing value is caught too, as is a count larger than the data could hold.
  const std::string ascii =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "end_header\n0 0 0\n1 0 0\n0 1\n";
  ExpectPlyError(WriteText("cut_ascii.ply", ascii), "element 'vertex'");
  const std::string huge =
      "ply\nformat binary_little_endian 1.0\nelement vertex 400000000\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n";
  ExpectPlyError(WriteText("huge_count.ply", huge + std::string(12, '\0')), "element 'vertex'");
}

TEST(PlyIoTest, RejectsBadHeaders) {
  const std::string vertex = "element vertex 1\nproperty float x\nproperty float y\nproperty float z\n";
  ExpectPlyError(WriteText("no_magic.ply", "plyx\nformat ascii 1.0\n" + vertex + "end_header\n0 0 0\n"),
                 "not a PLY file");
  ExpectPlyError(WriteText("no_format.ply", "ply\n" + vertex + "end_header\n0 0 0\n"), "no format line");
  ExpectPlyError(
      WriteText("bad_format.ply", "ply\nformat binary_middle_endian 1.0\n" + vertex + "end_header\n"),
      ":2: unknown format");
  ExpectPlyError(WriteText("bad_version.ply", "ply\nformat ascii 2.0\n" + vertex + "end_header\n"),
                 "unsupported version");
  ExpectPlyError(WriteText("bad_type.ply",
                           "ply\nformat ascii 1.0\nelement vertex 1\nproperty float3 x\n"
                           "end_header\n"),
                 ":4: unknown type");
  ExpectPlyError(WriteText("orphan.ply", "ply\nformat ascii 1.0\nproperty float x\nend_header\n"),
                 "property before any element");
  ExpectPlyError(WriteText("keyword.ply", "ply\nformat ascii 1.0\n" + vertex + "elephant 3\nend_header\n"),
                 ":7: unknown keyword");
  ExpectPlyError(WriteText("no_end.ply", "ply\nformat ascii 1.0\n" + vertex), "no end_header");
  ExpectPlyError(WriteText("no_z.ply",
                           "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                           "property float y\nend_header\n0 0\n"),
                 "lacks x, y or z");
  ExpectPlyError(WriteText("no_vertex.ply",
                           "ply\nformat ascii 1.0\nelement point 1\nproperty float x\n"
                           "end_header\n0\n"),
                 "no vertex element");
  ExpectPlyError(WriteText("float_index.ply", "ply\nformat ascii 1.0\n" + vertex +
                                                  "element face 1\nproperty list uchar float vertex_indices\n"
                                                  "end_header\n0 0 0\n3 0 0 0\n"),
                 "integer type");
  ExpectPlyError(WriteText("empty.ply", ""), "not a PLY file");
  absl::StatusOr<TriangleMesh> missing = ReadPly(TempPath("missing.ply"));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
}

TEST(PlyIoTest, RandomBytesNeverCrash) {
  std::mt19937 rng(8);
  const TriangleMesh mesh = MakeMesh(10, 10, true, false, 9);
  const std::vector<uint8_t> base = *EncodePly(mesh);
  const size_t header_size = std::string(base.begin(), base.end()).find("end_header\n") + 11;
  for (int trial = 0; trial < 300; ++trial) {
    std::vector<uint8_t> bytes = base;
    // Flip bytes in the body only: the header then still parses and the body walk sees garbage.
    for (int k = 0; k < 3; ++k) bytes[header_size + rng() % (bytes.size() - header_size)] ^= 1 + rng() % 255;
    absl::StatusOr<TriangleMesh> read = DecodePly(bytes.data(), bytes.size());
    if (read.ok()) {
      for (const Eigen::Vector3i& face : read->faces) {
        for (int k = 0; k < 3; ++k) {
          ASSERT_GE(face[k], 0);
          ASSERT_LT(face[k], static_cast<int>(read->vertices.size()));
        }
      }
    }
  }
}

}  // namespace
}  // namespace hislam
