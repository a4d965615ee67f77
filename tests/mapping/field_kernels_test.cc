// The fused neural-field kernels (field_kernels.h) against the tensor code: outputs and every parameter
// gradient of a loss on the SDF, the feature, the colour and the normals (the double backward), on the CPU
// through the kernels' host loops and on CUDA through the kernels.
#include "common/mapping/field_kernels.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "common/mapping/neural_field.h"
#include "tests/mapping/mapping_test_util.h"

namespace hislam {
namespace {

using testing_util::MappingDeviceTest;

using testing_util::UnitBox;

class FieldKernelsTest : public MappingDeviceTest {
 protected:
  // The reference (tensor code) and the fused field with the same parameters, randomised so that no weight
  // is zero (the SDF output starts at zero weights) and the softplus curvature matters.
  void MakeFields(NeuralFieldOptions options) {
    if (GetParam() == torch::kCUDA && !FieldKernelsBuilt()) GTEST_SKIP() << "no CUDA kernels in this build";
    AxisAlignedBox box;
    box.min = Eigen::Vector3d(-0.6, -0.5, -0.4);
    box.max = Eigen::Vector3d(0.6, 0.5, 0.4);
    // The reference is the tensor code throughout, also its hash grid on CUDA.
    options.cuda_kernels = false;
    options.fused_arithmetic_on_cpu = false;
    options.hash_grid.cuda_kernels = false;
    auto reference = NeuralField::Create(options, box, device());
    options.cuda_kernels = true;
    options.fused_arithmetic_on_cpu = true;
    options.hash_grid.cuda_kernels = true;
    auto fused = NeuralField::Create(options, box, device());
    ASSERT_TRUE(reference.ok() && fused.ok());
    reference_ = *reference;
    fused_ = *fused;
    torch::NoGradGuard no_grad;
    const auto fused_parameters = fused_->named_parameters();
    for (const auto& item : reference_->named_parameters()) {
      torch::Tensor p = item.value();
      const double scale = item.key().find("table") != std::string::npos ? 0.05 : 0.3;
      p.add_(torch::randn_like(p) * scale);
      fused_parameters[item.key()].copy_(p);
    }
  }

  // Points in and around the box (some outside: constant SDF, colour still trained).
  torch::Tensor Points(int64_t n) const { return (torch::rand({n, 3}, Floats()) - 0.5) * 1.5; }

  struct Result {
    FieldSamples samples;
    std::map<std::string, torch::Tensor> gradients;
  };

  Result Run(const std::shared_ptr<NeuralField>& field, const torch::Tensor& points,
             const torch::Tensor& weights) const {
    Result r;
    auto samples = field->Query(points, /*need_gradient=*/true);
    EXPECT_TRUE(samples.ok()) << samples.status();
    r.samples = *samples;
    const int64_t n = points.size(0);
    const torch::Tensor loss = (r.samples.sdf * weights.select(1, 0)).sum() +
                               (r.samples.rgb * weights.narrow(1, 1, 3)).sum() +
                               (SdfNormals(r.samples.gradient) * weights.narrow(1, 4, 3)).sum() +
                               (r.samples.feature * weights.narrow(1, 7, 1)).sum() / static_cast<double>(n);
    field->zero_grad();
    loss.backward();
    for (const auto& item : field->named_parameters()) r.gradients[item.key()] = item.value().grad();
    return r;
  }

  static double RelativeError(const torch::Tensor& value, const torch::Tensor& reference) {
    const double scale = reference.abs().max().item<double>();
    return (value - reference).abs().max().item<double>() / std::max(scale, 1e-12);
  }

  void ExpectMatch(int64_t n) {
    const torch::Tensor points = Points(n);
    ASSERT_TRUE(fused_->FusedKernelsApply(points));
    ASSERT_FALSE(reference_->FusedKernelsApply(points));
    const torch::Tensor weights = torch::randn({n, 8}, Floats());
    const Result want = Run(reference_, points, weights);
    const Result got = Run(fused_, points, weights);
    EXPECT_TRUE(torch::equal(got.samples.inside, want.samples.inside));
    EXPECT_GT(want.samples.inside.logical_not().sum().item<int64_t>(), 0) << "some points must be outside";
    EXPECT_LT(RelativeError(got.samples.sdf, want.samples.sdf), 1e-5);
    EXPECT_LT(RelativeError(got.samples.feature, want.samples.feature), 1e-5);
    EXPECT_LT(RelativeError(got.samples.rgb, want.samples.rgb), 1e-5);
    EXPECT_LT(RelativeError(got.samples.gradient, want.samples.gradient), 1e-4);
    for (const auto& [name, reference_gradient] : want.gradients) {
      ASSERT_TRUE(reference_gradient.defined()) << name;
      ASSERT_TRUE(got.gradients.at(name).defined()) << name;
      EXPECT_GT(reference_gradient.abs().max().item<double>(), 0.0) << name;
      EXPECT_LT(RelativeError(got.gradients.at(name), reference_gradient), 2e-4) << name;
    }
  }

  std::shared_ptr<NeuralField> reference_, fused_;
};

NeuralFieldOptions SmallOptions() {
  NeuralFieldOptions options;
  options.hash_grid.num_levels = 6;
  options.hash_grid.log2_table_size = 10;
  options.hash_grid.base_resolution = 4;
  options.hash_grid.finest_cell_size_m = 0.05;
  options.positional_encoding.num_frequencies = 4;
  return options;
}

TEST_P(FieldKernelsTest, MatchTheTensorCodeUpToTheDoubleBackward) {
  MakeFields(SmallOptions());
  if (IsSkipped()) return;
  ExpectMatch(300);
}

TEST_P(FieldKernelsTest, MatchWithEnoughPointsForChunkedWeightGradients) {
  // On CUDA the weight gradients are sums of partial sums over chunks of 512 rows: 9001 points give the
  // colour network 18 chunks and the SDF network's 18002 rows (with the normal loss's tangents) 36, the last
  // of 82 rows (not a multiple of the kernel's 32-row stages).
  MakeFields(SmallOptions());
  if (IsSkipped()) return;
  ExpectMatch(9001);
}

TEST_P(FieldKernelsTest, MatchWithASmoothSoftplusAndASoftplusColourNetwork) {
  // beta 5: the softplus curvature is large everywhere (beta 100 makes it nearly ReLU).
  NeuralFieldOptions options = SmallOptions();
  options.sdf.softplus_beta = 5.0;
  options.colour.activation = MlpActivation::kSoftplus;
  options.colour.softplus_beta = 10.0;
  options.positional_encoding.include_input = false;
  MakeFields(options);
  if (IsSkipped()) return;
  ExpectMatch(200);
}

TEST_P(FieldKernelsTest, QueryWithoutGradientAndChunkedQueriesMatch) {
  MakeFields(SmallOptions());
  if (IsSkipped()) return;
  const torch::Tensor points = Points(500);
  auto want = reference_->Query(points), got = fused_->Query(points);
  ASSERT_TRUE(want.ok() && got.ok());
  EXPECT_LT(RelativeError(got->sdf, want->sdf), 1e-5);
  EXPECT_LT(RelativeError(got->rgb, want->rgb), 1e-5);
  auto want_sdf = reference_->QuerySdf(points), got_sdf = fused_->QuerySdf(points);
  ASSERT_TRUE(want_sdf.ok() && got_sdf.ok());
  EXPECT_LT(RelativeError(*got_sdf, *want_sdf), 1e-5);
  auto want_rgb = reference_->QueryColour(points), got_rgb = fused_->QueryColour(points);
  ASSERT_TRUE(want_rgb.ok() && got_rgb.ok());
  EXPECT_LT(RelativeError(*got_rgb, *want_rgb), 1e-5);
}

TEST_P(FieldKernelsTest, MatchWithoutTheSdfGradientAndWithUnusedOutputs) {
  // The mapper without normal priors: no SDF gradient, a loss on the SDF and the colour only (the feature's
  // and the gradient's incoming gradients are undefined).
  MakeFields(SmallOptions());
  if (IsSkipped()) return;
  const torch::Tensor points = Points(250);
  const torch::Tensor weights = torch::randn({250, 4}, Floats());
  std::map<std::string, torch::Tensor> want, got;
  for (const auto* field : {&reference_, &fused_}) {
    auto samples = (*field)->Query(points, /*need_gradient=*/false);
    ASSERT_TRUE(samples.ok()) << samples.status();
    EXPECT_FALSE(samples->gradient.defined());
    const torch::Tensor loss =
        (samples->sdf * weights.select(1, 0)).sum() + (samples->rgb * weights.narrow(1, 1, 3)).sum();
    (*field)->zero_grad();
    loss.backward();
    for (const auto& item : (*field)->named_parameters()) {
      (field == &reference_ ? want : got)[item.key()] = item.value().grad();
    }
  }
  for (const auto& [name, reference_gradient] : want) {
    ASSERT_TRUE(reference_gradient.defined()) << name;
    EXPECT_LT(RelativeError(got.at(name), reference_gradient), 2e-4) << name;
  }
}

TEST_P(FieldKernelsTest, OtherShapesAndPointsThatRequireGradientsUseTheTensorCode) {
  NeuralFieldOptions options = SmallOptions();
  options.fused_arithmetic_on_cpu = true;
  options.cuda_kernels = true;
  if (GetParam() == torch::kCUDA && !FieldKernelsBuilt()) GTEST_SKIP() << "no CUDA kernels in this build";
  auto field = NeuralField::Create(options, UnitBox(), device());
  ASSERT_TRUE(field.ok());
  const torch::Tensor points = Points(10);
  EXPECT_TRUE((*field)->FusedKernelsApply(points));
  EXPECT_FALSE((*field)->FusedKernelsApply(points.clone().requires_grad_(true)));
  options.sdf.hidden_dim = 16;
  auto narrow = NeuralField::Create(options, UnitBox(), device());
  ASSERT_TRUE(narrow.ok());
  EXPECT_FALSE((*narrow)->FusedKernelsApply(points));
  auto samples = (*narrow)->Query(points, /*need_gradient=*/true);
  ASSERT_TRUE(samples.ok());
  EXPECT_EQ(samples->gradient.sizes(), points.sizes());
}

HISLAM_INSTANTIATE_DEVICE_TESTS(FieldKernelsTest);

class OuterProductSumTest : public MappingDeviceTest {};

TEST_P(OuterProductSumTest, MatchesADoubleGemmForTheLayerShapes) {
  // The layers of the paper's networks (out x in + 1) and the largest the kernel takes, with row counts
  // below one chunk, not a multiple of the 32-row stages, and of several chunks.
  const std::vector<std::pair<int64_t, int64_t>> shapes = {{32, 72}, {32, 33}, {16, 33}, {32, 55},
                                                           {3, 33},  {1, 1},   {32, 129}};
  for (const auto& [out, in] : shapes) {
    for (const int64_t count :
         {int64_t{0}, int64_t{5}, int64_t{6}, int64_t{256}, int64_t{1000}, int64_t{4133}}) {
      // Rows a multiple of 4 apart, as the fused backward writes them (the kernel on CUDA), or contiguous
      // (the GEMM when count is not a multiple of 4).
      const bool pitched = count % 2 == 1;
      const int64_t pitch = pitched ? (count + 3) / 4 * 4 : count;
      const torch::Tensor adjoints = torch::randn({out, pitch}, Floats()).narrow(1, 0, count);
      const torch::Tensor rows = torch::randn({in, pitch}, Floats()).narrow(1, 0, count);
      const torch::Tensor got = SumOfOuterProducts(adjoints, rows);
      ASSERT_EQ(got.sizes(), (std::vector<int64_t>{out, in}));
      const torch::Tensor want = adjoints.to(torch::kFloat64).mm(rows.to(torch::kFloat64).t());
      const double error = (got.to(torch::kFloat64) - want).abs().max().item<double>();
      // float32 sums of `count` products of unit normals: error ~ sqrt(count) * 2^-24 * |terms|.
      EXPECT_LT(error, 4e-5 * std::sqrt(static_cast<double>(count + 1)))
          << out << " x " << in << " over " << count << " rows";
    }
  }
}

HISLAM_INSTANTIATE_DEVICE_TESTS(OuterProductSumTest);

}  // namespace
}  // namespace hislam
