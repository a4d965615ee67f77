#include "common/tracking/jdsa.h"

#include <gtest/gtest.h>
#include <torch/cuda.h>
#include <torch/types.h>

#include <Eigen/Core>
#include <cmath>
#include <vector>

#include "common/camera/pinhole_camera.h"
#include "common/core/check.h"
#include "common/geometry/lie_tensor.h"
#include "common/geometry/se3.h"
#include "common/synth/sequence.h"
#include "common/synth/synth_options.h"
#include "tests/test_util/synth_inverse_depth.h"

namespace hislam {
namespace {

constexpr int kFrames = 4;
constexpr int kWidth = 256;
constexpr int kHeight = 192;
constexpr int kW = kWidth / 8;
constexpr int kH = kHeight / 8;
// Columns x >= kTexturelessColumn of every keyframe carry no match confidence (a texture-less wall).
constexpr int kTexturelessColumn = kW / 2;

// Per-keyframe distortion of the prior in inverse depth: prior = (d_true - offset) / scale + noise, so the
// JDSA must find s_i = scale and o_i = offset.
constexpr double kTrueScale[kFrames] = {2.5, 0.8, 1.7, 3.2};
constexpr double kTrueOffset[kFrames] = {0.05, -0.03, 0.0, 0.08};

struct Scene {
  PinholeIntrinsics k8;
  std::vector<Se3d> camera_from_world;
  std::vector<std::vector<double>> depth;  // [frame][y * kW + x] along the rays of the 1/8 pixel centres
};

const Scene& GroundTruth() {
  static const Scene* scene = [] {
    SynthOptions options;
    options.seed = 7;
    options.num_frames = 40;
    options.camera.width = kWidth;
    options.camera.height = kHeight;
    options.scene.texel_size_m = 0.02;
    auto sequence = SyntheticSequence::Create(options);
    HISLAM_CHECK_MSG(sequence.ok(), sequence.status().ToString().c_str());
    auto* s = new Scene;
    s->k8 = ScaleIntrinsics((*sequence)->calibration().intrinsics, 1.0 / 8, 1.0 / 8);
    for (int f = 0; f < kFrames; ++f) {
      auto frame = (*sequence)->RenderFrame(2 * f);
      HISLAM_CHECK_MSG(frame.ok(), frame.status().ToString().c_str());
      s->camera_from_world.push_back(frame->world_from_camera.Inverse());
      const torch::Tensor inverse =
          testing::GroundTruthInverseDepth8(**sequence, frame->world_from_camera, kH, kW);
      std::vector<double> d(kW * kH);
      for (int p = 0; p < kW * kH; ++p) d[p] = 1.0 / inverse.view({-1})[p].item<double>();
      s->depth.push_back(d);
    }
    return s;
  }();
  return *scene;
}

struct Fixture {
  DenseBaProblem problem;
  torch::Tensor poses;        // ground truth, fixed
  torch::Tensor true_disps;   // [N, h, w]
  torch::Tensor start_disps;  // textured pixels 5 % off, texture-less pixels at the keyframe's median
  JdsaPriors priors;
  torch::Tensor textureless;  // [h, w] bool
};

// All ordered pairs as edges with exact targets; zero weight in the texture-less columns and where the
// point is behind camera j. The prior is the distorted truth plus a smooth zero-mean ripple of 1 %.
Fixture MakeFixture(torch::ScalarType dtype, torch::Device device) {
  const Scene& s = GroundTruth();
  std::vector<int64_t> ii, jj;
  for (int i = 0; i < kFrames; ++i) {
    for (int j = 0; j < kFrames; ++j) {
      if (i != j) ii.push_back(i), jj.push_back(j);
    }
  }
  const int64_t e = static_cast<int64_t>(ii.size());
  torch::Tensor targets = torch::zeros({e, kH, kW, 2}, torch::kFloat64);
  torch::Tensor weights = torch::ones({e, kH, kW, 2}, torch::kFloat64);
  auto ta = targets.accessor<double, 4>();
  auto wa = weights.accessor<double, 4>();
  for (int64_t k = 0; k < e; ++k) {
    const Se3d j_from_i = s.camera_from_world[jj[k]] * s.camera_from_world[ii[k]].Inverse();
    for (int y = 0; y < kH; ++y) {
      for (int x = 0; x < kW; ++x) {
        const double z = s.depth[ii[k]][y * kW + x];
        const Eigen::Vector3d p_i((x - s.k8.cx) / s.k8.fx * z, (y - s.k8.cy) / s.k8.fy * z, z);
        const Eigen::Vector3d p_j = j_from_i * p_i;
        if (p_j.z() < 0.3 || x >= kTexturelessColumn) {
          wa[k][y][x][0] = wa[k][y][x][1] = 0.0;
          if (p_j.z() < 0.3) continue;
        }
        ta[k][y][x][0] = s.k8.fx * p_j.x() / p_j.z() + s.k8.cx;
        ta[k][y][x][1] = s.k8.fy * p_j.y() / p_j.z() + s.k8.cy;
      }
    }
  }
  torch::Tensor truth = torch::zeros({kFrames, kH, kW}, torch::kFloat64);
  torch::Tensor start = torch::zeros({kFrames, kH, kW}, torch::kFloat64);
  torch::Tensor prior = torch::zeros({kFrames, kH, kW}, torch::kFloat64);
  auto tr = truth.accessor<double, 3>();
  auto st = start.accessor<double, 3>();
  auto pr = prior.accessor<double, 3>();
  for (int f = 0; f < kFrames; ++f) {
    std::vector<double> sorted(s.depth[f]);
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double median_inverse = 1.0 / sorted[sorted.size() / 2];
    for (int y = 0; y < kH; ++y) {
      for (int x = 0; x < kW; ++x) {
        const double d = 1.0 / s.depth[f][y * kW + x];
        tr[f][y][x] = d;
        st[f][y][x] = x >= kTexturelessColumn ? median_inverse : d * (((x + y) % 2) ? 1.05 : 0.95);
        const double ripple = 0.01 * d * std::sin(0.7 * x + 0.3 * f) * std::cos(0.5 * y);
        pr[f][y][x] = (d - kTrueOffset[f]) / kTrueScale[f] + ripple / kTrueScale[f];
      }
    }
  }
  const auto opts = torch::TensorOptions().dtype(dtype).device(device);
  Fixture fx;
  fx.problem.intrinsics = torch::tensor({s.k8.fx, s.k8.fy, s.k8.cx, s.k8.cy}, torch::kFloat64).to(opts);
  fx.problem.ii = torch::tensor(ii, torch::kInt64).to(device);
  fx.problem.jj = torch::tensor(jj, torch::kInt64).to(device);
  fx.problem.targets = targets.to(opts);
  fx.problem.weights = weights.to(opts);
  fx.poses = lie::Se3ToTensor(s.camera_from_world, opts);
  fx.true_disps = truth.to(opts);
  fx.start_disps = start.to(opts);
  fx.priors.inverse_depths = prior.to(opts);
  fx.priors.valid = torch::ones({kFrames, kH, kW}, torch::TensorOptions().dtype(torch::kBool).device(device));
  fx.textureless = (torch::arange(kW).view({1, kW}) >= kTexturelessColumn).expand({kH, kW}).to(device);
  return fx;
}

// Mean absolute depth error (metres) over the texture-less columns of all keyframes.
double TexturelessDepthError(const Fixture& fx, const torch::Tensor& disps) {
  const torch::Tensor error = (1.0 / disps - 1.0 / fx.true_disps).abs();
  return error.masked_select(fx.textureless.unsqueeze(0).expand_as(error)).mean().item<double>();
}

DenseBaOptions BaOptions() {
  DenseBaOptions options;
  options.robust_loss = DenseBaOptions::RobustLoss::kNone;
  return options;
}

void ExpectRecovery(torch::ScalarType dtype, torch::Device device) {
  Fixture fx = MakeFixture(dtype, device);
  const auto opts = fx.start_disps.options();
  JdsaOptions options;
  options.iterations = 6;
  JdsaState state{fx.poses, fx.start_disps.clone(), torch::full({kFrames, 2}, NAN, opts)};
  JdsaSummary summary;
  ASSERT_TRUE(JointDepthScaleAdjust(fx.problem, fx.priors, BaOptions(), options, &state, &summary).ok());
  EXPECT_EQ(summary.iterations, 6);
  EXPECT_EQ(summary.num_keyframes_with_prior, kFrames);
  EXPECT_LT(summary.final_cost, summary.initial_cost);
  const torch::Tensor parameters = state.prior_parameters.to(torch::kCPU, torch::kFloat64);
  for (int f = 0; f < kFrames; ++f) {
    EXPECT_NEAR(parameters[f][0].item<double>(), kTrueScale[f], 0.02 * kTrueScale[f]) << "keyframe " << f;
    // Offsets within 2 % of the keyframe's median inverse depth (some true offsets are zero).
    const double median = fx.true_disps[f].median().item<double>();
    EXPECT_NEAR(parameters[f][1].item<double>(), kTrueOffset[f], 0.02 * median) << "keyframe " << f;
  }

  // BA alone (poses fixed: pose-only with no free pose would not move depths, so a full BA with every pose
  // fixed) leaves the texture-less depths where they started.
  DenseBaOptions ba_options = BaOptions();
  ba_options.num_fixed_poses = kFrames;
  DenseBaState ba_state{fx.poses.clone(), fx.start_disps.clone()};
  ASSERT_TRUE(DenseBundleAdjust(fx.problem, ba_options, &ba_state).ok());
  const double ba_error = TexturelessDepthError(fx, ba_state.disps);
  const double jdsa_error = TexturelessDepthError(fx, state.disps);
  EXPECT_GT(ba_error, 0.1);
  EXPECT_LT(jdsa_error, 0.2 * ba_error) << "BA only " << ba_error << " m, JDSA " << jdsa_error << " m";
  EXPECT_LT(jdsa_error, 0.05);
}

TEST(JdsaTest, RecoversPriorScaleAndOffsetAndFixesTexturelessDepthsCpu) {
  ExpectRecovery(torch::kFloat64, torch::kCPU);
  ExpectRecovery(torch::kFloat32, torch::kCPU);
}

TEST(JdsaTest, RecoversPriorScaleAndOffsetAndFixesTexturelessDepthsCuda) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "CUDA not available";
  ExpectRecovery(torch::kFloat32, torch::kCUDA);
}

TEST(JdsaTest, KeepsPosesAndDepthsWithoutPriorsAndOutsideTheSources) {
  Fixture fx = MakeFixture(torch::kFloat64, torch::kCPU);
  // Keyframe 3 is nobody's source; keyframe 2 has no prior.
  const torch::Tensor keep = fx.problem.ii != 3;
  fx.problem.ii = fx.problem.ii.masked_select(keep);
  fx.problem.jj = fx.problem.jj.masked_select(keep);
  fx.problem.targets = fx.problem.targets.index({keep});
  fx.problem.weights = fx.problem.weights.index({keep});
  fx.priors.valid[2].fill_(false);
  const torch::Tensor poses = fx.poses.clone();
  JdsaState state{fx.poses, fx.start_disps.clone(), torch::full({kFrames, 2}, NAN, torch::kFloat64)};
  JdsaSummary summary;
  ASSERT_TRUE(
      JointDepthScaleAdjust(fx.problem, fx.priors, BaOptions(), JdsaOptions(), &state, &summary).ok());
  EXPECT_EQ(summary.num_keyframes_with_prior, 2);
  EXPECT_TRUE(torch::equal(state.poses, poses));
  EXPECT_TRUE(torch::equal(state.disps[3], fx.start_disps[3]));
  // Without a prior, keyframe 2's parameters stay unset and its texture-less depths unchanged.
  EXPECT_FALSE(torch::isfinite(state.prior_parameters[2]).any().item<bool>());
  EXPECT_TRUE(torch::allclose(state.disps[2].masked_select(fx.textureless),
                              fx.start_disps[2].masked_select(fx.textureless)));
  EXPECT_TRUE(torch::isfinite(state.prior_parameters[0]).all().item<bool>());
}

TEST(JdsaTest, ScaleGridAbsorbsAPriorScaleThatVariesAcrossTheImage) {
  Fixture fx = MakeFixture(torch::kFloat64, torch::kCPU);
  // The prior's scale error grows from left to right by 30 %: a single scale cannot fit it.
  const torch::Tensor ramp = 1.0 + 0.3 * torch::linspace(0.0, 1.0, kW, torch::kFloat64).view({1, 1, kW});
  fx.priors.inverse_depths = fx.priors.inverse_depths * ramp;
  double errors[2];
  for (int grid = 1; grid <= 2; ++grid) {
    JdsaOptions options;
    options.iterations = 6;
    options.scale_grid_size = grid;
    JdsaState state{fx.poses, fx.start_disps.clone(),
                    torch::full({kFrames, options.num_parameters()}, NAN, torch::kFloat64)};
    ASSERT_TRUE(JointDepthScaleAdjust(fx.problem, fx.priors, BaOptions(), options, &state).ok());
    errors[grid - 1] = TexturelessDepthError(fx, state.disps);
  }
  EXPECT_LT(errors[1], 0.5 * errors[0]) << "1x1 " << errors[0] << " m, 2x2 " << errors[1] << " m";
}

TEST(JdsaTest, RejectsMismatchedPriorsAndParameters) {
  Fixture fx = MakeFixture(torch::kFloat64, torch::kCPU);
  JdsaState state{fx.poses, fx.start_disps.clone(), torch::full({kFrames, 2}, NAN, torch::kFloat64)};
  JdsaPriors wrong = fx.priors;
  wrong.inverse_depths = wrong.inverse_depths.narrow(2, 0, kW - 1);
  EXPECT_EQ(JointDepthScaleAdjust(fx.problem, wrong, BaOptions(), JdsaOptions(), &state).code(),
            absl::StatusCode::kInvalidArgument);
  JdsaState bad = state;
  bad.prior_parameters = torch::zeros({kFrames, 5}, torch::kFloat64);
  EXPECT_EQ(JointDepthScaleAdjust(fx.problem, fx.priors, BaOptions(), JdsaOptions(), &bad).code(),
            absl::StatusCode::kInvalidArgument);
  JdsaOptions options;
  options.prior_weight = -1.0;
  EXPECT_EQ(JointDepthScaleAdjust(fx.problem, fx.priors, BaOptions(), options, &state).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(torch::equal(state.disps, fx.start_disps));
}

TEST(JdsaTest, AlignedPriorAppliesScaleAndOffset) {
  const torch::Tensor prior = torch::full({2, 3, 4}, 0.5, torch::kFloat64);
  const torch::Tensor parameters = torch::tensor({2.0, 0.1, 4.0, -0.5}, torch::kFloat64).view({2, 2});
  const torch::Tensor aligned = AlignedPriorInverseDepths(prior, parameters);
  EXPECT_NEAR(aligned[0][1][2].item<double>(), 1.1, 1e-12);
  EXPECT_NEAR(aligned[1][2][3].item<double>(), 1.5, 1e-12);
}

}  // namespace
}  // namespace hislam
