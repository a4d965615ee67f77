// Hash grid: level geometry, corner indices (range, dense layout, hash formula), interpolation consistency,
// gradients w.r.t. the points against finite differences, double backward to the table, the outside mask.
#include "common/mapping/hash_grid.h"

#include <gtest/gtest.h>
#include <torch/csrc/autograd/autograd.h>
#include <torch/types.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "common/mapping/hash_grid_kernels.h"
#include "tests/mapping/mapping_test_util.h"

namespace hislam {
namespace {

using testing_util::MappingDeviceTest;

TEST(HashGridResolutionsTest, GrowsGeometricallyFromBaseToFinestCell) {
  HashGridOptions options;  // 16 levels, base 16, 4 cm
  const std::vector<int64_t> r = HashGridResolutions(options, 8.0);
  ASSERT_EQ(r.size(), 16u);
  EXPECT_EQ(r.front(), 16);
  EXPECT_EQ(r.back(), 200);  // 8 m / 4 cm, not 201 from rounding
  const double growth = std::exp((std::log(200.0) - std::log(16.0)) / 15.0);
  for (size_t l = 1; l < r.size(); ++l) {
    EXPECT_GE(r[l], r[l - 1]);
    EXPECT_NEAR(static_cast<double>(r[l]), 16.0 * std::pow(growth, static_cast<double>(l)), 1.0)
        << "level " << l;
  }
}

TEST(HashGridResolutionsTest, SmallSceneKeepsBaseResolution) {
  HashGridOptions options;
  options.num_levels = 4;
  for (const int64_t r : HashGridResolutions(options, 0.2)) EXPECT_EQ(r, 16);  // 0.2 m / 4 cm = 5 < 16
}

TEST(HashGridOptionsTest, ValidateNamesTheField) {
  HashGridOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.finest_cell_size_m = 0.0;
  EXPECT_NE(options.Validate().message().find("finest_cell_size_m"), std::string::npos);
  options = HashGridOptions();
  options.log2_table_size = 40;
  EXPECT_NE(options.Validate().message().find("log2_table_size"), std::string::npos);
  AxisAlignedBox box;
  box.max.x() = box.min.x();
  EXPECT_FALSE(HashGrid::Create(HashGridOptions(), box).ok());
}

class HashGridTest : public MappingDeviceTest {
 protected:
  // A 1 m cube, levels from 4 to 40 cells, table 2^10: levels with (r + 1)^3 <= 1024 (r <= 9) are dense.
  HashGridOptions SmallOptions() const {
    HashGridOptions options;
    options.num_levels = 4;
    options.features_per_level = 2;
    options.log2_table_size = 10;
    options.base_resolution = 4;
    options.finest_cell_size_m = 1.0 / 40.0;
    return options;
  }
  torch::Tensor Resolutions(std::vector<int64_t> r) const {
    return torch::tensor(r, torch::kInt64).to(device());
  }
};

TEST_P(HashGridTest, CornerIndicesAreInRangeAndWeightsAreAPartitionOfUnity) {
  const int64_t table_size = 1024;
  const torch::Tensor res = Resolutions({4, 9, 10, 40, 333});
  const torch::Tensor u = torch::rand({500, 3}, Floats());
  const HashGridCorners c = HashGridCornerIndices(u, res, table_size);
  ASSERT_EQ(c.indices.sizes(), (std::vector<int64_t>{500, 5, 8}));
  EXPECT_EQ(c.indices.device().type(), device().type());
  EXPECT_GE(c.indices.min().item<int64_t>(), 0);
  EXPECT_LT(c.indices.max().item<int64_t>(), table_size);
  EXPECT_GE(c.weights.min().item<float>(), -1e-6f);
  EXPECT_LT((c.weights.sum(2) - 1).abs().max().item<float>(), 1e-5f);
  // Non-power-of-two tables use a remainder and stay in range too.
  const HashGridCorners odd = HashGridCornerIndices(u, res, 1000);
  EXPECT_LT(odd.indices.max().item<int64_t>(), 1000);
  // The upper boundary u = 1 is the last cell's far corner, not a new cell.
  const HashGridCorners edge = HashGridCornerIndices(torch::ones({1, 3}, Floats()), Resolutions({4}), 1024);
  EXPECT_NEAR(edge.weights[0][0][7].item<float>(), 1.0f, 1e-6f);
  EXPECT_EQ(edge.indices[0][0][7].item<int64_t>(), 4 + 5 * (4 + 5 * 4));
}

TEST_P(HashGridTest, DenseLevelsUseTheLatticeIndexAndFineLevelsTheSpatialHash) {
  const int64_t table_size = 1024;
  const int64_t dense_r = 9, hashed_r = 40;  // 10^3 = 1000 <= 1024 (dense); 41^3 > 1024 (hashed)
  // Points at vertex positions (strictly inside so the vertex is the lower corner, weight 1 on corner 0).
  std::vector<float> coords;
  std::vector<std::array<int64_t, 3>> dense_vertices, hashed_vertices;
  for (int64_t i = 0; i < 60; ++i) {
    const std::array<int64_t, 3> v = {i % 9, (i * 7) % 9, (i * 5 + 3) % 9};
    dense_vertices.push_back(v);
  }
  torch::Tensor u_dense = torch::empty({60, 3}, torch::kFloat32);
  for (int64_t i = 0; i < 60; ++i) {
    for (int a = 0; a < 3; ++a) u_dense[i][a] = static_cast<float>(dense_vertices[i][a]) / dense_r;
  }
  const HashGridCorners dense =
      HashGridCornerIndices(u_dense.to(device()), Resolutions({dense_r}), table_size);
  std::vector<int64_t> seen;
  for (int64_t i = 0; i < 60; ++i) {
    const auto& v = dense_vertices[i];
    EXPECT_EQ(dense.indices[i][0][0].item<int64_t>(), v[0] + 10 * (v[1] + 10 * v[2]));
    EXPECT_NEAR(dense.weights[i][0][0].item<float>(), 1.0f, 1e-5f);
    // Corner 1 is +x, corner 2 +y, corner 4 +z.
    EXPECT_EQ(dense.indices[i][0][1].item<int64_t>(), dense.indices[i][0][0].item<int64_t>() + 1);
    EXPECT_EQ(dense.indices[i][0][2].item<int64_t>(), dense.indices[i][0][0].item<int64_t>() + 10);
    EXPECT_EQ(dense.indices[i][0][4].item<int64_t>(), dense.indices[i][0][0].item<int64_t>() + 100);
  }
  // Hashed level: Instant-NGP's hash, computed here independently with unsigned arithmetic.
  torch::Tensor u_hashed = torch::empty({50, 3}, torch::kFloat32);
  for (int64_t i = 0; i < 50; ++i) {
    const std::array<int64_t, 3> v = {(i * 13) % 40, (i * 29 + 1) % 40, (i * 31 + 7) % 40};
    hashed_vertices.push_back(v);
    for (int a = 0; a < 3; ++a) u_hashed[i][a] = (static_cast<float>(v[a]) + 0.25f) / hashed_r;
  }
  const HashGridCorners hashed =
      HashGridCornerIndices(u_hashed.to(device()), Resolutions({hashed_r}), table_size);
  for (int64_t i = 0; i < 50; ++i) {
    for (int corner = 0; corner < 8; ++corner) {
      const uint64_t x = hashed_vertices[i][0] + (corner & 1),
                     y = hashed_vertices[i][1] + ((corner >> 1) & 1),
                     z = hashed_vertices[i][2] + ((corner >> 2) & 1);
      const uint64_t h = (x * 1u) ^ (y * 2654435761u) ^ (z * 805459861u);
      EXPECT_EQ(hashed.indices[i][0][corner].item<int64_t>(), static_cast<int64_t>(h % table_size));
    }
  }
}

TEST_P(HashGridTest, EncodingAtAVertexIsTheTableEntryAndContinuousAcrossFaces) {
  AxisAlignedBox box;  // unit cube at the origin
  auto grid = HashGrid::Create(SmallOptions(), box, device());
  ASSERT_TRUE(grid.ok()) << grid.status();
  const HashGrid& g = **grid;
  ASSERT_EQ(g.levels().size(), 4u);
  EXPECT_TRUE(g.levels().front().dense);
  EXPECT_FALSE(g.levels().back().dense);
  EXPECT_NE(g.Describe().find("hashed"), std::string::npos);
  {
    torch::NoGradGuard no_grad;
    g.table().uniform_(-1.0, 1.0);  // large values so that the comparisons mean something
  }
  const torch::Tensor table = g.table().detach();
  for (size_t l = 0; l < g.levels().size(); ++l) {
    const int64_t r = g.levels()[l].resolution;
    // Vertices (a, b, c) strictly below r on each axis.
    const torch::Tensor vertices = torch::randint(0, r, {20, 3}, torch::TensorOptions().dtype(torch::kInt64));
    const torch::Tensor points = (vertices.to(torch::kFloat32) / static_cast<float>(r)).to(device());
    const HashGridEncoding enc = g.Encode(points);
    // The vertex's row computed independently: lattice index on dense levels, Instant-NGP's hash otherwise.
    std::vector<int64_t> rows;
    for (int64_t i = 0; i < 20; ++i) {
      const uint64_t x = vertices[i][0].item<int64_t>(), y = vertices[i][1].item<int64_t>(),
                     z = vertices[i][2].item<int64_t>();
      const uint64_t side = r + 1;
      rows.push_back(
          g.levels()[l].dense
              ? static_cast<int64_t>(x + side * (y + side * z))
              : static_cast<int64_t>(((x * 1u) ^ (y * 2654435761u) ^ (z * 805459861u)) % g.table_size()));
    }
    const torch::Tensor expected = table[l].index_select(0, torch::tensor(rows).to(device()));
    const torch::Tensor actual = enc.features.narrow(1, 2 * l, 2);
    EXPECT_LT((actual - expected).abs().max().item<float>(), 1e-4f) << "level " << l;
  }
  // C0: just either side of a cell face of every level at once (x = 0.5 is a face of levels with even r).
  const torch::Tensor a = torch::tensor({{0.5f - 1e-5f, 0.31f, 0.77f}}, Floats());
  const torch::Tensor b = torch::tensor({{0.5f + 1e-5f, 0.31f, 0.77f}}, Floats());
  const torch::Tensor fa = g.Encode(a).features, fb = g.Encode(b).features;
  EXPECT_LT((fa - fb).abs().max().item<float>(), 5e-3f);
}

TEST_P(HashGridTest, GradientWithRespectToPointsMatchesFiniteDifferences) {
  // The free function in double precision so that central differences are accurate.
  const torch::Tensor res = Resolutions({4, 9, 17, 40});
  const torch::Tensor table = torch::rand({4, 1024, 2}, Doubles()) * 2 - 1;
  const torch::Tensor probe = torch::randn({4 * 2}, Doubles());
  auto f = [&](const torch::Tensor& u) { return (HashGridEncode(u, table, res) * probe).sum(1); };
  const torch::Tensor u = (torch::rand({40, 3}, Doubles()) * 0.9 + 0.05).requires_grad_(true);
  const torch::Tensor grad = torch::autograd::grad({f(u).sum()}, {u})[0];
  const double h = 1e-7;
  for (int axis = 0; axis < 3; ++axis) {
    torch::Tensor step = torch::zeros({1, 3}, Doubles());
    step[0][axis] = h;
    const torch::Tensor fd = (f(u.detach() + step) - f(u.detach() - step)) / (2 * h);
    const torch::Tensor err = (fd - grad.select(1, axis)).abs() / (1 + grad.select(1, axis).abs());
    // A probe within h of a cell face sees the one-sided derivatives mixed; allow one such point per axis.
    EXPECT_LE((err > 1e-5).sum().item<int64_t>(), 1) << "axis " << axis;
    EXPECT_LT(err.median().item<double>(), 1e-6) << "axis " << axis;
  }
}

TEST_P(HashGridTest, DoubleBackwardReachesTheTable) {
  // L(table) = sum(v * d f / d u) is linear in the table; its autograd gradient (a double backward) must
  // match finite differences of L w.r.t. table entries.
  const torch::Tensor res = Resolutions({4, 40});
  torch::Tensor table = (torch::rand({2, 256, 2}, Doubles()) * 2 - 1).requires_grad_(true);
  const torch::Tensor probe = torch::randn({4}, Doubles());
  const torch::Tensor u = torch::rand({30, 3}, Doubles()) * 0.9 + 0.05;
  const torch::Tensor v = torch::randn({30, 3}, Doubles());
  auto loss = [&](const torch::Tensor& t) {
    const torch::Tensor x = u.clone().requires_grad_(true);
    const torch::Tensor f = (HashGridEncode(x, t, res) * probe).sum();
    const torch::Tensor g =
        torch::autograd::grad({f}, {x}, {}, /*retain_graph=*/true, /*create_graph=*/true)[0];
    return (g * v).sum();
  };
  const torch::Tensor l = loss(table);
  const torch::Tensor table_grad = torch::autograd::grad({l}, {table})[0];
  EXPECT_GT(table_grad.abs().sum().item<double>(), 0.0);
  const torch::Tensor used = HashGridCornerIndices(u, res, 256).indices;
  int checked = 0;
  for (int64_t level = 0; level < 2; ++level) {
    for (int k = 0; k < 4; ++k) {
      const int64_t row = used[k][level][k % 8].item<int64_t>();
      for (int64_t feature = 0; feature < 2; ++feature) {
        torch::NoGradGuard no_grad;
        const double h = 1e-4;
        torch::Tensor plus = table.detach().clone(), minus = table.detach().clone();
        plus[level][row][feature] += h;
        minus[level][row][feature] -= h;
        torch::AutoGradMode enable(true);
        const double fd = (loss(plus) - loss(minus)).item<double>() / (2 * h);
        EXPECT_NEAR(table_grad[level][row][feature].item<double>(), fd, 1e-6 * (1 + std::abs(fd)));
        ++checked;
      }
    }
  }
  EXPECT_EQ(checked, 16);
}

// |a - b| within a tolerance relative to b's scale (the point gradients scale with N_l, their derivatives
// with N_l^2).
void ExpectClose(const torch::Tensor& a, const torch::Tensor& b, const char* what) {
  ASSERT_TRUE(a.defined() && b.defined()) << what;
  ASSERT_EQ(a.sizes(), b.sizes()) << what;
  const double scale = b.abs().max().item<double>();
  const double difference = (a - b).abs().max().item<double>();
  EXPECT_LE(difference, 2e-5 * scale + 1e-6)
      << what << ": max difference " << difference << " at scale " << scale;
  EXPECT_GT(scale, 0.0) << what << " is all zero: the comparison would prove nothing";
}

TEST_P(HashGridTest, FusedEncodingMatchesTheTensorCodeUpToTheDoubleBackward) {
  // On the CPU the kernels' arithmetic runs through its host loops, on CUDA through the kernels. Levels: two
  // dense ones (with spare rows for vertices off the lattice) and two hashed; points beyond the unit cube (a
  // grown box) and on its faces.
  if (GetParam() == torch::kCUDA && !HashGridKernelsBuilt()) GTEST_SKIP() << "no CUDA kernels in this build";
  const std::vector<int64_t> levels = {4, 9, 23, 40};
  const torch::Tensor res = Resolutions(levels);
  const torch::Tensor table = (torch::rand({4, 1024, 2}, Floats()) * 2 - 1).requires_grad_(true);
  torch::Tensor u = torch::rand({300, 3}, Floats()) * 1.6 - 0.3;
  u = torch::cat(
      {u, torch::tensor({{1.0f, 1.0f, 1.0f}, {0.0f, 0.5f, 1.0f}, {0.25f, 0.75f, 0.5f}}, Floats())});
  const torch::Tensor probe = torch::randn({u.size(0), 8}, Floats()).requires_grad_(true);
  const torch::Tensor v = torch::randn({u.size(0), 3}, Floats());
  const torch::Tensor w = torch::randn({4, 1024, 2}, Floats());

  struct Result {
    torch::Tensor features, point_gradient, table_gradient, second_table, second_points, second_probe;
  };
  auto evaluate = [&](bool fused) {
    Result r;
    const torch::Tensor x = u.clone().requires_grad_(true);
    r.features = fused ? FusedHashGridEncode(x, table, levels) : HashGridEncode(x, table, res);
    const torch::Tensor first = (r.features * probe).sum();
    const std::vector<torch::Tensor> g =
        torch::autograd::grad({first}, {x, table}, {}, /*retain_graph=*/true, /*create_graph=*/true);
    r.point_gradient = g[0];
    r.table_gradient = g[1];
    // A loss on the point gradient, as the normal loss, and on the table gradient: reaches the table, the
    // points and the incoming gradient (through the probe).
    const torch::Tensor second = (g[0] * v).sum() + 0.01 * (g[0] * g[0]).sum() + (g[1] * w).sum();
    const std::vector<torch::Tensor> h = torch::autograd::grad({second}, {table, x, probe});
    r.second_table = h[0];
    r.second_points = h[1];
    r.second_probe = h[2];
    return r;
  };
  const Result reference = evaluate(false), fused = evaluate(true);
  ExpectClose(fused.features, reference.features, "features");
  ExpectClose(fused.point_gradient, reference.point_gradient, "d features / d points");
  ExpectClose(fused.table_gradient, reference.table_gradient, "d features / d table");
  ExpectClose(fused.second_table, reference.second_table, "double backward to the table");
  ExpectClose(fused.second_points, reference.second_points, "double backward to the points");
  ExpectClose(fused.second_probe, reference.second_probe, "double backward to the incoming gradient");
}

TEST_P(HashGridTest, ModuleEncodesThroughTheFusedPathWhenAsked) {
  if (GetParam() == torch::kCUDA && !HashGridKernelsBuilt()) GTEST_SKIP() << "no CUDA kernels in this build";
  HashGridOptions options = SmallOptions();
  options.cuda_kernels = true;
  options.fused_arithmetic_on_cpu = true;
  AxisAlignedBox box;
  box.min = Eigen::Vector3d(-1.0, 0.0, 2.0);
  box.max = Eigen::Vector3d(0.0, 0.5, 2.5);
  auto grid = HashGrid::Create(options, box, device());
  ASSERT_TRUE(grid.ok()) << grid.status();
  EXPECT_TRUE(FusedHashGridApplies(torch::zeros({1, 3}, Floats()), (*grid)->table(), options));
  options.cuda_kernels = false;
  options.fused_arithmetic_on_cpu = false;
  EXPECT_FALSE(FusedHashGridApplies(torch::zeros({1, 3}, Floats()), (*grid)->table(), options));
  {
    torch::NoGradGuard no_grad;
    (*grid)->table().uniform_(-1.0, 1.0);
  }
  const torch::Tensor points = torch::rand({50, 3}, Floats()) * torch::tensor({1.0f, 0.5f, 0.5f}, Floats()) +
                               torch::tensor({-1.0f, 0.0f, 2.0f}, Floats());
  const torch::Tensor u = (*grid)->Normalize(points);
  const torch::Tensor resolutions = Resolutions([&] {
    std::vector<int64_t> r;
    for (const HashGridLevel& level : (*grid)->levels()) r.push_back(level.resolution);
    return r;
  }());
  ExpectClose((*grid)->EncodeNormalized(u), HashGridEncode(u, (*grid)->table(), resolutions), "module");
}

TEST_P(HashGridTest, ModuleGradientIsTheUnitGradientOverTheExtentAndReachesTheParameter) {
  AxisAlignedBox box;
  box.min = Eigen::Vector3d(-1.0, 0.0, 2.0);
  box.max = Eigen::Vector3d(1.0, 1.0, 3.0);  // largest extent 2 m
  auto grid = HashGrid::Create(SmallOptions(), box, device());
  ASSERT_TRUE(grid.ok()) << grid.status();
  {
    torch::NoGradGuard no_grad;
    (*grid)->table().uniform_(-1.0, 1.0);
  }
  const torch::Tensor x =
      torch::tensor({{0.1f, 0.4f, 2.3f}, {-0.7f, 0.9f, 2.8f}}, Floats()).requires_grad_(true);
  const torch::Tensor f = (*grid)->Encode(x).features.sum();
  const torch::Tensor gx = torch::autograd::grad({f}, {x}, {}, true)[0];
  const torch::Tensor u = (*grid)->Normalize(x.detach()).requires_grad_(true);
  const torch::Tensor gu = torch::autograd::grad({(*grid)->EncodeNormalized(u).sum()}, {u})[0];
  EXPECT_LT((gx - gu / 2.0).abs().max().item<float>(), 1e-4f);
  f.backward();
  ASSERT_TRUE((*grid)->table().grad().defined());
  EXPECT_GT((*grid)->table().grad().abs().sum().item<float>(), 0.0f);
  EXPECT_EQ((*grid)->parameters().size(), 1u);
}

TEST_P(HashGridTest, OutsidePointsAreClampedAndMasked) {
  AxisAlignedBox box;
  box.min = Eigen::Vector3d(-1.0, 0.0, 0.0);
  box.max = Eigen::Vector3d(1.0, 2.0, 0.5);
  auto grid = HashGrid::Create(SmallOptions(), box, device());
  ASSERT_TRUE(grid.ok()) << grid.status();
  {
    torch::NoGradGuard no_grad;
    (*grid)->table().uniform_(-1.0, 1.0);
  }
  const torch::Tensor points = torch::tensor({{0.0f, 1.0f, 0.25f},
                                              {-1.0f, 0.0f, 0.0f},
                                              {1.0f, 2.0f, 0.5f},
                                              {1.5f, 1.0f, 0.25f},
                                              {0.0f, -3.0f, 0.9f}},
                                             Floats());
  const HashGridEncoding enc = (*grid)->Encode(points);
  const std::vector<bool> expected_inside = {true, true, true, false, false};
  for (int i = 0; i < 5; ++i) EXPECT_EQ(enc.inside[i].item<bool>(), expected_inside[i]) << i;
  const torch::Tensor clamped = torch::tensor({{1.0f, 1.0f, 0.25f}, {0.0f, 0.0f, 0.5f}}, Floats());
  const HashGridEncoding ref = (*grid)->Encode(clamped);
  EXPECT_LT((enc.features.narrow(0, 3, 2) - ref.features).abs().max().item<float>(), 1e-6f);
  // The short axes use only part of the unit cube: z in [0, 0.5 m] maps to [0, 0.25].
  const torch::Tensor u = (*grid)->Normalize(points);
  EXPECT_NEAR(u[2][2].item<float>(), 0.25f, 1e-6f);
  EXPECT_NEAR(u[4][1].item<float>(), 0.0f, 1e-6f);
}

TEST_P(HashGridTest, GrowingTheBoxKeepsTheEncodingAndAddsCellsOfTheSameSize) {
  AxisAlignedBox box;
  box.min = Eigen::Vector3d(0.0, 0.0, 0.0);
  box.max = Eigen::Vector3d(1.0, 1.0, 0.5);
  auto grid = HashGrid::Create(SmallOptions(), box, device());
  ASSERT_TRUE(grid.ok()) << grid.status();
  {
    torch::NoGradGuard no_grad;
    (*grid)->table().uniform_(-1.0, 1.0);
  }
  const torch::Tensor old_points =
      torch::tensor({{0.1f, 0.2f, 0.3f}, {0.9f, 0.5f, 0.45f}, {1.0f, 1.0f, 0.5f}}, Floats());
  const torch::Tensor beyond = torch::tensor({{1.6f, -0.4f, 0.9f}, {-0.7f, 0.3f, 0.2f}}, Floats());
  const HashGridEncoding before = (*grid)->Encode(old_points);
  const HashGridEncoding clamped_before = (*grid)->Encode(beyond);
  EXPECT_FALSE(clamped_before.inside.any().item<bool>());

  AxisAlignedBox grown;
  grown.min = Eigen::Vector3d(-1.0, -0.5, 0.0);
  grown.max = Eigen::Vector3d(2.0, 1.0, 1.0);
  ASSERT_TRUE((*grid)->GrowBox(grown).ok());
  EXPECT_EQ((*grid)->box().min.x(), -1.0);
  EXPECT_DOUBLE_EQ((*grid)->max_extent_m(), 1.0);  // the normalisation stays that of the first box
  const HashGridEncoding after = (*grid)->Encode(old_points);
  EXPECT_TRUE(after.inside.all().item<bool>());
  EXPECT_TRUE(torch::equal(before.features, after.features));
  // The new region is inside, encoded by its own cells (not the clamped border's), finite.
  const HashGridEncoding added = (*grid)->Encode(beyond);
  EXPECT_TRUE(added.inside.all().item<bool>());
  EXPECT_TRUE(torch::isfinite(added.features).all().item<bool>());
  EXPECT_GT((added.features - clamped_before.features).abs().max().item<float>(), 1e-3f);
  // Continuous across the old box's face x = 1 (a dense level's lattice ends there and its vertices beyond
  // are hashed, so only the interpolation weights decide continuity) and across the next cell face of the
  // coarsest level, x = 1 + 1 / N_0 = 1.25 (the first cell wholly beyond the lattice).
  for (const float face : {1.0f, 1.25f}) {
    const torch::Tensor across =
        torch::tensor({{face - 1e-4f, 0.3f, 0.2f}, {face + 1e-4f, 0.3f, 0.2f}}, Floats());
    const torch::Tensor f = (*grid)->Encode(across).features;
    EXPECT_LT((f[0] - f[1]).abs().max().item<float>(), 0.05f) << "x = " << face;
  }
  // A dense level's vertices off the lattice use the rows the lattice leaves free.
  const HashGridCorners off = HashGridCornerIndices(torch::tensor({{1.3f, 0.5f, 0.5f}}, Floats()),
                                                    Resolutions({4}), (*grid)->table_size());
  const torch::Tensor rows = off.indices.reshape({-1});
  // (x = 1.3 lies between vertices 5 and 6, both off the 5^3 lattice of resolution 4.)
  EXPECT_TRUE((rows >= 125).all().item<bool>()) << rows;
  EXPECT_TRUE((rows < (*grid)->table_size()).all().item<bool>());
  // Only growth is accepted.
  EXPECT_EQ((*grid)->GrowBox(box).code(), absl::StatusCode::kInvalidArgument);
  AxisAlignedBox invalid = grown;
  invalid.max.x() = std::nan("");
  EXPECT_EQ((*grid)->GrowBox(invalid).code(), absl::StatusCode::kInvalidArgument);
}

HISLAM_INSTANTIATE_DEVICE_TESTS(HashGridTest);

}  // namespace
}  // namespace hislam
