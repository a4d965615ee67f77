// The fused rendering-and-losses kernels (rendering_loss_kernels.h) against RenderRays +
// ComputeMappingLosses and autograd: the total, the five terms and the gradients w.r.t. the samples' SDF,
// colour and SDF gradient, on the CPU through the kernels' host loops and on CUDA through the kernels.
#include "common/mapping/rendering_loss_kernels.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "common/mapping/neural_field.h"
#include "common/mapping/rendering_loss_kernels_launch.h"
#include "tests/mapping/mapping_test_util.h"

namespace hislam {
namespace {

using testing_util::MappingDeviceTest;

class RenderingLossKernelsTest : public MappingDeviceTest {
 protected:
  void SetUp() override {
    MappingDeviceTest::SetUp();
    if (IsSkipped()) return;
    if (GetParam() == torch::kCUDA && !RenderingLossKernelsBuilt()) GTEST_SKIP() << "no CUDA kernels";
  }

  // Rays towards surfaces at their target depths, with the cases the masks handle: rays without a depth
  // (0 and NaN), a NaN variance, rays without a prior normal, rays far from any surface (invalid), a second
  // surface behind the first (first-surface mask), near-zero SDF gradients.
  FusedRenderingLossInputs MakeInputs(int64_t rays, int64_t samples, bool normals) const {
    FusedRenderingLossInputs in;
    const torch::Tensor depth = torch::rand({rays}, Floats()) * 3.0 + 0.5;
    in.z = std::get<0>((torch::rand({rays, samples}, Floats()) * 4.5 + 0.1).sort(1));
    torch::Tensor sdf =
        (depth.unsqueeze(1) - in.z).clamp(-0.1, 0.1) + torch::randn({rays, samples}, Floats()) * 0.004;
    sdf.narrow(0, 0, 3).fill_(0.5);  // invalid rays: all samples far in front of any surface
    // A second surface 0.5 m behind the first on rays 3..5.
    const torch::Tensor second =
        (depth.narrow(0, 3, 3).unsqueeze(1) + 0.5 - in.z.narrow(0, 3, 3)).abs() < 0.05;
    sdf.narrow(0, 3, 3).masked_fill_(second, -0.02);
    in.sdf = sdf;
    in.rgb = torch::rand({rays, samples, 3}, Floats());
    in.target_colour = torch::rand({rays, 3}, Floats());
    torch::Tensor target_depth = depth + torch::randn({rays}, Floats()) * 0.01;
    target_depth[6] = 0.0f;
    target_depth[7] = std::numeric_limits<float>::quiet_NaN();
    in.target_depth = target_depth;
    torch::Tensor variance = torch::rand({rays}, Floats()) * 1e-2 + 5e-5;
    variance[8] = std::numeric_limits<float>::quiet_NaN();
    in.depth_variance = variance;
    if (normals) {
      torch::Tensor gradient = torch::randn({rays, samples, 3}, Floats());
      gradient[9][4].fill_(1e-10f);
      in.gradient = gradient;
      torch::Tensor prior = torch::randn({rays, 3}, Floats());
      prior[10].zero_();
      in.prior_normal = prior;
    }
    return in;
  }

  struct Result {
    MappingLosses losses;
    torch::Tensor grad_sdf, grad_rgb, grad_gradient;
  };

  static Result Run(const FusedRenderingLossInputs& given, bool fused,
                    const VolumeRenderingOptions& rendering, const MappingLossOptions& loss_options) {
    FusedRenderingLossInputs in = given;
    in.sdf = given.sdf.clone().requires_grad_(true);
    in.rgb = given.rgb.clone().requires_grad_(true);
    if (given.gradient.defined()) in.gradient = given.gradient.clone().requires_grad_(true);
    Result r;
    if (fused) {
      auto losses = FusedRenderAndComputeLosses(rendering, loss_options, in);
      EXPECT_TRUE(losses.ok()) << losses.status();
      r.losses = *losses;
    } else {
      const int64_t rays = in.z.size(0), samples = in.z.size(1);
      auto rendered = RenderRays(rendering, in.z, in.sdf, in.rgb,
                                 in.gradient.defined() ? SdfNormals(in.gradient) : torch::Tensor());
      EXPECT_TRUE(rendered.ok()) << rendered.status();
      MappingLossInputs li;
      li.rendered_colour = rendered->colour;
      li.target_colour = in.target_colour;
      li.rendered_depth = rendered->depth;
      li.target_depth = in.target_depth;
      li.depth_variance = in.depth_variance;
      li.rendered_normal = rendered->normal;
      li.prior_normal = in.prior_normal;
      li.ray_valid = rendered->valid;
      li.sample_depths = in.z;
      li.sample_sdf = in.sdf.view({rays, samples});
      auto losses = ComputeMappingLosses(loss_options, li);
      EXPECT_TRUE(losses.ok()) << losses.status();
      r.losses = *losses;
    }
    r.losses.total.backward();
    r.grad_sdf = in.sdf.grad();
    r.grad_rgb = in.rgb.grad();
    if (in.gradient.defined()) r.grad_gradient = in.gradient.grad();
    return r;
  }

  static double RelativeError(const torch::Tensor& value, const torch::Tensor& reference) {
    const double scale = reference.abs().max().item<double>();
    return (value - reference).abs().max().item<double>() / std::max(scale, 1e-12);
  }

  void ExpectMatch(const FusedRenderingLossInputs& in, const MappingLossOptions& loss_options) {
    VolumeRenderingOptions rendering;
    rendering.fused_arithmetic_on_cpu = true;
    ASSERT_TRUE(FusedRenderingLossApplies(rendering, in));
    const Result want = Run(in, /*fused=*/false, rendering, loss_options);
    const Result got = Run(in, /*fused=*/true, rendering, loss_options);
    const torch::Tensor want_terms[] = {want.losses.total,  want.losses.colour, want.losses.depth,
                                        want.losses.normal, want.losses.sdf,    want.losses.free_space};
    const torch::Tensor got_terms[] = {got.losses.total,  got.losses.colour, got.losses.depth,
                                       got.losses.normal, got.losses.sdf,    got.losses.free_space};
    for (int k = 0; k < 6; ++k) {
      const double w = want_terms[k].item<double>(), g = got_terms[k].item<double>();
      EXPECT_NEAR(g, w, 1e-5 * std::max(1.0, std::abs(w))) << "term " << k;
    }
    EXPECT_GT(want.losses.normal.item<double>() + (in.prior_normal.defined() ? 0.0 : 1.0), 0.0);
    EXPECT_LT(RelativeError(got.grad_sdf, want.grad_sdf), 1e-4);
    EXPECT_LT(RelativeError(got.grad_rgb, want.grad_rgb), 1e-4);
    if (want.grad_gradient.defined()) {
      ASSERT_TRUE(got.grad_gradient.defined());
      EXPECT_LT(RelativeError(got.grad_gradient, want.grad_gradient), 1e-4);
    }
  }
};

TEST_P(RenderingLossKernelsTest, MatchRenderRaysAndTheMappingLossesWithNormals) {
  ExpectMatch(MakeInputs(96, 43, /*normals=*/true), MappingLossOptions());
}

TEST_P(RenderingLossKernelsTest, MatchWithoutNormalsAndWithMetricFreeSpace) {
  MappingLossOptions options;
  options.free_space_in_truncation_units = false;
  FusedRenderingLossInputs in = MakeInputs(64, 20, /*normals=*/false);
  in.depth_variance = torch::Tensor();
  ExpectMatch(in, options);
}

TEST_P(RenderingLossKernelsTest, ANonFiniteSampleMakesTheTotalNonFinite) {
  // The mapper drops a step whose loss is not finite; the fused total must show it as the tensor code does.
  FusedRenderingLossInputs in = MakeInputs(16, 43, /*normals=*/true);
  in.rgb[12][5][1] = std::numeric_limits<float>::quiet_NaN();
  VolumeRenderingOptions rendering;
  rendering.fused_arithmetic_on_cpu = true;
  auto losses = FusedRenderAndComputeLosses(rendering, MappingLossOptions(), in);
  ASSERT_TRUE(losses.ok()) << losses.status();
  EXPECT_FALSE(std::isfinite(losses->total.item<double>()));
}

TEST_P(RenderingLossKernelsTest, ABatchWithoutRaysHasZeroLosses) {
  FusedRenderingLossInputs in;
  in.z = torch::zeros({0, 43}, Floats());
  in.sdf = torch::zeros({0, 43}, Floats());
  in.rgb = torch::zeros({0, 43, 3}, Floats());
  in.target_colour = torch::zeros({0, 3}, Floats());
  in.target_depth = torch::zeros({0}, Floats());
  VolumeRenderingOptions rendering;
  rendering.fused_arithmetic_on_cpu = true;
  auto losses = FusedRenderAndComputeLosses(rendering, MappingLossOptions(), in);
  ASSERT_TRUE(losses.ok()) << losses.status();
  EXPECT_EQ(losses->total.item<double>(), 0.0);
  EXPECT_EQ(losses->colour.item<double>(), 0.0);
  EXPECT_EQ(losses->free_space.item<double>(), 0.0);
}

TEST_P(RenderingLossKernelsTest, RefusesWhatItDoesNotServe) {
  VolumeRenderingOptions rendering;
  rendering.fused_arithmetic_on_cpu = true;
  rendering.cuda_kernels = true;
  FusedRenderingLossInputs in = MakeInputs(16, 43, /*normals=*/true);
  EXPECT_TRUE(FusedRenderingLossApplies(rendering, in));
  FusedRenderingLossInputs too_many = MakeInputs(16, rendering_loss_kernels::kMaxSamples + 1, false);
  EXPECT_FALSE(FusedRenderingLossApplies(rendering, too_many));
  FusedRenderingLossInputs doubles = in;
  doubles.sdf = in.sdf.to(torch::kFloat64);
  EXPECT_FALSE(FusedRenderingLossApplies(rendering, doubles));
  EXPECT_FALSE(FusedRenderAndComputeLosses(rendering, MappingLossOptions(), doubles).ok());
  rendering.fused_arithmetic_on_cpu = false;
  rendering.cuda_kernels = false;
  EXPECT_FALSE(FusedRenderingLossApplies(rendering, in));
}

HISLAM_INSTANTIATE_DEVICE_TESTS(RenderingLossKernelsTest);

}  // namespace
}  // namespace hislam
