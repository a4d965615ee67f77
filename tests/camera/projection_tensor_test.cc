// Tests of the batched tensor projection, on CPU and (when available) CUDA, in float32 and float64.
#include "common/camera/projection_tensor.h"

#include <gtest/gtest.h>
#include <torch/cuda.h>

#include <cmath>
#include <limits>
#include <ostream>
#include <string>

#include "tests/camera/test_cameras.h"

namespace hislam {
namespace {

struct TensorConfig {
  torch::DeviceType device;
  torch::ScalarType dtype;
};

std::string ConfigString(const TensorConfig& config) {
  return std::string(config.device == torch::kCUDA ? "Cuda" : "Cpu") +
         (config.dtype == torch::kFloat64 ? "Float64" : "Float32");
}

std::string ConfigName(const ::testing::TestParamInfo<TensorConfig>& info) {
  return ConfigString(info.param);
}

// Readable parameter in test names and ctest listings.
void PrintTo(const TensorConfig& config, std::ostream* os) { *os << ConfigString(config); }

class ProjectionTensorTest : public ::testing::TestWithParam<TensorConfig> {
 protected:
  void SetUp() override {
    if (GetParam().device == torch::kCUDA && !torch::cuda::is_available())
      GTEST_SKIP() << "CUDA not available";
  }
  torch::Device device() const { return torch::Device(GetParam().device); }
  torch::ScalarType dtype() const { return GetParam().dtype; }
  torch::TensorOptions options() const { return torch::TensorOptions().device(device()).dtype(dtype()); }
  // Tolerance in pixels for values of a few hundred pixels.
  double pixel_tolerance() const { return dtype() == torch::kFloat64 ? 1e-9 : 2e-3; }

  // Two cameras: TUM fr1 intrinsics at 1/8 resolution and Replica's.
  torch::Tensor TwoIntrinsics() const {
    return torch::stack({IntrinsicsTensor(testing::TumFr1Calibration().intrinsics, device(), dtype()),
                         IntrinsicsTensor(testing::ReplicaCalibration().intrinsics, device(), dtype())});
  }
};

TEST_P(ProjectionTensorTest, PixelGridHoldsColumnAndRow) {
  const absl::StatusOr<torch::Tensor> grid = PixelGrid(3, 5, device(), dtype());
  ASSERT_TRUE(grid.ok()) << grid.status();
  EXPECT_EQ(grid->sizes(), torch::IntArrayRef({3, 5, 2}));
  EXPECT_EQ(grid->device().type(), device().type());
  EXPECT_EQ(grid->scalar_type(), dtype());
  const torch::Tensor cpu = grid->to(torch::kCPU, torch::kFloat64);
  for (int v = 0; v < 3; ++v) {
    for (int u = 0; u < 5; ++u) {
      EXPECT_EQ(cpu[v][u][0].item<double>(), u);
      EXPECT_EQ(cpu[v][u][1].item<double>(), v);
    }
  }
  EXPECT_FALSE(PixelGrid(0, 5, device(), dtype()).ok());
  EXPECT_FALSE(PixelGrid(3, 5, device(), torch::kInt32).ok());
}

// A map linear in (u, v) is reproduced exactly at fractional positions inside (bilinear, pixel centres at
// integers); outside, zeros padding gives 0 and border padding the nearest edge value.
TEST_P(ProjectionTensorTest, SampleBilinearReadsPixelCentresAndPads) {
  const int64_t h = 4, w = 6;
  const torch::Tensor grid = *PixelGrid(h, w, device(), dtype());
  // Channel 0: 2u + 3v + 1; channel 1: constant 5. maps [1, 2, h, w].
  const torch::Tensor maps = torch::stack({2.0 * grid.select(-1, 0) + 3.0 * grid.select(-1, 1) + 1.0,
                                           torch::full({h, w}, 5.0, options())})
                                 .unsqueeze(0);
  const torch::Tensor points = torch::tensor({{{0.0, 0.0}, {2.25, 1.5}, {5.0, 3.0}, {-3.0, 1.0}}}, options());
  const torch::Tensor zeros =
      SampleBilinear(maps, points, SamplePadding::kZeros).to(torch::kCPU, torch::kFloat64);
  const torch::Tensor border =
      SampleBilinear(maps, points, SamplePadding::kBorder).to(torch::kCPU, torch::kFloat64);
  ASSERT_EQ(zeros.sizes(), torch::IntArrayRef({1, 2, 4}));
  const double tol = pixel_tolerance();
  EXPECT_NEAR(zeros[0][0][0].item<double>(), 1.0, tol);
  EXPECT_NEAR(zeros[0][0][1].item<double>(), 2.0 * 2.25 + 3.0 * 1.5 + 1.0, tol);
  EXPECT_NEAR(zeros[0][0][2].item<double>(), 2.0 * 5 + 3.0 * 3 + 1.0, tol);
  EXPECT_NEAR(zeros[0][1][1].item<double>(), 5.0, tol);
  EXPECT_NEAR(zeros[0][0][3].item<double>(), 0.0, tol);   // 3 pixels left of the map
  EXPECT_NEAR(border[0][0][3].item<double>(), 4.0, tol);  // the value at (0, 1)
  EXPECT_NEAR(border[0][1][3].item<double>(), 5.0, tol);
  // Points of any batch shape: [1, 2, 2, 2] -> [1, 2, 2, 2].
  EXPECT_EQ(SampleBilinear(maps, points.view({1, 2, 2, 2}), SamplePadding::kZeros).sizes(),
            torch::IntArrayRef({1, 2, 2, 2}));
}

TEST_P(ProjectionTensorTest, BackProjectThenProjectRoundTrips) {
  // Grid [H, W, 2] with per-camera inverse depths [N, H, W] and intrinsics [N, 4].
  const int64_t height = 48, width = 64;
  const absl::StatusOr<torch::Tensor> grid = PixelGrid(height, width, device(), dtype());
  ASSERT_TRUE(grid.ok());
  torch::manual_seed(0);
  const torch::Tensor inverse_depth = torch::rand({2, height, width}, options()) * 2.0 + 0.1;
  const torch::Tensor intrinsics = TwoIntrinsics();
  const absl::StatusOr<BackProjection> back = BackProject(*grid, inverse_depth, intrinsics);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->homogeneous.sizes(), torch::IntArrayRef({2, height, width, 4}));
  EXPECT_EQ(back->points.sizes(), torch::IntArrayRef({2, height, width, 3}));
  EXPECT_EQ(back->points.device().type(), device().type());
  EXPECT_EQ(back->points.scalar_type(), dtype());
  // Homogeneous (x, y, 1, d) and the 3D point (x, y, 1) / d describe the same point.
  EXPECT_TRUE(torch::allclose(back->homogeneous.select(-1, 3), inverse_depth));
  EXPECT_TRUE(torch::allclose(back->points.select(-1, 2), 1.0 / inverse_depth));
  const torch::Tensor expected = grid->unsqueeze(0).expand({2, height, width, 2});
  for (const torch::Tensor& points : {back->points, back->homogeneous}) {
    const absl::StatusOr<Projection> projected = Project(points, intrinsics);
    ASSERT_TRUE(projected.ok()) << projected.status();
    EXPECT_EQ(projected->pixels.sizes(), torch::IntArrayRef({2, height, width, 2}));
    EXPECT_TRUE(projected->valid.all().item<bool>());
    EXPECT_FALSE(projected->jacobian.defined());
    EXPECT_LT((projected->pixels - expected).abs().max().item<double>(), pixel_tolerance());
  }
}

TEST_P(ProjectionTensorTest, AgreesWithTheScalarCamera) {
  const PinholeIntrinsics k = testing::TumFr1Calibration().intrinsics;
  torch::manual_seed(1);
  const torch::Tensor pixels =
      torch::rand({100, 2}, torch::kFloat64) * torch::tensor({640.0, 480.0}, torch::kFloat64);
  const torch::Tensor inverse_depth = torch::rand({100}, torch::kFloat64) + 0.2;
  const absl::StatusOr<BackProjection> back =
      BackProject(pixels.to(device(), dtype()), inverse_depth.to(device(), dtype()),
                  IntrinsicsTensor(k, device(), dtype()));
  ASSERT_TRUE(back.ok()) << back.status();
  const torch::Tensor points = back->points.to(torch::kCPU, torch::kFloat64);
  // Points from the scalar camera, projected by the tensor code.
  torch::Tensor scalar_points = torch::empty({100, 3}, torch::kFloat64);
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector3d p =
        BackProject(Eigen::Vector2d(pixels[i][0].item<double>(), pixels[i][1].item<double>()),
                    inverse_depth[i].item<double>(), k);
    const double relative = dtype() == torch::kFloat64 ? 1e-12 : 1e-5;
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(points[i][c].item<double>(), p[c], relative * (1.0 + std::abs(p[c])));
      scalar_points[i][c] = p[c];
    }
  }
  const absl::StatusOr<Projection> projected =
      Project(scalar_points.to(device(), dtype()), IntrinsicsTensor(k, device(), dtype()));
  ASSERT_TRUE(projected.ok());
  const torch::Tensor tensor_pixels = projected->pixels.to(torch::kCPU, torch::kFloat64);
  for (int i = 0; i < 100; ++i) {
    Eigen::Vector2d pixel;
    ASSERT_TRUE(
        Project(Eigen::Vector3d(scalar_points[i][0].item<double>(), scalar_points[i][1].item<double>(),
                                scalar_points[i][2].item<double>()),
                k, &pixel));
    EXPECT_NEAR(tensor_pixels[i][0].item<double>(), pixel.x(), pixel_tolerance());
    EXPECT_NEAR(tensor_pixels[i][1].item<double>(), pixel.y(), pixel_tolerance());
  }
}

TEST_P(ProjectionTensorTest, JacobianMatchesNumericDifferences) {
  torch::manual_seed(2);
  // Homogeneous and plain points, two cameras, in front of the camera.
  const torch::Tensor base = torch::rand({2, 7, 4}, torch::kFloat64) - 0.5;
  base.select(-1, 2).add_(2.0);
  const torch::Tensor intrinsics64 = TwoIntrinsics().to(torch::kCPU, torch::kFloat64);
  for (int64_t channels : {3, 4}) {
    const torch::Tensor points = base.narrow(-1, 0, channels).contiguous();
    ProjectOptions with_jacobian;
    with_jacobian.with_jacobian = true;
    const absl::StatusOr<Projection> projected =
        Project(points.to(device(), dtype()), TwoIntrinsics(), with_jacobian);
    ASSERT_TRUE(projected.ok()) << projected.status();
    ASSERT_EQ(projected->jacobian.sizes(), torch::IntArrayRef({2, 7, 2, channels}));
    const torch::Tensor analytic = projected->jacobian.to(torch::kCPU, torch::kFloat64);
    torch::Tensor numeric = torch::zeros({2, 7, 2, channels}, torch::kFloat64);
    constexpr double kStep = 1e-6;
    for (int64_t c = 0; c < channels; ++c) {
      torch::Tensor plus = points.clone(), minus = points.clone();
      plus.select(-1, c).add_(kStep);
      minus.select(-1, c).sub_(kStep);
      const absl::StatusOr<Projection> p = Project(plus, intrinsics64);
      const absl::StatusOr<Projection> m = Project(minus, intrinsics64);
      ASSERT_TRUE(p.ok() && m.ok());
      numeric.select(-1, c).copy_((p->pixels - m->pixels) / (2.0 * kStep));
    }
    // Relative to the Jacobian's size (a few hundred pixels per unit).
    const double scale = numeric.abs().max().item<double>();
    const double tolerance = dtype() == torch::kFloat64 ? 1e-7 : 1e-5;
    EXPECT_LT((analytic - numeric).abs().max().item<double>(), tolerance * scale) << channels;
    if (channels == 4) EXPECT_EQ(analytic.select(-1, 3).abs().max().item<double>(), 0.0);
  }
}

TEST_P(ProjectionTensorTest, JacobianMatchesAutograd) {
  if (dtype() != torch::kFloat64) GTEST_SKIP() << "checked in float64 only";
  torch::manual_seed(3);
  torch::Tensor base = torch::rand({5, 3}, options()) - 0.5;
  base.select(-1, 2).add_(1.5);
  const torch::Tensor intrinsics =
      IntrinsicsTensor(testing::TumFr1Calibration().intrinsics, device(), dtype());
  ProjectOptions with_jacobian;
  with_jacobian.with_jacobian = true;
  for (int row = 0; row < 2; ++row) {
    const torch::Tensor points = base.clone().requires_grad_(true);
    const absl::StatusOr<Projection> projected = Project(points, intrinsics, with_jacobian);
    ASSERT_TRUE(projected.ok());
    projected->pixels.select(-1, row).sum().backward();
    EXPECT_TRUE(torch::allclose(points.grad(), projected->jacobian.select(-2, row).detach(), 1e-10, 1e-10))
        << row;
  }
}

TEST_P(ProjectionTensorTest, PointsBehindTheCameraAreInvalidButFinite) {
  const torch::Tensor points =
      torch::tensor({0.1, 0.2, 1.0, 0.1, 0.2, 0.0, 0.1, 0.2, -1.0, 0.1, 0.2, 0.15}, torch::kFloat64)
          .view({4, 3})
          .to(device(), dtype());
  const torch::Tensor intrinsics =
      IntrinsicsTensor(testing::ReplicaCalibration().intrinsics, device(), dtype());
  ProjectOptions options_droid;
  options_droid.min_depth = 0.2;  // DROID-SLAM's BA threshold
  options_droid.with_jacobian = true;
  const absl::StatusOr<Projection> projected = Project(points, intrinsics, options_droid);
  ASSERT_TRUE(projected.ok());
  const torch::Tensor valid = projected->valid.cpu();
  EXPECT_EQ(projected->valid.scalar_type(), torch::kBool);
  EXPECT_TRUE(valid[0].item<bool>());
  EXPECT_FALSE(valid[1].item<bool>());
  EXPECT_FALSE(valid[2].item<bool>());
  EXPECT_FALSE(valid[3].item<bool>());
  EXPECT_TRUE(torch::isfinite(projected->pixels).all().item<bool>());
  EXPECT_TRUE(torch::isfinite(projected->jacobian).all().item<bool>());
  EXPECT_EQ(projected->jacobian.slice(0, 1).abs().max().item<double>(), 0.0);
  // The default threshold only needs z > 0.
  const absl::StatusOr<Projection> default_threshold = Project(points, intrinsics);
  ASSERT_TRUE(default_threshold.ok());
  EXPECT_TRUE(default_threshold->valid.cpu()[3].item<bool>());
}

TEST_P(ProjectionTensorTest, ScaleIntrinsicsMatchesTheScalarConvention) {
  const PinholeIntrinsics k = testing::TumFr1Calibration().intrinsics;
  const absl::StatusOr<torch::Tensor> eighth = ScaleIntrinsics(TwoIntrinsics(), 1.0 / 8.0, 1.0 / 8.0);
  ASSERT_TRUE(eighth.ok()) << eighth.status();
  EXPECT_EQ(eighth->sizes(), torch::IntArrayRef({2, 4}));
  EXPECT_EQ(eighth->device().type(), device().type());
  EXPECT_EQ(eighth->scalar_type(), dtype());
  const PinholeIntrinsics expected = ScaleIntrinsics(k, 1.0 / 8.0, 1.0 / 8.0);
  const torch::Tensor got = eighth->cpu().to(torch::kFloat64)[0];
  const double tolerance = dtype() == torch::kFloat64 ? 1e-12 : 1e-5;
  EXPECT_NEAR(got[0].item<double>(), 517.3 / 8.0, tolerance);
  EXPECT_NEAR(got[1].item<double>(), expected.fy, tolerance);
  EXPECT_NEAR(got[2].item<double>(), (318.6 + 0.5) / 8.0 - 0.5, tolerance);
  EXPECT_NEAR(got[3].item<double>(), expected.cy, tolerance);
  EXPECT_FALSE(ScaleIntrinsics(TwoIntrinsics(), 0.0, 1.0).ok());
}

TEST_P(ProjectionTensorTest, RejectsMismatchedInputs) {
  const torch::Tensor intrinsics = TwoIntrinsics();
  const torch::Tensor points = torch::ones({2, 5, 3}, options());
  EXPECT_FALSE(Project(torch::ones({2, 5, 2}, options()), intrinsics).ok());  // wrong last dim
  EXPECT_FALSE(Project(points, torch::ones({2, 3}, options())).ok());         // intrinsics not [.., 4]
  EXPECT_FALSE(Project(points.to(torch::kInt32), intrinsics.to(torch::kInt32)).ok());  // not floating
  const torch::ScalarType other = dtype() == torch::kFloat64 ? torch::kFloat32 : torch::kFloat64;
  EXPECT_FALSE(Project(points, intrinsics.to(other)).ok());                  // dtype mismatch
  EXPECT_FALSE(Project(points, torch::ones({2, 5, 1, 4}, options())).ok());  // more batch dims
  EXPECT_FALSE(Project(points, torch::ones({3, 4}, options())).ok());        // not broadcastable
  EXPECT_FALSE(Project(torch::Tensor(), intrinsics).ok());
  EXPECT_FALSE(
      BackProject(torch::ones({2, 5, 2}, options()), torch::ones({2, 4}, options()), intrinsics).ok());
  EXPECT_FALSE(
      BackProject(torch::ones({2, 5, 3}, options()), torch::ones({2, 5}, options()), intrinsics).ok());
  EXPECT_FALSE(
      BackProject(torch::ones({2, 5, 2}, options()), torch::ones({2, 5}, options()).to(other), intrinsics)
          .ok());
  ProjectOptions bad;
  bad.min_depth = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(Project(points, intrinsics, bad).ok());
  if (device().is_cuda()) EXPECT_FALSE(Project(points.cpu(), intrinsics).ok());  // device mismatch
}

INSTANTIATE_TEST_SUITE_P(AllDevicesAndTypes, ProjectionTensorTest,
                         ::testing::Values(TensorConfig{torch::kCPU, torch::kFloat32},
                                           TensorConfig{torch::kCPU, torch::kFloat64},
                                           TensorConfig{torch::kCUDA, torch::kFloat32},
                                           TensorConfig{torch::kCUDA, torch::kFloat64}),
                         ConfigName);

}  // namespace
}  // namespace hislam
