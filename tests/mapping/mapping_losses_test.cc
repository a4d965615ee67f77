// Mapping losses (Eq. (6)-(10)): zero at the ground truth, each term reacts to its own error only, masks for
// absent supervision, the depth variance and free-space units, and gradients.
#include "common/mapping/mapping_losses.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <cmath>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "common/mapping/volume_rendering.h"
#include "tests/mapping/mapping_test_util.h"

namespace hislam {
namespace {

using testing_util::MappingDeviceTest;

constexpr double kTr = 0.10;

class MappingLossesTest : public MappingDeviceTest {
 protected:
  // A consistent batch: rendered = target, sample SDFs = D - z in the band and tr in front of it.
  MappingLossInputs GroundTruth(int64_t rays = 32) const {
    MappingLossInputs in;
    in.target_depth = torch::rand({rays}, Floats()) * 3.0 + 0.5;
    DepthSampleOptions sampling;
    in.sample_depths = SampleDepthsAlongRays(sampling, in.target_depth).value();
    const torch::Tensor to_surface = in.target_depth.unsqueeze(1) - in.sample_depths;
    // In the band the pseudo ground truth; in front free space (tr); behind anything (unsupervised).
    in.sample_sdf =
        torch::where(to_surface > kTr, torch::full_like(to_surface, kTr),
                     torch::where(to_surface < -kTr, torch::full_like(to_surface, -0.7), to_surface));
    in.target_colour = torch::rand({rays, 3}, Floats());
    in.rendered_colour = in.target_colour.clone();
    in.rendered_depth = in.target_depth.clone();
    in.depth_variance = torch::rand({rays}, Floats()) * 0.01 + 0.001;
    in.prior_normal = torch::randn({rays, 3}, Floats());
    in.prior_normal = in.prior_normal / in.prior_normal.norm(2, 1, true);
    in.rendered_normal =
        in.prior_normal * 0.7;  // rendered normals are shorter than 1; only the direction counts
    return in;
  }
  static double Value(const torch::Tensor& t) { return t.item<double>(); }
};

TEST_P(MappingLossesTest, AllTermsVanishAtTheGroundTruth) {
  auto losses = ComputeMappingLosses(MappingLossOptions(), GroundTruth());
  ASSERT_TRUE(losses.ok()) << losses.status();
  EXPECT_LT(Value(losses->colour), 1e-12);
  EXPECT_LT(Value(losses->depth), 1e-12);
  EXPECT_LT(Value(losses->normal), 1e-6);
  EXPECT_LT(Value(losses->sdf), 1e-12);
  EXPECT_LT(Value(losses->free_space), 1e-12);
  EXPECT_LT(Value(losses->total), 1e-5);
  EXPECT_EQ(losses->total.device().type(), device().type());
  EXPECT_EQ(losses->total.dim(), 0);
}

TEST_P(MappingLossesTest, EachTermReactsToItsOwnErrorAndTheTotalUsesThePaperWeights) {
  const MappingLossOptions options;
  EXPECT_EQ(options.colour_weight, 10.0);
  EXPECT_EQ(options.depth_weight, 0.1);
  EXPECT_EQ(options.normal_weight, 1.0);
  EXPECT_EQ(options.sdf_weight, 1000.0);
  EXPECT_EQ(options.free_space_weight, 2.0);
  const MappingLossInputs truth = GroundTruth();
  struct Case {
    const char* name;
    std::function<void(MappingLossInputs&)> perturb;
    std::function<torch::Tensor(const MappingLosses&)> term;
  };
  const std::vector<Case> cases = {
      {"colour", [](MappingLossInputs& in) { in.rendered_colour = in.rendered_colour + 0.1; },
       [](const MappingLosses& l) { return l.colour; }},
      {"depth", [](MappingLossInputs& in) { in.rendered_depth = in.rendered_depth + 0.02; },
       [](const MappingLosses& l) { return l.depth; }},
      {"normal", [](MappingLossInputs& in) { in.rendered_normal = in.rendered_normal.roll(1, 1); },
       [](const MappingLosses& l) { return l.normal; }},
      {"sdf",
       [](MappingLossInputs& in) {
         const torch::Tensor band = (in.target_depth.unsqueeze(1) - in.sample_depths).abs() <= kTr;
         in.sample_sdf = in.sample_sdf + 0.01 * band.to(in.sample_sdf.scalar_type());
       },
       [](const MappingLosses& l) { return l.sdf; }},
      {"free_space",
       [](MappingLossInputs& in) {
         const torch::Tensor front = (in.target_depth.unsqueeze(1) - in.sample_depths) > kTr;
         in.sample_sdf = in.sample_sdf - 0.05 * front.to(in.sample_sdf.scalar_type());
       },
       [](const MappingLosses& l) { return l.free_space; }},
  };
  for (const Case& c : cases) {
    MappingLossInputs in = truth;
    c.perturb(in);
    auto losses = ComputeMappingLosses(options, in);
    ASSERT_TRUE(losses.ok()) << losses.status();
    const std::vector<std::pair<const char*, torch::Tensor>> terms = {{"colour", losses->colour},
                                                                      {"depth", losses->depth},
                                                                      {"normal", losses->normal},
                                                                      {"sdf", losses->sdf},
                                                                      {"free_space", losses->free_space}};
    for (const auto& [name, value] : terms) {
      if (std::string(name) == c.name) {
        EXPECT_GT(Value(value), 1e-6) << c.name;
      } else {
        EXPECT_LT(Value(value), 1e-6) << name << " when perturbing " << c.name;
      }
    }
    const double total = 10 * Value(losses->colour) + 0.1 * Value(losses->depth) + Value(losses->normal) +
                         1000 * Value(losses->sdf) + 2 * Value(losses->free_space);
    EXPECT_NEAR(Value(losses->total), total, 1e-5 * (1 + total)) << c.name;
  }
  // Known values: colour offset 0.1 -> 0.01; SDF offset 1 cm in the band -> 1e-4; free space 5 cm in
  // truncation units -> 0.25.
  MappingLossInputs in = truth;
  in.rendered_colour = in.rendered_colour + 0.1;
  EXPECT_NEAR(Value(ComputeMappingLosses(options, in)->colour), 0.01, 1e-6);
  in = truth;
  cases[3].perturb(in);
  EXPECT_NEAR(Value(ComputeMappingLosses(options, in)->sdf), 1e-4, 1e-8);
  in = truth;
  cases[4].perturb(in);
  EXPECT_NEAR(Value(ComputeMappingLosses(options, in)->free_space), 0.25, 1e-5);
  MappingLossOptions metres = options;
  metres.free_space_in_truncation_units = false;
  EXPECT_NEAR(Value(ComputeMappingLosses(metres, in)->free_space), 0.0025, 1e-7);
}

TEST_P(MappingLossesTest, DepthErrorsAreDividedByTheVariance) {
  MappingLossInputs in = GroundTruth();
  in.rendered_depth = in.target_depth + 0.05;
  in.depth_variance = torch::full_like(in.target_depth, 0.01);
  const double base = Value(ComputeMappingLosses(MappingLossOptions(), in)->depth);
  EXPECT_NEAR(base, 0.0025 / 0.01, 1e-4);
  in.depth_variance = torch::full_like(in.target_depth, 0.02);
  EXPECT_NEAR(Value(ComputeMappingLosses(MappingLossOptions(), in)->depth), base / 2, 1e-4);
  // Tiny variances are floored (min_depth_variance 1e-4), absent ones count as 1.
  in.depth_variance = torch::full_like(in.target_depth, 1e-9);
  EXPECT_NEAR(Value(ComputeMappingLosses(MappingLossOptions(), in)->depth), 0.0025 / 1e-4, 1e-2);
  in.depth_variance = torch::Tensor();
  EXPECT_NEAR(Value(ComputeMappingLosses(MappingLossOptions(), in)->depth), 0.0025, 1e-6);
}

TEST_P(MappingLossesTest, AbsentSupervisionIsSkippedWithoutNaN) {
  MappingLossInputs in = GroundTruth(4);
  // Every normal is wrong, but only ray 0 has a prior; rays 1 and 2 have no depth (0 and NaN), ray 3 is an
  // invalid rendering.
  in.rendered_normal = -in.prior_normal;
  in.prior_normal = in.prior_normal * torch::tensor({1.0f, 0.0f, 0.0f, 0.0f}, Floats()).unsqueeze(1);
  in.target_depth = in.target_depth * torch::tensor({1.0f, 0.0f, NAN, 1.0f}, Floats());
  in.rendered_depth = in.rendered_depth + 1.0;
  in.rendered_colour = in.rendered_colour + torch::tensor({0.0f, 0.0f, 0.0f, 1.0f}, Floats()).unsqueeze(1);
  in.ray_valid =
      torch::tensor({true, true, true, false}, torch::TensorOptions().dtype(torch::kBool).device(device()));
  in.sample_sdf.requires_grad_(true);
  auto losses = ComputeMappingLosses(MappingLossOptions(), in);
  ASSERT_TRUE(losses.ok()) << losses.status();
  // Normal: ray 0 only, an opposite normal: L1 2 * |n|_1 plus 1 - cos = 2.
  const double l1 = 2.0 * in.prior_normal[0].abs().sum().item<double>();
  EXPECT_NEAR(Value(losses->normal), l1 + 2.0, 1e-4);
  // Depth: ray 0 only (rays 1, 2 have no depth, ray 3 is invalid); 1 m error over its variance.
  EXPECT_NEAR(Value(losses->depth), 1.0 / in.depth_variance[0].item<double>(), 1e-2);
  EXPECT_LT(Value(losses->colour), 1e-12);  // the only colour error is on the invalid ray
  EXPECT_TRUE(std::isfinite(Value(losses->total)));
  losses->total.backward();
  EXPECT_TRUE(torch::isfinite(in.sample_sdf.grad()).all().item<bool>());
  // No normals at all: the term is 0.
  in.rendered_normal = torch::Tensor();
  EXPECT_EQ(Value(ComputeMappingLosses(MappingLossOptions(), in)->normal), 0.0);
}

TEST_P(MappingLossesTest, GradientsReachTheSampleSdf) {
  MappingLossInputs in = GroundTruth(8);
  in.sample_sdf = (in.sample_sdf + 0.02).detach().requires_grad_(true);
  auto losses = ComputeMappingLosses(MappingLossOptions(), in);
  ASSERT_TRUE(losses.ok());
  losses->total.backward();
  const torch::Tensor g = in.sample_sdf.grad();
  ASSERT_TRUE(g.defined());
  const torch::Tensor to_surface = in.target_depth.unsqueeze(1) - in.sample_depths;
  // Positive SDF errors in the band and in front both push the SDF down; behind the band nothing.
  EXPECT_TRUE((g.masked_select(to_surface.abs() <= kTr) > 0).all().item<bool>());
  EXPECT_TRUE((g.masked_select(to_surface > kTr) > 0).all().item<bool>());
  EXPECT_EQ(g.masked_select(to_surface < -kTr).abs().sum().item<float>(), 0.0f);
}

TEST_P(MappingLossesTest, RejectsMissingOrMisshapedInputs) {
  MappingLossInputs in = GroundTruth(4);
  in.target_colour = torch::Tensor();
  EXPECT_NE(ComputeMappingLosses(MappingLossOptions(), in).status().message().find("target_colour"),
            std::string::npos);
  in = GroundTruth(4);
  in.depth_variance = torch::ones({5}, Floats());
  EXPECT_NE(ComputeMappingLosses(MappingLossOptions(), in).status().message().find("depth_variance"),
            std::string::npos);
  MappingLossOptions bad;
  bad.truncation_m = -1.0;
  EXPECT_NE(bad.Validate().message().find("truncation_m"), std::string::npos);
}

HISLAM_INSTANTIATE_DEVICE_TESTS(MappingLossesTest);

}  // namespace
}  // namespace hislam
