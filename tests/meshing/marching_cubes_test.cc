#include "common/meshing/marching_cubes.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "tests/meshing/mesh_topology.h"

namespace hislam {
namespace {

using ::hislam::testing::AnalyzeEdges;
using ::hislam::testing::EdgeReport;
using ::testing::HasSubstr;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

const Eigen::Vector3f kCentre(0.003f, -0.007f, 0.011f);  // off the grid's symmetry
constexpr float kRadius = 0.5f;

SdfFunction SphereSdf() {
  return [](const std::vector<Eigen::Vector3f>& points, std::vector<float>* sdf) {
    sdf->resize(points.size());
    for (size_t i = 0; i < points.size(); ++i) sdf->at(i) = (points[i] - kCentre).norm() - kRadius;
    return absl::OkStatus();
  };
}

// A bumpy sphere (not a distance function, but smooth) that is unknown (NaN) above z = 0.4.
float BumpySphere(const Eigen::Vector3f& p) {
  if (p.z() > 0.4f) return kNaN;
  const Eigen::Vector3f q = p - kCentre;
  return q.norm() - kRadius +
         0.03f * std::sin(9.0f * q.x()) * std::cos(7.0f * q.y()) * std::sin(5.0f * q.z());
}

Eigen::AlignedBox3f SphereBounds() {
  return Eigen::AlignedBox3f(Eigen::Vector3f::Constant(-0.6f), Eigen::Vector3f::Constant(0.6f));
}

SdfGrid MakeGrid(int n, float voxel) {
  SdfGrid grid;
  grid.dims = Eigen::Vector3i::Constant(n);
  grid.voxel_size = voxel;
  grid.values.assign(static_cast<size_t>(n) * n * n, 1.0f);
  return grid;
}

bool OnBoundary(const SdfGrid& grid, int x, int y, int z) {
  return x == 0 || y == 0 || z == 0 || x == grid.dims.x() - 1 || y == grid.dims.y() - 1 ||
         z == grid.dims.z() - 1;
}

TEST(MarchingCubesTest, SphereIsClosedAccurateAndOutward) {
  const auto grid = SampleSdfGrid(SphereBounds(), 0.02f, SphereSdf());
  ASSERT_TRUE(grid.ok()) << grid.status();
  EXPECT_EQ(grid->dims, Eigen::Vector3i::Constant(61));
  const auto mesh = ExtractMesh(*grid);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_GT(mesh->faces.size(), 1000u);

  const EdgeReport report = AnalyzeEdges(*mesh);
  EXPECT_TRUE(report.ClosedAndOriented())
      << report.boundary_edges << " boundary, " << report.non_manifold_edges << " non-manifold, "
      << report.misoriented_edges << " misoriented";
  EXPECT_EQ(report.EulerCharacteristic(*mesh), 2);

  // Linear interpolation of |p - c| - r along an edge of length h misses the sphere by at most about
  // h^2 / (8 r) = 0.1 mm at h = 2 cm, r = 0.5 m.
  double max_error = 0.0;
  for (const Eigen::Vector3f& v : mesh->vertices) {
    max_error = std::max(max_error, std::abs(static_cast<double>((v - kCentre).norm()) - kRadius));
  }
  EXPECT_LT(max_error, 2e-4);

  double area = 0.0;
  int inward = 0;
  for (const Eigen::Vector3i& f : mesh->faces) {
    const Eigen::Vector3f a = mesh->vertices[f[0]], b = mesh->vertices[f[1]], c = mesh->vertices[f[2]];
    const Eigen::Vector3f n = (b - a).cross(c - a);
    area += 0.5 * n.norm();
    if (n.norm() > 1e-10f && n.dot((a + b + c) / 3.0f - kCentre) <= 0.0f) ++inward;
  }
  EXPECT_EQ(inward, 0);
  EXPECT_NEAR(area, 4.0 * M_PI * kRadius * kRadius, 0.01 * 4.0 * M_PI * kRadius * kRadius);
}

TEST(MarchingCubesTest, VertexNormalsPointOutOfTheSphere) {
  const auto grid = SampleSdfGrid(SphereBounds(), 0.04f, SphereSdf());
  ASSERT_TRUE(grid.ok()) << grid.status();
  auto mesh = ExtractMesh(*grid);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ComputeVertexNormals(&*mesh);
  ASSERT_TRUE(mesh->HasNormals());
  for (size_t i = 0; i < mesh->vertices.size(); ++i) {
    EXPECT_GT(mesh->normals[i].dot((mesh->vertices[i] - kCentre).normalized()), 0.98f) << i;
  }
}

// Every sign configuration of one cell, with random magnitudes (so that both resolutions of ambiguous faces
// occur), inside a 4^3 grid whose boundary is outside: the surface must be closed and consistently oriented.
TEST(MarchingCubesTest, AllCornerConfigurationsGiveClosedSurfaces) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> magnitude(0.05f, 1.0f);
  int cell_vertices = 0;  // centre vertices of loops that cannot be triangulated otherwise
  for (int mask = 0; mask < 256; ++mask) {
    for (int draw = 0; draw < 12; ++draw) {
      SdfGrid grid = MakeGrid(4, 0.1f);
      for (int z = 0; z < 4; ++z) {
        for (int y = 0; y < 4; ++y) {
          for (int x = 0; x < 4; ++x) {
            float value = magnitude(rng);
            if (!OnBoundary(grid, x, y, z)) {
              const int corner = (x - 1) | ((y - 1) << 1) | ((z - 1) << 2);
              if ((mask >> corner) & 1) value = -value;
            }
            grid.values[grid.Index(x, y, z)] = value;
          }
        }
      }
      const auto mesh = ExtractMesh(grid);
      ASSERT_TRUE(mesh.ok()) << mesh.status();
      EXPECT_EQ(mesh->faces.empty(), mask == 0) << "mask " << mask;
      // Vertices on grid edges have two coordinates on grid planes (k * 0.1, computed as in SdfGrid).
      for (const Eigen::Vector3f& v : mesh->vertices) {
        int on_planes = 0;
        for (int axis = 0; axis < 3; ++axis) {
          for (int k = 0; k < 4; ++k) on_planes += v[axis] == grid.Position(k, k, k)[axis];
        }
        if (on_planes < 2) ++cell_vertices;
      }
      const EdgeReport report = AnalyzeEdges(*mesh);
      EXPECT_TRUE(report.ClosedAndOriented())
          << "mask " << mask << " draw " << draw << ": " << report.boundary_edges << " boundary, "
          << report.non_manifold_edges << " non-manifold, " << report.misoriented_edges << " misoriented";
    }
  }
}

// Random fields on a 20^3 grid that are positive on the grid boundary: smooth ones, independent random
// samples (every configuration and ambiguity), and values in {-1, 0, 1} (exact iso values).
TEST(MarchingCubesTest, RandomFieldsAreWatertight) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> uniform(-1.0f, 1.0f);
  for (int trial = 0; trial < 12; ++trial) {
    SdfGrid grid = MakeGrid(20, 0.05f);
    std::array<Eigen::Vector3f, 6> frequency;
    std::array<float, 6> phase;
    for (int k = 0; k < 6; ++k) {
      frequency[k] = Eigen::Vector3f(uniform(rng), uniform(rng), uniform(rng)) * 12.0f;
      phase[k] = 3.0f * uniform(rng);
    }
    for (int z = 0; z < 20; ++z) {
      for (int y = 0; y < 20; ++y) {
        for (int x = 0; x < 20; ++x) {
          float value = 0.0f;
          if (trial % 3 == 0) {
            for (int k = 0; k < 6; ++k)
              value += std::sin(frequency[k].dot(grid.Position(x, y, z)) + phase[k]);
          } else if (trial % 3 == 1) {
            value = uniform(rng);
          } else {
            value = std::round(uniform(rng));
          }
          grid.values[grid.Index(x, y, z)] = OnBoundary(grid, x, y, z) ? 0.5f : value;
        }
      }
    }
    const auto mesh = ExtractMesh(grid);
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_GT(mesh->faces.size(), 100u);
    const EdgeReport report = AnalyzeEdges(*mesh);
    EXPECT_TRUE(report.ClosedAndOriented())
        << "trial " << trial << ": " << report.boundary_edges << " boundary, " << report.non_manifold_edges
        << " non-manifold, " << report.misoriented_edges << " misoriented, " << report.degenerate_faces
        << " degenerate";
  }
}

// One cell whose x-y faces are ambiguous (inside corners on a diagonal), extruded along z. The asymptotic
// decider joins the inside corners when the bilinear saddle value is negative.
TEST(MarchingCubesTest, AmbiguousFaceFollowsTheSaddleSign) {
  for (const bool connected : {true, false}) {
    // Saddle (d00 d11 - d10 d01) / (d00 + d11 - d10 - d01): -0.5 for (-2, 1), +0.5 for (-1, 2).
    const float inside = connected ? -2.0f : -1.0f;
    const float outside = connected ? 1.0f : 2.0f;
    SdfGrid grid = MakeGrid(2, 1.0f);
    for (int z = 0; z < 2; ++z) {
      for (int y = 0; y < 2; ++y) {
        for (int x = 0; x < 2; ++x) grid.values[grid.Index(x, y, z)] = x == y ? inside : outside;
      }
    }
    const auto mesh = ExtractMesh(grid);
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    ASSERT_EQ(mesh->faces.size(), 4u);  // two quads
    for (const Eigen::Vector3i& f : mesh->faces) {
      const Eigen::Vector3f c = (mesh->vertices[f[0]] + mesh->vertices[f[1]] + mesh->vertices[f[2]]) / 3.0f;
      // Separated: each quad cuts off an inside column (x == y), connected: an outside column.
      const float to_inside =
          std::min(Eigen::Vector2f(c.x(), c.y()).norm(), Eigen::Vector2f(c.x() - 1, c.y() - 1).norm());
      const float to_outside =
          std::min(Eigen::Vector2f(c.x() - 1, c.y()).norm(), Eigen::Vector2f(c.x(), c.y() - 1).norm());
      EXPECT_EQ(to_outside < to_inside, connected);
    }
  }
}

TEST(MarchingCubesTest, SkipsCellsWithUnobservedCorners) {
  auto grid = SampleSdfGrid(SphereBounds(), 0.04f, SphereSdf());
  ASSERT_TRUE(grid.ok()) << grid.status();
  const auto full = ExtractMesh(*grid);
  ASSERT_TRUE(full.ok()) << full.status();

  // A single unknown sample removes the cells around it only.
  SdfGrid one_hole = *grid;
  one_hole.values[one_hole.Index(15, 15, 28)] = kNaN;  // next to the sphere's top
  const auto holed = ExtractMesh(one_hole);
  ASSERT_TRUE(holed.ok()) << holed.status();
  EXPECT_LT(holed->faces.size(), full->faces.size());
  EXPECT_GT(holed->faces.size(), full->faces.size() - 64);
  EXPECT_GT(AnalyzeEdges(*holed).boundary_edges, 0);

  // Unknown half space x < 0: the mesh ends at the last fully known cells.
  SdfGrid half = *grid;
  for (int z = 0; z < half.dims.z(); ++z) {
    for (int y = 0; y < half.dims.y(); ++y) {
      for (int x = 0; x < half.dims.x(); ++x) {
        if (half.Position(x, y, z).x() < 0.0f) half.values[half.Index(x, y, z)] = kNaN;
      }
    }
  }
  const auto open = ExtractMesh(half);
  ASSERT_TRUE(open.ok()) << open.status();
  ASSERT_FALSE(open->faces.empty());
  for (const Eigen::Vector3f& v : open->vertices) EXPECT_GE(v.x(), 0.0f);
  const EdgeReport report = AnalyzeEdges(*open);
  EXPECT_GT(report.boundary_edges, 0);
  EXPECT_EQ(report.non_manifold_edges, 0);
  EXPECT_EQ(report.misoriented_edges, 0);
  EXPECT_LT(open->faces.size(), full->faces.size() / 2 + full->faces.size() / 10);

  SdfGrid unknown = *grid;
  unknown.values.assign(unknown.values.size(), kNaN);
  const auto empty = ExtractMesh(unknown);
  ASSERT_TRUE(empty.ok()) << empty.status();
  EXPECT_TRUE(empty->vertices.empty());
  EXPECT_TRUE(empty->faces.empty());
}

TEST(MarchingCubesTest, ChunkedExtractionEqualsDenseExtraction) {
  int64_t queried = 0;
  const SdfFunction bumpy = [&](const std::vector<Eigen::Vector3f>& points, std::vector<float>* sdf) {
    queried += static_cast<int64_t>(points.size());
    sdf->resize(points.size());
    for (size_t i = 0; i < points.size(); ++i) (*sdf)[i] = BumpySphere(points[i]);
    return absl::OkStatus();
  };
  const ColorFunction position_color = [](const std::vector<Eigen::Vector3f>& points,
                                          std::vector<Eigen::Vector3f>* rgb) {
    rgb->resize(points.size());
    for (size_t i = 0; i < points.size(); ++i) (*rgb)[i] = (points[i].array() + 0.6f) / 1.2f;
    return absl::OkStatus();
  };
  const Eigen::AlignedBox3f bounds(Eigen::Vector3f(-0.61f, -0.55f, -0.6f),
                                   Eigen::Vector3f(0.67f, 0.6f, 0.63f));
  const auto grid = SampleSdfGrid(bounds, 0.02f, bumpy);
  ASSERT_TRUE(grid.ok()) << grid.status();
  const auto dense = ExtractMesh(*grid);
  ASSERT_TRUE(dense.ok()) << dense.status();
  ASSERT_GT(dense->faces.size(), 1000u);

  for (const int chunk_voxels : {16, 7, 1000}) {
    ChunkedMeshingOptions options;
    options.voxel_size = 0.02f;
    options.chunk_voxels = chunk_voxels;
    options.max_points_per_query = 1000;
    queried = 0;
    const auto chunked = ExtractMeshChunked(bounds, bumpy, options, position_color);
    ASSERT_TRUE(chunked.ok()) << chunked.status();
    EXPECT_EQ(queried, grid->NumSamples()) << "each sample is evaluated exactly once";
    ASSERT_EQ(chunked->vertices.size(), dense->vertices.size()) << chunk_voxels;
    ASSERT_EQ(chunked->faces.size(), dense->faces.size()) << chunk_voxels;
    float max_difference = 0.0f;
    for (size_t i = 0; i < dense->vertices.size(); ++i) {
      max_difference =
          std::max(max_difference, (chunked->vertices[i] - dense->vertices[i]).cwiseAbs().maxCoeff());
    }
    EXPECT_LE(max_difference, 1e-6f);
    int different_faces = 0;
    for (size_t f = 0; f < dense->faces.size(); ++f) different_faces += chunked->faces[f] != dense->faces[f];
    EXPECT_EQ(different_faces, 0);

    ASSERT_TRUE(chunked->HasColors());
    for (size_t i = 0; i < chunked->vertices.size(); i += 97) {
      const Eigen::Vector3f expected = (chunked->vertices[i].array() + 0.6f) / 1.2f * 255.0f;
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(chunked->colors[i][c], expected[c], 0.51f);
    }
  }
}

TEST(MarchingCubesTest, ChunkedExtractionReportsCallbackErrors) {
  const Eigen::AlignedBox3f bounds = SphereBounds();
  ChunkedMeshingOptions options;
  options.voxel_size = 0.1f;
  const SdfFunction failing = [](const std::vector<Eigen::Vector3f>&, std::vector<float>*) {
    return absl::UnavailableError("field not ready");
  };
  const auto failed = ExtractMeshChunked(bounds, failing, options);
  EXPECT_EQ(failed.status(), absl::UnavailableError("field not ready"));

  const SdfFunction short_answer = [](const std::vector<Eigen::Vector3f>& points, std::vector<float>* sdf) {
    sdf->assign(points.size() - 1, 0.0f);
    return absl::OkStatus();
  };
  const auto wrong_size = ExtractMeshChunked(bounds, short_answer, options);
  EXPECT_EQ(wrong_size.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(wrong_size.status().message()), HasSubstr("values for"));

  const ColorFunction no_colors = [](const std::vector<Eigen::Vector3f>&, std::vector<Eigen::Vector3f>* rgb) {
    rgb->clear();
    return absl::OkStatus();
  };
  const auto no_color = ExtractMeshChunked(bounds, SphereSdf(), options, no_colors);
  EXPECT_EQ(no_color.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(MarchingCubesTest, RejectsInvalidInput) {
  ChunkedMeshingOptions options;
  options.chunk_voxels = 0;
  EXPECT_THAT(std::string(options.Validate().message()), HasSubstr("chunk_voxels"));
  options = {};
  options.voxel_size = -1.0f;
  EXPECT_THAT(std::string(options.Validate().message()), HasSubstr("voxel_size"));
  options = {};
  options.max_points_per_query = 0;
  EXPECT_THAT(std::string(options.Validate().message()), HasSubstr("max_points_per_query"));
  MarchingCubesOptions mc;
  mc.iso_level = kNaN;
  EXPECT_THAT(std::string(mc.Validate().message()), HasSubstr("iso_level"));

  SdfGrid grid = MakeGrid(3, 0.1f);
  grid.values.pop_back();
  EXPECT_THAT(std::string(ExtractMesh(grid).status().message()), HasSubstr("SdfGrid.values"));
  grid = MakeGrid(3, 0.0f);
  EXPECT_THAT(std::string(ExtractMesh(grid).status().message()), HasSubstr("SdfGrid.voxel_size"));

  const Eigen::AlignedBox3f empty_box;  // default-constructed boxes are empty
  EXPECT_FALSE(ExtractMeshChunked(empty_box, SphereSdf()).ok());
}

TEST(MarchingCubesTest, FlatGridsGiveEmptyMeshes) {
  SdfGrid grid;
  grid.dims = Eigen::Vector3i(5, 5, 1);
  grid.voxel_size = 0.1f;
  grid.values.assign(25, -1.0f);
  const auto mesh = ExtractMesh(grid);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_TRUE(mesh->faces.empty());
}

}  // namespace
}  // namespace hislam
