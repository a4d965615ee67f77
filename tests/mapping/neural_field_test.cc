// SDF / colour networks and the neural field: shapes, initial state, outside handling, chunked queries,
// normals with double backward, and fitting an analytic sphere SDF.
#include "common/mapping/neural_field.h"

#include <gtest/gtest.h>
#include <torch/optim/adam.h>
#include <torch/types.h>

#include <cmath>
#include <vector>

#include "tests/mapping/mapping_test_util.h"

namespace hislam {
namespace {

using testing_util::MappingDeviceTest;

using testing_util::UnitBox;

// A field small enough to train on two CPU cores in a few seconds.
NeuralFieldOptions SmallFieldOptions() {
  NeuralFieldOptions options;
  options.hash_grid.num_levels = 8;
  options.hash_grid.log2_table_size = 12;
  options.hash_grid.base_resolution = 4;
  options.hash_grid.finest_cell_size_m = 0.025;
  options.positional_encoding.num_frequencies = 4;
  return options;
}

class NeuralFieldTest : public MappingDeviceTest {};

TEST(SdfNetworkTest, ValidateNamesTheField) {
  SdfNetworkOptions sdf;
  EXPECT_TRUE(sdf.Validate().ok());
  sdf.softplus_beta = 0.0;
  EXPECT_NE(sdf.Validate().message().find("softplus_beta"), std::string::npos);
  ColourNetworkOptions colour;
  colour.hidden_dim = 0;
  EXPECT_NE(colour.Validate().message().find("hidden_dim"), std::string::npos);
  NeuralFieldOptions field;
  field.query_chunk_size = 0;
  EXPECT_NE(field.Validate().message().find("query_chunk_size"), std::string::npos);
  EXPECT_FALSE(SdfNetwork::Create(SdfNetworkOptions(), 0).ok());
}

TEST(SdfNetworkTest, HasThePaperArchitecture) {
  auto sdf = SdfNetwork::Create(SdfNetworkOptions(), 71);
  ASSERT_TRUE(sdf.ok()) << sdf.status();
  std::vector<std::vector<int64_t>> shapes;
  for (const auto& p : (*sdf)->named_parameters()) shapes.push_back(p.value().sizes().vec());
  // linear0 (32 x 71), linear1 (32 x 32), linear2 (16 x 32), with biases.
  ASSERT_EQ(shapes.size(), 6u);
  EXPECT_EQ(shapes[0], (std::vector<int64_t>{32, 71}));
  EXPECT_EQ(shapes[2], (std::vector<int64_t>{32, 32}));
  EXPECT_EQ(shapes[4], (std::vector<int64_t>{16, 32}));
  const SdfNetworkOutput out = (*sdf)->Forward(torch::randn({5, 71}));
  EXPECT_EQ(out.sdf.sizes(), (std::vector<int64_t>{5}));
  EXPECT_EQ(out.feature.sizes(), (std::vector<int64_t>{5, 15}));
  auto colour = ColourNetwork::Create(ColourNetworkOptions(), 54);
  ASSERT_TRUE(colour.ok()) << colour.status();
  const torch::Tensor rgb = (*colour)->Forward(torch::randn({5, 54}) * 10);
  EXPECT_EQ(rgb.sizes(), (std::vector<int64_t>{5, 3}));
  EXPECT_GE(rgb.min().item<float>(), 0.0f);
  EXPECT_LE(rgb.max().item<float>(), 1.0f);
}

TEST_P(NeuralFieldTest, StartsAsFreeSpaceAndReportsOutsidePoints) {
  NeuralFieldOptions options = SmallFieldOptions();
  options.outside_sdf_m = 0.25;
  auto field = NeuralField::Create(options, UnitBox(), device());
  ASSERT_TRUE(field.ok()) << field.status();
  EXPECT_EQ((*field)->device().type(), device().type());
  EXPECT_NE((*field)->Describe().find("sdf network"), std::string::npos);
  const torch::Tensor points =
      torch::tensor({{0.0f, 0.1f, 0.2f}, {0.4f, -0.4f, 0.0f}, {0.9f, 0.0f, 0.0f}}, Floats());
  auto samples = (*field)->Query(points, /*need_gradient=*/true);
  ASSERT_TRUE(samples.ok()) << samples.status();
  EXPECT_EQ(samples->sdf.sizes(), (std::vector<int64_t>{3}));
  EXPECT_EQ(samples->feature.sizes(), (std::vector<int64_t>{3, 15}));
  EXPECT_EQ(samples->rgb.sizes(), (std::vector<int64_t>{3, 3}));
  EXPECT_EQ(samples->gradient.sizes(), (std::vector<int64_t>{3, 3}));
  EXPECT_EQ(samples->sdf.device().type(), device().type());
  // Initial field: the SDF output row is zero, so the SDF is initial_sdf_m everywhere inside.
  EXPECT_NEAR(samples->sdf[0].item<float>(), 0.10f, 1e-6f);
  EXPECT_NEAR(samples->sdf[1].item<float>(), 0.10f, 1e-6f);
  EXPECT_NEAR(samples->sdf[2].item<float>(), 0.25f, 1e-6f);
  EXPECT_FALSE(samples->inside[2].item<bool>());
  EXPECT_EQ(samples->gradient[2].abs().sum().item<float>(), 0.0f);
  // Wrong shapes and devices are errors, not crashes.
  EXPECT_FALSE((*field)->Query(torch::zeros({3, 2}, Floats())).ok());
  if (device().is_cuda()) EXPECT_FALSE((*field)->Query(points.cpu()).ok());
}

TEST_P(NeuralFieldTest, ChunkedQueriesMatchTheFullQuery) {
  NeuralFieldOptions options = SmallFieldOptions();
  options.query_chunk_size = 7;
  auto field = NeuralField::Create(options, UnitBox(), device());
  ASSERT_TRUE(field.ok()) << field.status();
  {
    torch::NoGradGuard no_grad;
    for (auto& p : (*field)->parameters()) p.add_(torch::randn_like(p) * 0.1);
  }
  const torch::Tensor points = torch::rand({50, 3}, Floats()) - 0.5;
  auto full = (*field)->Query(points);
  ASSERT_TRUE(full.ok()) << full.status();
  auto sdf = (*field)->QuerySdf(points.cpu());  // any device in, same device out
  auto rgb = (*field)->QueryColour(points.cpu());
  ASSERT_TRUE(sdf.ok() && rgb.ok());
  EXPECT_EQ(sdf->device().type(), torch::kCPU);
  EXPECT_FALSE(sdf->requires_grad());
  EXPECT_LT((*sdf - full->sdf.detach().cpu()).abs().max().item<float>(), 1e-5f);
  EXPECT_LT((*rgb - full->rgb.detach().cpu()).abs().max().item<float>(), 1e-5f);
}

TEST_P(NeuralFieldTest, CloneIsADeepCopyOfAGrownField) {
  NeuralFieldOptions options = SmallFieldOptions();
  options.hash_grid.min_extent_m = 2.0;  // the normalisation's origin is not the box's corner
  auto field = NeuralField::Create(options, UnitBox(), device());
  ASSERT_TRUE(field.ok()) << field.status();
  AxisAlignedBox grown = UnitBox();
  grown.max.x() = 1.5;
  ASSERT_TRUE((*field)->hash_grid()->GrowBox(grown).ok());
  {
    torch::NoGradGuard no_grad;
    for (auto& p : (*field)->parameters()) p.add_(torch::randn_like(p) * 0.1);
  }
  // Points in the first box and in the grown part.
  const torch::Tensor points =
      torch::rand({64, 3}, Floats()) * torch::tensor({2.0f, 1.0f, 1.0f}, Floats()) - 0.5;
  auto copy = (*field)->Clone();
  ASSERT_TRUE(copy.ok()) << copy.status();
  EXPECT_EQ((*copy)->device(), (*field)->device());
  EXPECT_EQ((*copy)->hash_grid()->box().max.x(), 1.5);
  EXPECT_DOUBLE_EQ((*copy)->hash_grid()->max_extent_m(), 2.0);
  auto sdf = (*field)->QuerySdf(points), copied_sdf = (*copy)->QuerySdf(points);
  auto rgb = (*field)->QueryColour(points), copied_rgb = (*copy)->QueryColour(points);
  ASSERT_TRUE(sdf.ok() && copied_sdf.ok() && rgb.ok() && copied_rgb.ok());
  EXPECT_TRUE(torch::equal(*sdf, *copied_sdf));
  EXPECT_TRUE(torch::equal(*rgb, *copied_rgb));
  // Training the original on leaves the copy as it was.
  {
    torch::NoGradGuard no_grad;
    for (auto& p : (*field)->parameters()) p.add_(torch::randn_like(p) * 0.1);
  }
  auto copied_again = (*copy)->QuerySdf(points), changed = (*field)->QuerySdf(points);
  ASSERT_TRUE(copied_again.ok() && changed.ok());
  EXPECT_TRUE(torch::equal(*copied_sdf, *copied_again));
  EXPECT_GT((*changed - *copied_again).abs().max().item<float>(), 1e-4f);
}

TEST_P(NeuralFieldTest, NormalLossBackpropagatesThroughTheSdfGradient) {
  auto field = NeuralField::Create(SmallFieldOptions(), UnitBox(), device());
  ASSERT_TRUE(field.ok()) << field.status();
  {
    torch::NoGradGuard no_grad;
    for (auto& p : (*field)->parameters()) p.add_(torch::randn_like(p) * 0.1);
  }
  const torch::Tensor points = torch::rand({64, 3}, Floats()) - 0.5;
  auto samples = (*field)->Query(points, /*need_gradient=*/true);
  ASSERT_TRUE(samples.ok()) << samples.status();
  EXPECT_TRUE(samples->gradient.requires_grad());
  // A loss on the normals only: its parameter gradients come from the double backward alone.
  const torch::Tensor target = torch::tensor({0.0f, 0.0f, 1.0f}, Floats());
  const torch::Tensor loss = (1.0 - (SdfNormals(samples->gradient) * target).sum(1)).mean();
  loss.backward();
  const torch::Tensor table_grad = (*field)->hash_grid()->table().grad();
  ASSERT_TRUE(table_grad.defined());
  EXPECT_GT(table_grad.abs().sum().item<float>(), 0.0f);
  EXPECT_TRUE(torch::isfinite(table_grad).all().item<bool>());
  const torch::Tensor w0 = (*field)->sdf_network()->parameters()[0].grad();
  ASSERT_TRUE(w0.defined());
  EXPECT_GT(w0.abs().sum().item<float>(), 0.0f);
  // Points that require grad themselves (pose refinement) keep their graph.
  const torch::Tensor moving = points.clone().requires_grad_(true);
  auto moved = (*field)->Query(moving, /*need_gradient=*/true);
  ASSERT_TRUE(moved.ok());
  moved->sdf.sum().backward();
  ASSERT_TRUE(moving.grad().defined());
  EXPECT_LT((moving.grad() - moved->gradient.detach()).abs().max().item<float>(), 1e-5f);
}

TEST_P(NeuralFieldTest, FitsASphereSdfWithAccurateNormals) {
  auto field = NeuralField::Create(SmallFieldOptions(), UnitBox(), device());
  ASSERT_TRUE(field.ok()) << field.status();
  const float radius = 0.3f;
  auto sphere = [&](const torch::Tensor& x) { return x.norm(2, 1) - radius; };
  // Training points: half uniform in the box, half within 5 cm of the surface (where meshing looks).
  auto training_points = [&](int64_t n) {
    const torch::Tensor uniform = torch::rand({n / 2, 3}, Floats()) - 0.5;
    const torch::Tensor dir = SdfNormals(torch::randn({n - n / 2, 3}, Floats()));
    const torch::Tensor r = radius + (torch::rand({n - n / 2, 1}, Floats()) - 0.5) * 0.1;
    return torch::cat({uniform, dir * r}, 0);
  };
  torch::optim::Adam adam((*field)->parameters(), torch::optim::AdamOptions(1e-2));
  for (int it = 0; it < 150; ++it) {
    const torch::Tensor x = training_points(1024);
    auto s = (*field)->Query(x);
    ASSERT_TRUE(s.ok()) << s.status();
    const torch::Tensor loss = (s->sdf - sphere(x)).pow(2).mean();
    adam.zero_grad();
    loss.backward();
    adam.step();
  }
  // Held-out points within 5 cm of the surface. (CPU reference run: error 1.3 mm, cosine 0.993.)
  const torch::Tensor dir = SdfNormals(torch::randn({4000, 3}, Floats()));
  const torch::Tensor x = dir * (radius + (torch::rand({4000, 1}, Floats()) - 0.5) * 0.1);
  auto s = (*field)->Query(x, /*need_gradient=*/true);
  ASSERT_TRUE(s.ok()) << s.status();
  const double mean_error = (s->sdf - sphere(x)).abs().mean().item<double>();
  const double mean_cosine = (SdfNormals(s->gradient) * dir).sum(1).mean().item<double>();
  const double gradient_norm = s->gradient.norm(2, 1).mean().item<double>();
  EXPECT_LT(mean_error, 0.004) << "mean |sdf error| in metres";
  EXPECT_GT(mean_cosine, 0.98) << "mean cosine between field and sphere normals";
  EXPECT_NEAR(gradient_norm, 1.0, 0.1) << "a fitted SDF has unit gradient";
}

HISLAM_INSTANTIATE_DEVICE_TESTS(NeuralFieldTest);

}  // namespace
}  // namespace hislam
