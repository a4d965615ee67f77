// Bell-shaped SDF rendering (Eq. (4)-(5)) and the per-ray sample depths.
#include "common/mapping/volume_rendering.h"

#include <ATen/CPUGeneratorImpl.h>
#include <gtest/gtest.h>
#include <torch/types.h>

#include <cmath>
#include <vector>

#include "tests/mapping/mapping_test_util.h"

namespace hislam {
namespace {

using testing_util::MappingDeviceTest;

class VolumeRenderingTest : public MappingDeviceTest {
 protected:
  // Rays hitting planes at `plane_depth` with incidence cosine `cosine`: along the ray the SDF of the plane
  // is (D - z) * cosine (metres), positive in front.
  torch::Tensor PlaneSdf(const torch::Tensor& z, const torch::Tensor& plane_depth, double cosine) const {
    return (plane_depth.unsqueeze(1) - z) * cosine;
  }
};

TEST_P(VolumeRenderingTest, BellWeightsPeakAtZeroAndAreSymmetric) {
  const torch::Tensor s = torch::linspace(-0.1, 0.1, 21, Floats());
  const torch::Tensor w = BellWeights(s, 0.01);
  EXPECT_NEAR(w[10].item<float>(), 0.25f, 1e-6f);
  EXPECT_EQ(w.argmax().item<int64_t>(), 10);
  EXPECT_LT((w - w.flip({0})).abs().max().item<float>(), 1e-7f);
  // A free-space sample at s = tr = 0.1 m: negligible with the 1 cm default width, 79% of the peak at 10 cm.
  EXPECT_LT(BellWeights(torch::full({1}, 0.1, Floats()), 0.01).item<float>() / 0.25f, 2e-4f);
  EXPECT_NEAR(BellWeights(torch::full({1}, 0.1, Floats()), 0.1).item<float>() / 0.25f, 0.786f, 1e-3f);
}

TEST_P(VolumeRenderingTest, WeightsPeakAtTheZeroCrossing) {
  const int64_t rays = 8;
  const torch::Tensor z = torch::linspace(0.5, 3.0, 126, Floats()).unsqueeze(0).repeat({rays, 1});  // 2 cm
  const torch::Tensor plane = torch::linspace(0.8, 2.7, rays, Floats());
  const torch::Tensor sdf = PlaneSdf(z, plane, 1.0);
  auto r = RenderRays(VolumeRenderingOptions(), z, sdf, torch::rand({rays, 126, 3}, Floats()));
  ASSERT_TRUE(r.ok()) << r.status();
  const torch::Tensor peak = r->weights.argmax(1);
  const torch::Tensor nearest = (z - plane.unsqueeze(1)).abs().argmin(1);
  EXPECT_TRUE(torch::equal(peak, nearest));
  EXPECT_LT((r->weights.sum(1) - 1).abs().max().item<float>(), 1e-5f);
  EXPECT_TRUE(r->valid.all().item<bool>());
}

TEST_P(VolumeRenderingTest, RendersThePlaneDepthColourAndNormal) {
  const int64_t rays = 200;
  const torch::Tensor plane = torch::rand({rays}, Floats()) * 3.5 + 0.5;
  // Depth estimates off by up to 5 cm (the band still holds the surface).
  const torch::Tensor estimate = plane + (torch::rand({rays}, Floats()) - 0.5) * 0.1;
  for (const bool stratified : {false, true}) {
    for (const double cosine : {1.0, 0.6}) {
      DepthSampleOptions sampling;
      sampling.stratified = stratified;
      auto z = SampleDepthsAlongRays(sampling, estimate);
      ASSERT_TRUE(z.ok()) << z.status();
      const int64_t s = z->size(1);
      const torch::Tensor colour =
          torch::tensor({0.2f, 0.5f, 0.9f}, Floats()).view({1, 1, 3}).expand({rays, s, 3});
      const torch::Tensor normal =
          torch::tensor({0.0f, 0.8f, -0.6f}, Floats()).view({1, 1, 3}).expand({rays, s, 3});
      auto r = RenderRays(VolumeRenderingOptions(), *z, PlaneSdf(*z, plane, cosine), colour, normal);
      ASSERT_TRUE(r.ok()) << r.status();
      EXPECT_LT((r->depth - plane).abs().max().item<float>(), 0.01f)
          << "stratified " << stratified << " cosine " << cosine;
      EXPECT_LT((r->colour - colour.select(1, 0)).abs().max().item<float>(), 1e-5f);
      EXPECT_LT((r->normal - normal.select(1, 0)).abs().max().item<float>(), 1e-5f);
      EXPECT_EQ(r->depth.device().type(), device().type());
    }
  }
}

TEST_P(VolumeRenderingTest, SurfacesBehindTheFirstOneAreMasked) {
  // A 30 cm thick slab starting at 1.5 m: the SDF crosses zero entering (1.5 m) and leaving (1.8 m) it.
  const torch::Tensor z = torch::linspace(0.5, 3.0, 251, Floats()).unsqueeze(0);  // 1 cm
  const torch::Tensor sdf = torch::maximum(1.5 - z, z - 1.8);
  const torch::Tensor colour = torch::zeros({1, 251, 3}, Floats());
  auto masked = RenderRays(VolumeRenderingOptions(), z, sdf, colour);
  ASSERT_TRUE(masked.ok());
  EXPECT_NEAR(masked->depth.item<float>(), 1.5f, 0.005f);
  VolumeRenderingOptions unmasked_options;
  unmasked_options.mask_beyond_first_surface = false;
  auto unmasked = RenderRays(unmasked_options, z, sdf, colour);
  ASSERT_TRUE(unmasked.ok());
  EXPECT_NEAR(unmasked->depth.item<float>(), 1.65f, 0.005f);  // both crossings weigh the same
}

TEST_P(VolumeRenderingTest, RaysFarFromAnySurfaceAreInvalidAndFinite) {
  const torch::Tensor z = torch::linspace(0.5, 3.0, 43, Floats()).unsqueeze(0).repeat({2, 1});
  torch::Tensor sdf = torch::full({2, 43}, 2.0, Floats());  // 2 m from everything: weights underflow
  sdf[1] = 1.0 - z[1];                                      // the second ray has a surface at 1 m
  sdf.requires_grad_(true);
  auto r = RenderRays(VolumeRenderingOptions(), z, sdf, torch::rand({2, 43, 3}, Floats()));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->valid[0].item<bool>());
  EXPECT_TRUE(r->valid[1].item<bool>());
  EXPECT_EQ(r->depth[0].item<float>(), 0.0f);
  EXPECT_NEAR(r->depth[1].item<float>(), 1.0f, 0.05f);  // uniform samples only, 6 cm apart
  (r->depth.sum() + r->colour.sum()).backward();
  EXPECT_TRUE(torch::isfinite(sdf.grad()).all().item<bool>());
}

TEST_P(VolumeRenderingTest, RejectsBadShapes) {
  const torch::Tensor z = torch::rand({4, 5}, Floats());
  EXPECT_FALSE(
      RenderRays(VolumeRenderingOptions(), z, torch::rand({4, 6}, Floats()), torch::rand({4, 5, 3}, Floats()))
          .ok());
  EXPECT_FALSE(RenderRays(VolumeRenderingOptions(), z, z, torch::rand({4, 5}, Floats())).ok());
  EXPECT_FALSE(RenderRays(VolumeRenderingOptions(), z, z, torch::rand({4, 5, 3}, Floats()),
                          torch::rand({4, 3}, Floats()))
                   .ok());
  VolumeRenderingOptions bad;
  bad.bell_width_m = 0.0;
  EXPECT_NE(bad.Validate().message().find("bell_width_m"), std::string::npos);
}

TEST_P(VolumeRenderingTest, SamplesBandAroundTheDepthAndUniformlyBetweenNearAndFar) {
  DepthSampleOptions options;  // 11 in +-10 cm, 32 in [0.1, 5]
  options.stratified = false;
  const torch::Tensor depth =
      torch::tensor({2.0f, 0.0f, std::nanf(""), 0.12f, 4.5f}, Floats());  // rays 1, 2: no estimate
  auto z = SampleDepthsAlongRays(options, depth);
  ASSERT_TRUE(z.ok()) << z.status();
  ASSERT_EQ(z->sizes(), (std::vector<int64_t>{5, 43}));
  EXPECT_EQ(z->device().type(), device().type());
  const torch::Tensor zc = z->cpu();
  EXPECT_TRUE(torch::all(zc.narrow(1, 1, 42) >= zc.narrow(1, 0, 42)).item<bool>()) << "sorted";
  EXPECT_TRUE(torch::isfinite(zc).all().item<bool>());
  // Ray 0: 11 samples in the band (the centre one exactly at D), 32 uniform stratum centres.
  const torch::Tensor ray0 = zc[0];
  EXPECT_GE(((ray0 - 2.0).abs() <= 0.1 + 1e-6).sum().item<int64_t>(), 11);
  EXPECT_LT((ray0 - 2.0).abs().min().item<float>(), 1e-6f);
  // Rays without an estimate: 43 stratum centres in [near, far].
  const torch::Tensor expected = 0.1 + 4.9 * (torch::arange(43, torch::kFloat32) + 0.5) / 43.0;
  EXPECT_LT((zc[1] - expected).abs().max().item<float>(), 1e-5f);
  EXPECT_LT((zc[2] - expected).abs().max().item<float>(), 1e-5f);
  // Band samples do not go in front of the near plane.
  EXPECT_GE(zc[3].min().item<float>(), 0.1f - 1e-6f);
  // Jittered samples stay in their strata and change between calls.
  options.stratified = true;
  auto a = SampleDepthsAlongRays(options, depth);
  auto b = SampleDepthsAlongRays(options, depth);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_GT((*a - *b).abs().max().item<float>(), 0.0f);
  EXPECT_GE(a->min().item<float>(), 0.1f - 1e-6f);
  EXPECT_LE(a->cpu()[0].max().item<float>(), 5.0f + 1e-6f);
  EXPECT_LE(((a->cpu()[4] - 4.5).abs() <= 0.1 + 1e-6).sum().item<int64_t>(),
            13);  // band plus at most 2 uniform
  EXPECT_FALSE(SampleDepthsAlongRays(options, torch::rand({3, 2}, Floats())).ok());
  options.far_m = 0.05;
  EXPECT_NE(options.Validate().message().find("far_m"), std::string::npos);
}

TEST_P(VolumeRenderingTest, JitterDrawnAheadGivesTheSamplesOfTheGenerator) {
  // The map draws the jitter of all its iterations at once; with the same seed that must give the samples
  // SampleDepthsAlongRays draws from the generator itself.
  DepthSampleOptions options;
  const torch::Tensor depth = torch::tensor({2.0f, 0.0f, 0.12f, 4.5f}, Floats());
  const at::Generator drawing = at::detail::createCPUGenerator(17),
                      sampling = at::detail::createCPUGenerator(17);
  const torch::Tensor jitter = DrawDepthSampleJitter(options, 4, torch::kFloat32, drawing);
  ASSERT_EQ(jitter.sizes(), (std::vector<int64_t>{4, 86}));
  auto ahead = SampleDepthsAlongRaysWithJitter(options, depth, jitter.to(device()));
  auto direct = SampleDepthsAlongRays(options, depth, sampling);
  ASSERT_TRUE(ahead.ok() && direct.ok()) << ahead.status() << direct.status();
  EXPECT_TRUE(torch::equal(*ahead, *direct));
  EXPECT_EQ(
      SampleDepthsAlongRaysWithJitter(options, depth, jitter.narrow(1, 0, 43).to(device())).status().code(),
      absl::StatusCode::kInvalidArgument);
  options.stratified = false;
  EXPECT_FALSE(DrawDepthSampleJitter(options, 4, torch::kFloat32, drawing).defined());
  EXPECT_TRUE(SampleDepthsAlongRaysWithJitter(options, depth, torch::Tensor()).ok());
}

HISLAM_INSTANTIATE_DEVICE_TESTS(VolumeRenderingTest);

}  // namespace
}  // namespace hislam
