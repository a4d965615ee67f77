#include "tests/test_util/scratch_dir.h"
#include "common/eval/mesh_metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>

#include "common/core/parallel.h"
#include "common/core/timer.h"
#include "common/eval/point_kdtree.h"
#include "common/eval/surface_sampling.h"
#include "common/io/ply_io.h"

namespace hislam {
namespace {

// Axis-aligned cube with the given half side, 12 outward-facing triangles.
TriangleMesh Cube(double half, const Eigen::Vector3d& center = Eigen::Vector3d::Zero()) {
  TriangleMesh mesh;
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d corner((i & 1) ? half : -half, (i & 2) ? half : -half, (i & 4) ? half : -half);
    mesh.vertices.push_back((center + corner).cast<float>());
  }
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    mesh.faces.emplace_back(q[0], q[1], q[2]);
    mesh.faces.emplace_back(q[0], q[2], q[3]);
  }
  return mesh;
}

// Unit square [0,1]^2 at height z, two triangles.
TriangleMesh Square(float z) {
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, z}, {1, 0, z}, {1, 1, z}, {0, 1, z}};
  mesh.faces = {{0, 1, 2}, {0, 2, 3}};
  return mesh;
}

// UV sphere with 2 * slices * (stacks - 1) triangles.
TriangleMesh Sphere(double radius, int stacks, int slices) {
  TriangleMesh mesh;
  mesh.vertices.emplace_back(0.f, 0.f, static_cast<float>(radius));
  for (int i = 1; i < stacks; ++i) {
    const double theta = M_PI * i / stacks;
    for (int j = 0; j < slices; ++j) {
      const double phi = 2 * M_PI * j / slices;
      mesh.vertices.emplace_back(radius * std::sin(theta) * std::cos(phi),
                                 radius * std::sin(theta) * std::sin(phi), radius * std::cos(theta));
    }
  }
  mesh.vertices.emplace_back(0.f, 0.f, static_cast<float>(-radius));
  const int south = static_cast<int>(mesh.vertices.size()) - 1;
  auto ring = [&](int i, int j) { return 1 + (i - 1) * slices + (j % slices); };
  for (int j = 0; j < slices; ++j) mesh.faces.emplace_back(0, ring(1, j), ring(1, j + 1));
  for (int i = 1; i + 1 < stacks; ++i) {
    for (int j = 0; j < slices; ++j) {
      mesh.faces.emplace_back(ring(i, j), ring(i + 1, j), ring(i + 1, j + 1));
      mesh.faces.emplace_back(ring(i, j), ring(i + 1, j + 1), ring(i, j + 1));
    }
  }
  for (int j = 0; j < slices; ++j)
    mesh.faces.emplace_back(south, ring(stacks - 1, j + 1), ring(stacks - 1, j));
  return mesh;
}

std::string TempPath(const std::string& name) {
  const std::filesystem::path dir = hislam::testing::ScratchDir("hislam_eval_mesh_test");
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}

TEST(SurfaceSamplingTest, PutsEveryPointOnTheSurface) {
  SurfaceSamplingOptions options;
  options.num_samples = 20000;
  const absl::StatusOr<std::vector<Eigen::Vector3d>> samples = SampleSurface(Cube(0.5), options);
  ASSERT_TRUE(samples.ok()) << samples.status();
  ASSERT_EQ(samples->size(), 20000u);
  for (const Eigen::Vector3d& p : *samples) {
    ASSERT_NEAR(p.cwiseAbs().maxCoeff(), 0.5, 1e-12);
  }
}

TEST(SurfaceSamplingTest, IsDeterministicPerSeedAndStreamAndThreadCount) {
  SurfaceSamplingOptions options;
  options.num_samples = 50000;
  options.seed = 42;
  const TriangleMesh mesh = Sphere(1.0, 20, 20);
  setenv("HISLAM_NUM_THREADS", "1", 1);
  const auto one_thread = SampleSurface(mesh, options);
  setenv("HISLAM_NUM_THREADS", "3", 1);
  const auto three_threads = SampleSurface(mesh, options);
  unsetenv("HISLAM_NUM_THREADS");
  ASSERT_TRUE(one_thread.ok() && three_threads.ok());
  EXPECT_EQ(*one_thread, *three_threads);
  options.seed = 43;
  const auto other_seed = SampleSurface(mesh, options);
  options.seed = 42;
  options.stream = 1;
  const auto other_stream = SampleSurface(mesh, options);
  ASSERT_TRUE(other_seed.ok() && other_stream.ok());
  EXPECT_NE((*other_seed)[0], (*one_thread)[0]);
  EXPECT_NE((*other_stream)[0], (*one_thread)[0]);
}

TEST(SurfaceSamplingTest, ChoosesTrianglesByArea) {
  // Triangle A (area 0.5) at z = 0, triangle B (area 1.5) at z = 1: a quarter of the samples on A.
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {3, 0, 1}, {0, 1, 1}};
  mesh.faces = {{0, 1, 2}, {3, 4, 5}};
  SurfaceSamplingOptions options;
  options.num_samples = 100000;
  const auto samples = SampleSurface(mesh, options);
  ASSERT_TRUE(samples.ok()) << samples.status();
  int64_t on_a = 0, in_corner = 0;
  Eigen::Vector2d centroid_a = Eigen::Vector2d::Zero();
  for (const Eigen::Vector3d& p : *samples) {
    if (p.z() == 0.0) {
      ++on_a;
      centroid_a += p.head<2>();
      if (p.x() + p.y() < 0.5) ++in_corner;  // a quarter of triangle A's area
    }
  }
  // Binomial standard deviations: sqrt(0.25 * 0.75 / 1e5) = 0.0014 and sqrt(0.25 * 0.75 / 25000) = 0.0027.
  EXPECT_NEAR(static_cast<double>(on_a) / 100000, 0.25, 0.006);
  EXPECT_NEAR(static_cast<double>(in_corner) / on_a, 0.25, 0.012);
  centroid_a /= static_cast<double>(on_a);
  // The centroid of a uniform sample approaches (1/3, 1/3); std of each coordinate 0.236 / sqrt(25000).
  EXPECT_NEAR(centroid_a.x(), 1.0 / 3.0, 0.006);
  EXPECT_NEAR(centroid_a.y(), 1.0 / 3.0, 0.006);
}

TEST(SurfaceSamplingTest, NeverSamplesZeroAreaFaces) {
  TriangleMesh mesh = Square(0.f);
  mesh.vertices.emplace_back(100.f, 100.f, 100.f);
  mesh.faces.insert(mesh.faces.begin(), Eigen::Vector3i(4, 4, 4));  // degenerate, first
  mesh.faces.emplace_back(4, 4, 4);                                 // degenerate, last
  SurfaceSamplingOptions options;
  options.num_samples = 20000;
  const auto samples = SampleSurface(mesh, options);
  ASSERT_TRUE(samples.ok()) << samples.status();
  for (const Eigen::Vector3d& p : *samples) ASSERT_LT(p.norm(), 2.0);
}

TEST(SurfaceSamplingTest, RejectsBadMeshes) {
  SurfaceSamplingOptions options;
  TriangleMesh empty;
  EXPECT_FALSE(SampleSurface(empty, options, "est").ok());
  TriangleMesh points = Cube(0.5);
  points.faces.clear();
  const auto no_faces = SampleSurface(points, options, "est");
  ASSERT_FALSE(no_faces.ok());
  EXPECT_NE(std::string(no_faces.status().message()).find("est: mesh has no faces"), std::string::npos);
  TriangleMesh flat;
  flat.vertices = {{1, 1, 1}, {1, 1, 1}, {1, 1, 1}};
  flat.faces = {{0, 1, 2}};
  EXPECT_FALSE(SampleSurface(flat, options).ok());
  TriangleMesh bad_index = Cube(0.5);
  bad_index.faces[3][1] = 8;
  EXPECT_FALSE(SampleSurface(bad_index, options).ok());
  TriangleMesh nan_vertex = Cube(0.5);
  nan_vertex.vertices[2].x() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_FALSE(SampleSurface(nan_vertex, options).ok());
  options.num_samples = 0;
  EXPECT_FALSE(SampleSurface(Cube(0.5), options).ok());
}

TEST(SurfaceSamplingTest, ComputesAreaAfterTransform) {
  Eigen::Matrix4d scale2 = Eigen::Matrix4d::Identity();
  scale2.topLeftCorner<3, 3>() *= 2.0;
  EXPECT_NEAR(*SurfaceArea(Cube(0.5)), 6.0, 1e-9);
  EXPECT_NEAR(*SurfaceArea(Cube(0.5), scale2), 24.0, 1e-9);
}

TEST(PointKdTreeTest, MatchesBruteForceNearestNeighbours) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::Vector3d> points(3000), queries(700);
  for (auto& p : points) p = Eigen::Vector3d(u(rng), u(rng), 0.1 * u(rng));
  for (auto& q : queries) q = Eigen::Vector3d(1.5 * u(rng), 1.5 * u(rng), u(rng));
  const PointKdTree tree(points);
  const std::vector<double> distances = tree.NearestDistances(queries);
  for (size_t i = 0; i < queries.size(); ++i) {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& p : points) best = std::min(best, (p - queries[i]).norm());
    ASSERT_NEAR(distances[i], best, 1e-12) << i;
  }
  EXPECT_TRUE(std::isinf(PointKdTree({}).NearestDistance(Eigen::Vector3d::Zero())));
}

TEST(MeshMetricsTest, ComputesPointSetMetricsByHand) {
  // Estimate {0, 0.03, 1} on the x axis vs ground truth {0, 0.1}: distances est->gt 0, 0.03, 0.9 and
  // gt->est 0, 0.07. Threshold 0.05: precision 2/3, recall 1/2, F = 2 (2/3)(1/2) / (7/6) = 4/7.
  const std::vector<Eigen::Vector3d> est = {{0, 0, 0}, {0.03, 0, 0}, {1, 0, 0}};
  const std::vector<Eigen::Vector3d> gt = {{0, 0, 0}, {0.1, 0, 0}};
  const absl::StatusOr<MeshMetrics> m = ComputePointSetMetrics(est, gt, 0.05);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_NEAR(m->accuracy_cm, 100.0 * 0.93 / 3.0, 1e-9);
  EXPECT_NEAR(m->completion_cm, 100.0 * 0.07 / 2.0, 1e-9);
  EXPECT_NEAR(m->completion_ratio_pct, 50.0, 1e-9);
  EXPECT_NEAR(m->precision_pct, 200.0 / 3.0, 1e-9);
  EXPECT_NEAR(m->recall_pct, 50.0, 1e-9);
  EXPECT_NEAR(m->fscore_pct, 400.0 / 7.0, 1e-9);
  EXPECT_FALSE(ComputePointSetMetrics({}, gt, 0.05).ok());
  EXPECT_FALSE(ComputePointSetMetrics(est, gt, 0.0).ok());
}

TEST(MeshMetricsTest, GivesOnlySamplingNoiseForIdenticalMeshes) {
  // Two independent uniform samples of 200k points on the 6 m^2 cube: the mean nearest-neighbour distance of
  // a planar Poisson process of density rho is 1 / (2 sqrt(rho)) = 0.274 cm here.
  const absl::StatusOr<MeshMetrics> m = EvaluateMesh(Cube(0.5), Cube(0.5));
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_GT(m->accuracy_cm, 0.2);
  EXPECT_LT(m->accuracy_cm, 0.35);
  EXPECT_GT(m->completion_cm, 0.2);
  EXPECT_LT(m->completion_cm, 0.35);
  EXPECT_NEAR(m->completion_ratio_pct, 100.0, 1e-9);
  EXPECT_NEAR(m->fscore_pct, 100.0, 1e-9);
  EXPECT_EQ(m->estimate_samples, 200000);
}

TEST(MeshMetricsTest, MeasuresAPlaneShiftedAlongItsNormal) {
  // Every distance is sqrt(0.01^2 + r^2) >= 1 cm, with r the in-plane gap to the nearest sample:
  // E[r^2] = 1 / (pi rho) = 1.6e-6 m^2 for 200k samples per m^2, so the mean is about 1.008 cm.
  const absl::StatusOr<MeshMetrics> m = EvaluateMesh(Square(0.01f), Square(0.f));
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_GE(m->accuracy_cm, 0.9999);
  EXPECT_LT(m->accuracy_cm, 1.03);
  EXPECT_GE(m->completion_cm, 0.9999);
  EXPECT_LT(m->completion_cm, 1.03);
  EXPECT_NEAR(m->fscore_pct, 100.0, 1e-9);
  MeshMetricsOptions tight;
  tight.threshold_m = 0.009;  // below the 1 cm gap: nothing is within it
  const absl::StatusOr<MeshMetrics> t = EvaluateMesh(Square(0.01f), Square(0.f), tight);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->completion_ratio_pct, 0.0);
  EXPECT_EQ(t->precision_pct, 0.0);
  EXPECT_EQ(t->fscore_pct, 0.0);
}

TEST(MeshMetricsTest, MeasuresACubeOffsetByOneCentimetreAlongItsNormals) {
  // Every face moved out by 1 cm (half side 0.51): all distances are >= 1 cm (points of one cube are at least
  // 1 cm from the other's surface); rims and corners add at most (sqrt(3) - 1) cm on ~4% of the outer area,
  // and sampling noise ~ E[r^2] / (2 d) = 0.05 cm.
  const absl::StatusOr<MeshMetrics> m = EvaluateMesh(Cube(0.51), Cube(0.5));
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_GE(m->accuracy_cm, 0.9999);
  EXPECT_LT(m->accuracy_cm, 1.15);
  EXPECT_GE(m->completion_cm, 0.9999);
  EXPECT_LT(m->completion_cm, 1.15);
  EXPECT_NEAR(m->completion_ratio_pct, 100.0, 1e-9);
}

TEST(MeshMetricsTest, GivesZeroRatiosForDisjointMeshes) {
  const absl::StatusOr<MeshMetrics> m = EvaluateMesh(Cube(0.5, {10, 0, 0}), Cube(0.5));
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->completion_ratio_pct, 0.0);
  EXPECT_EQ(m->precision_pct, 0.0);
  EXPECT_EQ(m->recall_pct, 0.0);
  EXPECT_EQ(m->fscore_pct, 0.0);
  EXPECT_GE(m->accuracy_cm, 900.0);
  EXPECT_GE(m->completion_cm, 900.0);
}

TEST(MeshMetricsTest, AppliesTheEstimateTransform) {
  const TriangleMesh moved = Cube(0.5, {1, 2, 3});
  MeshMetricsOptions options;
  options.num_samples = 50000;
  const absl::StatusOr<MeshMetrics> raw = EvaluateMesh(moved, Cube(0.5), options);
  options.estimate_transform.topRightCorner<3, 1>() = Eigen::Vector3d(-1, -2, -3);
  const absl::StatusOr<MeshMetrics> aligned = EvaluateMesh(moved, Cube(0.5), options);
  ASSERT_TRUE(raw.ok() && aligned.ok());
  EXPECT_GT(raw->accuracy_cm, 50.0);
  EXPECT_LT(aligned->accuracy_cm, 0.7);  // noise at 50k samples: 0.55 cm expected
  EXPECT_NEAR(aligned->fscore_pct, 100.0, 1e-9);
}

TEST(MeshMetricsTest, RejectsInvalidInput) {
  MeshMetricsOptions options;
  EXPECT_FALSE(EvaluateMesh(TriangleMesh(), Cube(0.5), options).ok());
  const auto no_gt = EvaluateMesh(Cube(0.5), TriangleMesh(), options);
  ASSERT_FALSE(no_gt.ok());
  EXPECT_NE(std::string(no_gt.status().message()).find("ground truth"), std::string::npos);
  options.threshold_m = -1;
  EXPECT_FALSE(EvaluateMesh(Cube(0.5), Cube(0.5), options).ok());
  options = MeshMetricsOptions();
  options.num_samples = 0;
  EXPECT_FALSE(EvaluateMesh(Cube(0.5), Cube(0.5), options).ok());
}

TEST(MeshMetricsTest, ScoresPointCloudsByTheirOwnPoints) {
  // A cloud of points on the cube pushed 2 cm outwards along +z only: accuracy measures the cloud's own
  // points, so it is the mean distance of those points to the cube's samples (about 2 cm for the top face).
  TriangleMesh cloud;
  for (int i = 0; i <= 40; ++i) {
    for (int j = 0; j <= 40; ++j) cloud.vertices.emplace_back(-0.5f + i / 40.f, -0.5f + j / 40.f, 0.52f);
  }
  MeshMetricsOptions options;
  options.num_samples = 50000;
  const auto m = EvaluateMesh(cloud, Cube(0.5), options);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->estimate_samples, static_cast<int64_t>(cloud.vertices.size()));
  EXPECT_GT(m->accuracy_cm, 1.9);
  EXPECT_LT(m->accuracy_cm, 2.3);
  EXPECT_LT(m->completion_ratio_pct, 25.0);  // only the top face (1/6 of the area) is near the cloud
  TriangleMesh no_points;
  EXPECT_FALSE(EvaluateMesh(no_points, Cube(0.5), options).ok());
}

TEST(MeshMetricsTest, EvaluatesPlyFiles) {
  const std::string est = TempPath("est_cube.ply"), gt = TempPath("gt_cube.ply");
  ASSERT_TRUE(WritePly(est, Cube(0.51)).ok());
  ASSERT_TRUE(WritePly(gt, Cube(0.5)).ok());
  MeshMetricsOptions options;
  options.num_samples = 50000;
  const absl::StatusOr<MeshMetrics> m = EvaluateMeshFiles(est, gt, options);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_GE(m->accuracy_cm, 0.999);
  EXPECT_LT(m->accuracy_cm, 1.3);
  const absl::StatusOr<MeshMetrics> missing = EvaluateMeshFiles(TempPath("missing.ply"), gt, options);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(std::string(missing.status().message()).find("missing.ply"), std::string::npos);
}

TEST(MeshMetricsTest, ReadsTransformFiles) {
  const std::string good = TempPath("transform.txt");
  std::ofstream(good) << "# gt_from_estimate\n1 0 0 0.5\n0 1 0 -1\n0,0,1,2\n0 0 0 1\n";
  const absl::StatusOr<Eigen::Matrix4d> t = ReadTransformFile(good);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ((*t)(0, 3), 0.5);
  EXPECT_EQ((*t)(1, 3), -1.0);
  EXPECT_EQ((*t)(2, 3), 2.0);
  EXPECT_EQ((*t)(2, 2), 1.0);

  const std::string short_file = TempPath("short.txt");
  std::ofstream(short_file) << "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0\n";
  EXPECT_FALSE(ReadTransformFile(short_file).ok());
  const std::string bad_token = TempPath("bad_token.txt");
  std::ofstream(bad_token) << "1 0 0 0\n0 1 x 0\n0 0 1 0\n0 0 0 1\n";
  const auto bad = ReadTransformFile(bad_token);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(std::string(bad.status().message()).find("bad_token.txt:2"), std::string::npos);
  const std::string projective = TempPath("projective.txt");
  std::ofstream(projective) << "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n";
  EXPECT_FALSE(ReadTransformFile(projective).ok());
  EXPECT_FALSE(ReadTransformFile(TempPath("none.txt")).ok());
}

TEST(MeshMetricsTest, EvaluatesProtocolSizedMeshes) {
  // Two ~100k-triangle spheres 1 cm apart in radius, 200k samples each (the protocol's size). The expected
  // accuracy is about 1 cm + E[r^2] / (2 cm) = 1.1 cm (r: in-surface gap, E[r^2] = 1 / (pi rho), rho = 200k /
  // 4 pi).
  const TriangleMesh est = Sphere(1.01, 224, 224);
  const TriangleMesh gt = Sphere(1.0, 224, 224);
  ASSERT_GT(est.faces.size(), 99000u);
  const Timer timer;
  const absl::StatusOr<MeshMetrics> m = EvaluateMesh(est, gt);
  const double seconds = timer.ElapsedSeconds();
  ASSERT_TRUE(m.ok()) << m.status();
  std::printf("mesh metrics: %zu + %zu triangles, 200k + 200k samples: %.3f s (%d threads)\n",
              est.faces.size(), gt.faces.size(), seconds, NumWorkerThreads());
  RecordProperty("seconds", std::to_string(seconds));
  EXPECT_GT(m->accuracy_cm, 0.99);
  EXPECT_LT(m->accuracy_cm, 1.25);
  EXPECT_GT(m->completion_cm, 0.99);
  EXPECT_LT(m->completion_cm, 1.25);
  EXPECT_NEAR(m->fscore_pct, 100.0, 1e-9);
}

}  // namespace
}  // namespace hislam
