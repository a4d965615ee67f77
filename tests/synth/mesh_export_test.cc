#include "common/synth/mesh_export.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>

#include "common/synth/sequence.h"
#include "synth_test_helpers.h"

namespace hislam {
namespace {

const SyntheticSequence& SharedSequence() {
  static const std::unique_ptr<SyntheticSequence> sequence = [] {
    auto created = SyntheticSequence::Create(SmallSynthOptions(17));
    EXPECT_TRUE(created.ok()) << created.status();
    return std::move(created).value();
  }();
  return *sequence;
}

// Distance from p to the nearest room face or object surface.
double DistanceToScene(const Scene& scene, const Eigen::Vector3d& p) {
  double d = std::abs(scene.DistanceToObjects(p));
  for (int k = 0; k < 3; ++k) {
    d = std::min({d, std::abs(p[k] - scene.room.min()[k]), std::abs(scene.room.max()[k] - p[k])});
  }
  return d;
}

TEST(MeshExportTest, VerticesLieOnTheSurfacesAndTrianglesAreSmall) {
  const Scene& scene = SharedSequence().scene();
  const TriangleMesh mesh = ExportSceneMesh(scene);
  ASSERT_TRUE(mesh.HasColors());
  ASSERT_TRUE(mesh.HasNormals());
  for (const Eigen::Vector3f& v : mesh.vertices) ASSERT_LT(DistanceToScene(scene, v.cast<double>()), 1e-5);
  double longest = 0.0, worst_centroid = 0.0, worst_edge_mid = 0.0;
  for (const Eigen::Vector3i& f : mesh.faces) {
    const Eigen::Vector3d a = mesh.vertices[f[0]].cast<double>(), b = mesh.vertices[f[1]].cast<double>(),
                          c = mesh.vertices[f[2]].cast<double>();
    longest = std::max({longest, (a - b).norm(), (b - c).norm(), (c - a).norm()});
    // Surface error: points inside the triangle (centroid, edge midpoints) stay close to the true surface.
    worst_centroid = std::max(worst_centroid, DistanceToScene(scene, (a + b + c) / 3.0));
    worst_edge_mid = std::max({worst_edge_mid, DistanceToScene(scene, 0.5 * (a + b)),
                               DistanceToScene(scene, 0.5 * (b + c)), DistanceToScene(scene, 0.5 * (c + a))});
  }
  EXPECT_LE(longest, 0.1 + 1e-6);
  EXPECT_LT(worst_centroid, 1e-3);
  EXPECT_LT(worst_edge_mid, 1e-3);
}

TEST(MeshExportTest, FacesAreCounterClockwiseTowardsTheVisibleSide) {
  const Scene& scene = SharedSequence().scene();
  const TriangleMesh mesh = ExportSceneMesh(scene);
  const Eigen::Vector3d center = scene.room.center();
  int room_faces = 0;
  for (const Eigen::Vector3i& f : mesh.faces) {
    const Eigen::Vector3f& a = mesh.vertices[f[0]];
    const Eigen::Vector3f n = (mesh.vertices[f[1]] - a).cross(mesh.vertices[f[2]] - a);
    ASSERT_GT(n.dot(mesh.normals[f[0]]), 0.0f);
    ASSERT_NEAR(mesh.normals[f[0]].norm(), 1.0f, 1e-5f);
    // Faces on the room box face inwards.
    const Eigen::Vector3d p = ((a + mesh.vertices[f[1]] + mesh.vertices[f[2]]) / 3.0f).cast<double>();
    if (std::abs(scene.DistanceToObjects(p)) > 1e-3) {
      ++room_faces;
      EXPECT_GT(n.cast<double>().dot(center - p), 0.0);
    }
  }
  EXPECT_GT(room_faces, 1000);
}

TEST(MeshExportTest, ColoursComeFromTheTextures) {
  const Scene& scene = SharedSequence().scene();
  const TriangleMesh mesh = ExportSceneMesh(scene);
  // Textured surfaces give many distinct colours.
  std::vector<int> seen(1 << 15, 0);
  int distinct = 0;
  for (const Color3u8& c : mesh.colors) {
    const int key = (c[0] >> 3) << 10 | (c[1] >> 3) << 5 | (c[2] >> 3);
    distinct += seen[key]++ == 0;
  }
  EXPECT_GT(distinct, 200);
}

TEST(MeshExportTest, HiddenBottomsAreOptional) {
  const Scene& scene = SharedSequence().scene();
  MeshExportOptions options;
  const size_t without = ExportSceneMesh(scene, options).faces.size();
  options.include_hidden_bottoms = true;
  EXPECT_GT(ExportSceneMesh(scene, options).faces.size(), without);
  options.max_edge_m = 0.0;
  EXPECT_FALSE(options.Validate().ok());
  options = MeshExportOptions();
  options.max_surface_error_m = 1.0;
  EXPECT_FALSE(options.Validate().ok());
}

}  // namespace
}  // namespace hislam
