// Batched tensor Lie groups (common/geometry/lie_tensor.h) against the Eigen classes, for float32 / float64
// on the CPU and on CUDA when available.
#include "common/geometry/lie_tensor.h"

#include <gtest/gtest.h>
#include <torch/cuda.h>

#include <random>
#include <string>
#include <vector>

#include "common/geometry/jacobians.h"
#include "tests/geometry/lie_test_util.h"

namespace hislam {
namespace {

using testing_util::RandomTangent;
using testing_util::TangentWithAngle;

constexpr double kPi = 3.14159265358979323846;

// [N, rows, cols] (or [N, rows] when cols == 1) double tensor from Eigen matrices.
template <typename M>
torch::Tensor Stack(const std::vector<M>& matrices) {
  const int64_t rows = matrices.empty() ? 0 : matrices[0].rows();
  const int64_t cols = matrices.empty() ? 0 : matrices[0].cols();
  std::vector<double> data;
  for (const M& m : matrices) {
    for (int64_t r = 0; r < rows; ++r) {
      for (int64_t c = 0; c < cols; ++c) data.push_back(static_cast<double>(m(r, c)));
    }
  }
  std::vector<int64_t> shape = {static_cast<int64_t>(matrices.size()), rows};
  if (cols != 1) shape.push_back(cols);
  return torch::from_blob(data.data(), shape, torch::kFloat64).clone();
}

double MaxDiff(const torch::Tensor& a, const torch::Tensor& b) {
  EXPECT_EQ(a.sizes(), b.sizes());
  return (a.to(torch::kCPU, torch::kFloat64) - b.to(torch::kCPU, torch::kFloat64)).abs().max().item<double>();
}

template <typename M>
M Element(const torch::Tensor& batch, int64_t i) {
  const torch::Tensor host = batch[i].to(torch::kCPU, torch::kFloat64).contiguous();
  M m;
  for (int64_t r = 0; r < m.rows(); ++r) {
    for (int64_t c = 0; c < m.cols(); ++c) m(r, c) = host.data_ptr<double>()[r * m.cols() + c];
  }
  return m;
}

struct TensorCase {
  torch::Dtype dtype;
  bool cuda;
};

class LieTensorTest : public ::testing::TestWithParam<TensorCase> {
 protected:
  void SetUp() override {
    if (GetParam().cuda && !torch::cuda::is_available()) GTEST_SKIP() << "CUDA is not available";
    at::manual_seed(17);  // the torch::randn inputs are reproducible
  }
  torch::TensorOptions Options() const {
    return torch::TensorOptions()
        .dtype(GetParam().dtype)
        .device(GetParam().cuda ? torch::kCUDA : torch::kCPU);
  }
  bool IsFloat() const { return GetParam().dtype == torch::kFloat32; }
  // For results of order one; float32 inputs are rounded to ~6e-8 before the maths starts.
  double Tol() const { return IsFloat() ? 2e-5 : 1e-11; }

  // Random tangents plus tangents at every special angle (and log-scale for Sim(3)).
  template <typename G>
  std::vector<Eigen::Matrix<double, G::kDoF, 1>> Tangents(int num_random = 64, double max_angle = 3.0) {
    std::vector<Eigen::Matrix<double, G::kDoF, 1>> tangents;
    for (double theta :
         {0.0, 1e-12, 1e-9, 1e-6, 1e-4, 1e-3, 1e-2, 0.0999, 0.1001, 0.5, 0.999, 1.001, 2.0, kPi - 1e-3}) {
      for (double sigma : {0.0, 1e-9, -1e-6, 1e-4, -1e-3, 1e-2, 0.7}) {
        tangents.push_back(TangentWithAngle<G>(theta, sigma));
      }
    }
    for (int i = 0; i < num_random; ++i) tangents.push_back(RandomTangent<G>(&rng_, max_angle));
    return tangents;
  }
  template <typename G>
  std::vector<G> Elements(int num_random = 64) {
    std::vector<G> elements;
    for (const auto& xi : Tangents<G>(num_random)) elements.push_back(G::Exp(xi));
    return elements;
  }
  torch::Tensor Tangent(const torch::Tensor& stacked) const { return stacked.to(Options()); }

  std::mt19937 rng_{4242};
};

std::string CaseName(const ::testing::TestParamInfo<TensorCase>& info) {
  return std::string(info.param.cuda ? "Cuda" : "Cpu") +
         (info.param.dtype == torch::kFloat32 ? "Float" : "Double");
}

INSTANTIATE_TEST_SUITE_P(DevicesAndDtypes, LieTensorTest,
                         ::testing::Values(TensorCase{torch::kFloat32, false},
                                           TensorCase{torch::kFloat64, false},
                                           TensorCase{torch::kFloat32, true},
                                           TensorCase{torch::kFloat64, true}),
                         CaseName);

// ---- Exp / Log --------------------------------------------------------------------------------------------

TEST_P(LieTensorTest, So3ExpAndLogMatchEigen) {
  std::vector<Eigen::Vector3d> tangents;
  std::vector<Eigen::Matrix3d> matrices;
  for (const auto& xi : Tangents<So3d>()) {
    tangents.push_back(xi);
    matrices.push_back(So3d::Exp(xi).Matrix());
  }
  const torch::Tensor q = lie::So3Exp(Tangent(Stack(tangents)));
  EXPECT_EQ(q.device().type(), Options().device().type());
  EXPECT_EQ(q.scalar_type(), GetParam().dtype);
  EXPECT_LT(MaxDiff(lie::So3ToMatrix(q), Stack(matrices)), Tol());
  EXPECT_LT(MaxDiff(lie::So3Log(q), Stack(tangents)), IsFloat() ? 2e-4 : 1e-9);
}

TEST_P(LieTensorTest, Se3ExpMatchesEigen) {
  std::vector<Eigen::Matrix<double, 6, 1>> tangents;
  std::vector<Eigen::Matrix4d> matrices;
  for (const auto& xi : Tangents<Se3d>()) {
    tangents.push_back(xi);
    matrices.push_back(Se3d::Exp(xi).Matrix());
  }
  const torch::Tensor poses = lie::Se3Exp(Tangent(Stack(tangents)));
  ASSERT_EQ(poses.sizes(), (std::vector<int64_t>{static_cast<int64_t>(tangents.size()), 7}));
  EXPECT_LT(MaxDiff(lie::Se3ToMatrix(poses), Stack(matrices)), 4 * Tol());
}

TEST_P(LieTensorTest, Se3LogMatchesEigen) {
  const auto elements = Elements<Se3d>();
  std::vector<Eigen::Matrix<double, 6, 1>> logs;
  for (const Se3d& g : elements) logs.push_back(g.Log());
  const torch::Tensor log = lie::Se3Log(lie::Se3ToTensor(elements, Options()));
  // Near pi the float32 rounding of the quaternion moves the angle by ~eps / sin(theta / 2) / w.
  EXPECT_LT(MaxDiff(log, Stack(logs)), IsFloat() ? 5e-4 : 1e-9);
  EXPECT_LT(
      MaxDiff(lie::Se3ToMatrix(lie::Se3Exp(log)), lie::Se3ToMatrix(lie::Se3ToTensor(elements, Options()))),
      8 * Tol());
}

TEST_P(LieTensorTest, Sim3ExpMatchesEigen) {
  std::vector<Eigen::Matrix<double, 7, 1>> tangents;
  std::vector<Eigen::Matrix4d> matrices;
  for (const auto& xi : Tangents<Sim3d>()) {
    tangents.push_back(xi);
    matrices.push_back(Sim3d::Exp(xi).Matrix());
  }
  const torch::Tensor poses = lie::Sim3Exp(Tangent(Stack(tangents)));
  EXPECT_LT(MaxDiff(lie::Sim3ToMatrix(poses), Stack(matrices)), 10 * Tol());
}

TEST_P(LieTensorTest, Sim3LogMatchesEigen) {
  const auto elements = Elements<Sim3d>();
  std::vector<Eigen::Matrix<double, 7, 1>> logs;
  for (const Sim3d& g : elements) logs.push_back(g.Log());
  const torch::Tensor log = lie::Sim3Log(lie::Sim3ToTensor(elements, Options()));
  EXPECT_LT(MaxDiff(log, Stack(logs)), IsFloat() ? 5e-4 : 1e-9);
}

TEST_P(LieTensorTest, FloatResultsAgreeWithDouble) {
  const auto xi = Stack(Tangents<Sim3d>());
  const torch::TensorOptions options = Options();
  const torch::Tensor f = xi.to(options.dtype(torch::kFloat32));
  const torch::Tensor d = xi.to(options.dtype(torch::kFloat64));
  EXPECT_LT(MaxDiff(lie::Sim3ToMatrix(lie::Sim3Exp(f)), lie::Sim3ToMatrix(lie::Sim3Exp(d))), 1e-4);
  const torch::Tensor xi6 = xi.narrow(-1, 0, 6);
  EXPECT_LT(MaxDiff(lie::Se3ToMatrix(lie::Se3Exp(xi6.to(options.dtype(torch::kFloat32)))),
                    lie::Se3ToMatrix(lie::Se3Exp(xi6.to(options.dtype(torch::kFloat64))))),
            2e-5);
  const torch::Tensor poses = lie::Sim3Exp(d);
  EXPECT_LT(MaxDiff(lie::Sim3Log(poses.to(torch::kFloat32)), lie::Sim3Log(poses)), 5e-4);
}

// ---- Compose / Inverse / Act with broadcasting ------------------------------------------------------------

TEST_P(LieTensorTest, Se3ComposeAndInverseMatchEigenWithBroadcasting) {
  const auto a = Elements<Se3d>(6);
  std::vector<Se3d> b(a.rbegin(), a.rbegin() + 5);
  const int64_t n = a.size(), m = b.size();
  const torch::Tensor ta = lie::Se3ToTensor(a, Options()).view({n, 1, 7});
  const torch::Tensor tb = lie::Se3ToTensor(b, Options()).view({1, m, 7});
  const torch::Tensor composed = lie::Se3Compose(ta, tb);
  ASSERT_EQ(composed.sizes(), (std::vector<int64_t>{n, m, 7}));
  std::vector<Eigen::Matrix4d> expected;
  for (const Se3d& x : a) {
    for (const Se3d& y : b) expected.push_back((x * y).Matrix());
  }
  EXPECT_LT(MaxDiff(lie::Se3ToMatrix(composed).view({n * m, 4, 4}), Stack(expected)), 20 * Tol());

  std::vector<Eigen::Matrix4d> inverses;
  for (const Se3d& x : a) inverses.push_back(x.Inverse().Matrix());
  EXPECT_LT(MaxDiff(lie::Se3ToMatrix(lie::Se3Inverse(ta)).view({n, 4, 4}), Stack(inverses)), 20 * Tol());
  const torch::Tensor identity = lie::Se3Compose(ta, lie::Se3Inverse(ta));
  EXPECT_LT(MaxDiff(identity, lie::Se3Identity({n, 1}, Options())), 10 * Tol());
}

TEST_P(LieTensorTest, Sim3ComposeAndInverseMatchEigenWithBroadcasting) {
  const auto a = Elements<Sim3d>(6);
  std::vector<Sim3d> b(a.rbegin(), a.rbegin() + 4);
  const int64_t n = a.size(), m = b.size();
  const torch::Tensor ta = lie::Sim3ToTensor(a, Options()).view({n, 1, 8});
  const torch::Tensor tb = lie::Sim3ToTensor(b, Options()).view({1, m, 8});
  const torch::Tensor composed = lie::Sim3Compose(ta, tb);
  ASSERT_EQ(composed.sizes(), (std::vector<int64_t>{n, m, 8}));
  std::vector<Eigen::Matrix4d> expected;
  for (const Sim3d& x : a) {
    for (const Sim3d& y : b) expected.push_back((x * y).Matrix());
  }
  EXPECT_LT(MaxDiff(lie::Sim3ToMatrix(composed).view({n * m, 4, 4}), Stack(expected)), 40 * Tol());
  std::vector<Eigen::Matrix4d> inverses;
  for (const Sim3d& x : a) inverses.push_back(x.Inverse().Matrix());
  EXPECT_LT(MaxDiff(lie::Sim3ToMatrix(lie::Sim3Inverse(ta)).view({n, 4, 4}), Stack(inverses)), 40 * Tol());
  EXPECT_LT(MaxDiff(lie::Sim3Compose(ta, lie::Sim3Inverse(ta)), lie::Sim3Identity({n, 1}, Options())),
            20 * Tol());
}

TEST_P(LieTensorTest, So3ComposeInverseAndActMatchEigen) {
  const auto a = Elements<So3d>(8);
  const int64_t n = a.size();
  const torch::Tensor points = torch::randn({n, 3}, torch::kFloat64) * 2;
  std::vector<Eigen::Vector4d> quaternions;
  std::vector<Eigen::Vector3d> rotated;
  std::vector<Eigen::Matrix3d> squared;
  for (int64_t i = 0; i < n; ++i) {
    quaternions.push_back(a[i].quaternion().coeffs());  // x y z w
    rotated.push_back(a[i] * Element<Eigen::Vector3d>(points, i));
    squared.push_back((a[i] * a[i].Inverse() * a[i] * a[i]).Matrix());
  }
  const torch::Tensor q = Stack(quaternions).to(Options());
  EXPECT_LT(MaxDiff(lie::So3Act(q, points.to(Options())), Stack(rotated)), 10 * Tol());
  const torch::Tensor q2 = lie::So3Compose(lie::So3Compose(lie::So3Compose(q, lie::So3Inverse(q)), q), q);
  EXPECT_LT(MaxDiff(lie::So3ToMatrix(q2), Stack(squared)), 10 * Tol());
}

TEST_P(LieTensorTest, ActBroadcastsPosesOverPoints) {
  // Poses [N, 1, 7] acting on points [N, HW, 3], as in the dense BA's reprojection.
  const auto poses = Elements<Sim3d>(4);
  const int64_t n = poses.size(), hw = 5;
  const torch::Tensor points = torch::randn({n, hw, 3}, torch::kFloat64) * 3;
  std::vector<Eigen::Vector3d> expected_se3, expected_sim3;
  for (int64_t i = 0; i < n; ++i) {
    for (int64_t j = 0; j < hw; ++j) {
      const Eigen::Vector3d x = Element<Eigen::Vector3d>(points[i], j);
      expected_se3.push_back(poses[i].ToSe3() * x);
      expected_sim3.push_back(poses[i] * x);
    }
  }
  const torch::Tensor sim3 = lie::Sim3ToTensor(poses, Options()).unsqueeze(1);
  const torch::Tensor se3 = lie::Sim3ToSe3(sim3);
  const torch::Tensor p = points.to(Options());
  const torch::Tensor y_se3 = lie::Se3Act(se3, p);
  const torch::Tensor y_sim3 = lie::Sim3Act(sim3, p);
  ASSERT_EQ(y_se3.sizes(), (std::vector<int64_t>{n, hw, 3}));
  EXPECT_LT(MaxDiff(y_se3.reshape({n * hw, 3}), Stack(expected_se3)), 20 * Tol());
  EXPECT_LT(MaxDiff(y_sim3.reshape({n * hw, 3}), Stack(expected_sim3)), 40 * Tol());
}

// ---- Adjoint ----------------------------------------------------------------------------------------------

TEST_P(LieTensorTest, Se3AdjointMatchesEigen) {
  const auto poses = Elements<Se3d>(16);
  std::vector<Eigen::Matrix<double, 6, 6>> adjoints;
  std::vector<Eigen::Matrix<double, 6, 1>> xi, a, ad_xi, ad_t_a;
  for (const Se3d& g : poses) {
    xi.push_back(RandomTangent<Se3d>(&rng_));
    a.push_back(RandomTangent<Se3d>(&rng_));
    adjoints.push_back(g.Adjoint());
    ad_xi.push_back(g.Adjoint() * xi.back());
    ad_t_a.push_back(g.Adjoint().transpose() * a.back());
  }
  const torch::Tensor t = lie::Se3ToTensor(poses, Options());
  EXPECT_LT(MaxDiff(lie::Se3Adjoint(t), Stack(adjoints)), 20 * Tol());
  EXPECT_LT(MaxDiff(lie::Se3AdjointTimes(t, Stack(xi).to(Options())), Stack(ad_xi)), 50 * Tol());
  EXPECT_LT(MaxDiff(lie::Se3AdjointTransposeTimes(t, Stack(a).to(Options())), Stack(ad_t_a)), 50 * Tol());
}

TEST_P(LieTensorTest, Sim3AdjointMatchesEigen) {
  const auto poses = Elements<Sim3d>(16);
  std::vector<Eigen::Matrix<double, 7, 7>> adjoints;
  std::vector<Eigen::Matrix<double, 7, 1>> xi, a, ad_xi, ad_t_a;
  for (const Sim3d& g : poses) {
    xi.push_back(RandomTangent<Sim3d>(&rng_));
    a.push_back(RandomTangent<Sim3d>(&rng_));
    adjoints.push_back(g.Adjoint());
    ad_xi.push_back(g.Adjoint() * xi.back());
    ad_t_a.push_back(g.Adjoint().transpose() * a.back());
  }
  const torch::Tensor t = lie::Sim3ToTensor(poses, Options());
  EXPECT_LT(MaxDiff(lie::Sim3Adjoint(t), Stack(adjoints)), 50 * Tol());
  EXPECT_LT(MaxDiff(lie::Sim3AdjointTimes(t, Stack(xi).to(Options())), Stack(ad_xi)), 100 * Tol());
  EXPECT_LT(MaxDiff(lie::Sim3AdjointTransposeTimes(t, Stack(a).to(Options())), Stack(ad_t_a)), 100 * Tol());
}

TEST_P(LieTensorTest, AdjointTransposeBroadcasts) {
  const torch::Tensor poses = lie::Sim3Exp(torch::randn({3, 1, 7}, Options()) * 0.5);
  const torch::Tensor a = torch::randn({3, 4, 7}, Options());
  const torch::Tensor result = lie::Sim3AdjointTransposeTimes(poses, a);
  ASSERT_EQ(result.sizes(), (std::vector<int64_t>{3, 4, 7}));
  const torch::Tensor expected =
      torch::matmul(lie::Sim3Adjoint(poses).transpose(-1, -2), a.unsqueeze(-1)).squeeze(-1);
  EXPECT_LT(MaxDiff(result, expected), 100 * Tol());
  const torch::Tensor xi = torch::randn({3, 4, 7}, Options());
  EXPECT_LT(MaxDiff(lie::Sim3AdjointTimes(poses, xi),
                    torch::matmul(lie::Sim3Adjoint(poses), xi.unsqueeze(-1)).squeeze(-1)),
            100 * Tol());
}

// ---- Action Jacobians -------------------------------------------------------------------------------------

TEST_P(LieTensorTest, ActJacobiansMatchNumericAndEigen) {
  // Numeric Jacobian of Act(Exp(delta) * T, x) w.r.t. delta, in float64 on the same device.
  const torch::TensorOptions d_options = Options().dtype(torch::kFloat64);
  const auto poses = Elements<Sim3d>(8);
  const int64_t n = poses.size();
  const torch::Tensor sim3 = lie::Sim3ToTensor(poses, d_options);
  const torch::Tensor se3 = lie::Sim3ToSe3(sim3);
  const torch::Tensor points = torch::randn({n, 3}, d_options) * 3;
  constexpr double kStep = 1e-6;
  torch::Tensor numeric_se3 = torch::zeros({n, 3, 6}, d_options);
  torch::Tensor numeric_sim3 = torch::zeros({n, 3, 7}, d_options);
  for (int64_t k = 0; k < 7; ++k) {
    torch::Tensor delta = torch::zeros({n, 7}, d_options);
    delta.select(-1, k).fill_(kStep);
    const torch::Tensor plus = lie::Sim3Act(lie::Sim3Compose(lie::Sim3Exp(delta), sim3), points);
    const torch::Tensor minus = lie::Sim3Act(lie::Sim3Compose(lie::Sim3Exp(-delta), sim3), points);
    numeric_sim3.select(-1, k).copy_((plus - minus) / (2 * kStep));
    if (k < 6) {
      const torch::Tensor d6 = delta.narrow(-1, 0, 6);
      const torch::Tensor p6 = lie::Se3Act(lie::Se3Compose(lie::Se3Exp(d6), se3), points);
      const torch::Tensor m6 = lie::Se3Act(lie::Se3Compose(lie::Se3Exp(-d6), se3), points);
      numeric_se3.select(-1, k).copy_((p6 - m6) / (2 * kStep));
    }
  }
  const torch::Tensor jacobian_se3 = lie::Se3ActJacobian(se3.to(Options()), points.to(Options()));
  const torch::Tensor jacobian_sim3 = lie::Sim3ActJacobian(sim3.to(Options()), points.to(Options()));
  ASSERT_EQ(jacobian_se3.sizes(), (std::vector<int64_t>{n, 3, 6}));
  ASSERT_EQ(jacobian_sim3.sizes(), (std::vector<int64_t>{n, 3, 7}));
  const double tolerance = IsFloat() ? 1e-4 : 1e-7;
  EXPECT_LT(MaxDiff(jacobian_se3, numeric_se3), tolerance);
  EXPECT_LT(MaxDiff(jacobian_sim3, numeric_sim3), tolerance);

  std::vector<Eigen::Matrix<double, 3, 7>> eigen_sim3;
  std::vector<Eigen::Matrix<double, 3, 6>> eigen_se3;
  for (int64_t i = 0; i < n; ++i) {
    const Eigen::Vector3d x = Element<Eigen::Vector3d>(points, i);
    eigen_sim3.push_back(ActionJacobianLeft(poses[i], x));
    eigen_se3.push_back(ActionJacobianLeft(poses[i].ToSe3(), x));
  }
  EXPECT_LT(MaxDiff(jacobian_se3, Stack(eigen_se3)), 50 * Tol());
  EXPECT_LT(MaxDiff(jacobian_sim3, Stack(eigen_sim3)), 50 * Tol());
}

TEST_P(LieTensorTest, ActJacobianBroadcastsAndMatchesAtPoint) {
  const torch::Tensor poses = lie::Se3Exp(torch::randn({2, 1, 6}, Options()));
  const torch::Tensor points = torch::randn({2, 6, 3}, Options());
  const torch::Tensor jacobian = lie::Se3ActJacobian(poses, points);
  ASSERT_EQ(jacobian.sizes(), (std::vector<int64_t>{2, 6, 3, 6}));
  EXPECT_EQ(MaxDiff(jacobian, lie::Se3ActJacobianAtPoint(lie::Se3Act(poses, points))), 0.0);
  const torch::Tensor sim3 = lie::Se3ToSim3(poses);
  EXPECT_EQ(MaxDiff(lie::Sim3ActJacobian(sim3, points).narrow(-1, 0, 6), jacobian), 0.0);
}

// ---- Matrices and conversions -----------------------------------------------------------------------------

TEST_P(LieTensorTest, MatrixRoundTripsCoverEveryQuaternionBranch) {
  // Rotations by pi about the axes (w = 0, one of x, y, z dominant) and near-identity ones.
  std::vector<Sim3d> poses;
  const std::vector<Eigen::Vector3d> axes = {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
                                             Eigen::Vector3d::UnitZ(), Eigen::Vector3d(1, 1, 1).normalized()};
  for (const Eigen::Vector3d& axis : axes) {
    for (double angle : {0.0, 1e-7, 1.0, kPi - 1e-6, kPi}) {
      poses.emplace_back(So3d::Exp(angle * axis), Eigen::Vector3d(1, -2, 3), 1.7);
    }
  }
  for (const Sim3d& g : Elements<Sim3d>(32)) poses.push_back(g);
  std::vector<Eigen::Matrix4d> se3_matrices, sim3_matrices;
  for (const Sim3d& g : poses) {
    se3_matrices.push_back(g.ToSe3().Matrix());
    sim3_matrices.push_back(g.Matrix());
  }
  const torch::Tensor se3_m = Stack(se3_matrices).to(Options());
  const torch::Tensor sim3_m = Stack(sim3_matrices).to(Options());
  EXPECT_LT(MaxDiff(lie::Se3ToMatrix(lie::Se3FromMatrix(se3_m)), se3_m), 10 * Tol());
  EXPECT_LT(MaxDiff(lie::Sim3ToMatrix(lie::Sim3FromMatrix(sim3_m)), sim3_m), 20 * Tol());
  // [..., 3, 4] input works as well.
  EXPECT_LT(MaxDiff(lie::Se3ToMatrix(lie::Se3FromMatrix(se3_m.narrow(-2, 0, 3))), se3_m), 10 * Tol());
  const torch::Tensor q = lie::So3FromMatrix(se3_m.narrow(-2, 0, 3).narrow(-1, 0, 3));
  EXPECT_LT(MaxDiff(q.norm(2, -1), torch::ones({static_cast<int64_t>(poses.size())})), 10 * Tol());
}

TEST_P(LieTensorTest, Se3AndSim3ConvertIntoEachOther) {
  const torch::Tensor se3 = lie::Se3Exp(torch::randn({4, 3, 6}, Options()));
  const torch::Tensor sim3 = lie::Se3ToSim3(se3);
  ASSERT_EQ(sim3.sizes(), (std::vector<int64_t>{4, 3, 8}));
  EXPECT_EQ(MaxDiff(sim3.select(-1, 7), torch::ones({4, 3})), 0.0);
  EXPECT_EQ(MaxDiff(lie::Sim3ToSe3(sim3), se3), 0.0);
  // An SE(3) tangent embedded with sigma = 0 exponentiates to the same transform.
  const torch::Tensor xi = torch::randn({5, 6}, Options());
  const torch::Tensor xi7 = torch::cat({xi, torch::zeros({5, 1}, Options())}, -1);
  EXPECT_LT(MaxDiff(lie::Se3ToSim3(lie::Se3Exp(xi)), lie::Sim3Exp(xi7)), 10 * Tol());
}

TEST_P(LieTensorTest, EigenConversionsRoundTrip) {
  const auto se3 = Elements<Se3d>(5);
  const auto sim3 = Elements<Sim3d>(5);
  const torch::Tensor t_se3 = lie::Se3ToTensor(se3, Options());
  const torch::Tensor t_sim3 = lie::Sim3ToTensor(sim3, Options());
  EXPECT_EQ(t_se3.device().type(), Options().device().type());
  const auto back_se3 = lie::Se3FromTensor(t_se3);
  const auto back_sim3 = lie::Sim3FromTensor(t_sim3.view({-1, 1, 8}));
  ASSERT_TRUE(back_se3.ok()) << back_se3.status();
  ASSERT_TRUE(back_sim3.ok()) << back_sim3.status();
  ASSERT_EQ(back_se3->size(), se3.size());
  ASSERT_EQ(back_sim3->size(), sim3.size());
  for (size_t i = 0; i < se3.size(); ++i) {
    EXPECT_LT(testing_util::MaxAbsDiff((*back_se3)[i].Matrix(), se3[i].Matrix()), 4 * Tol());
    EXPECT_LT(testing_util::MaxAbsDiff((*back_sim3)[i].Matrix(), sim3[i].Matrix()), 8 * Tol());
  }
  const torch::Tensor single = lie::Sim3ToTensor(sim3[3], Options());
  ASSERT_EQ(single.sizes(), (std::vector<int64_t>{8}));
  EXPECT_EQ(MaxDiff(single, t_sim3[3]), 0.0);
  EXPECT_EQ(MaxDiff(lie::Se3ToTensor(se3[2], Options()), t_se3[2]), 0.0);
}

TEST_P(LieTensorTest, IdentityIsNeutral) {
  const torch::Tensor poses = lie::Sim3Exp(torch::randn({3, 7}, Options()));
  EXPECT_LT(MaxDiff(lie::Sim3Compose(lie::Sim3Identity({3}, Options()), poses), poses), Tol());
  EXPECT_LT(MaxDiff(lie::Sim3Log(lie::Sim3Identity({2, 2}, Options())), torch::zeros({2, 2, 7})), 1e-12);
  EXPECT_LT(MaxDiff(lie::Se3Log(lie::Se3Identity({1}, Options())), torch::zeros({1, 6})), 1e-12);
}

TEST_P(LieTensorTest, RejectsWrongShapesAndDtypes) {
  EXPECT_THROW(lie::Se3Exp(torch::zeros({4, 7}, Options())), c10::Error);
  EXPECT_THROW(lie::Sim3Log(torch::zeros({4, 7}, Options())), c10::Error);
  EXPECT_THROW(lie::Se3Compose(torch::zeros({4, 7}, Options()), torch::zeros({4, 8}, Options())), c10::Error);
  EXPECT_THROW(lie::Se3Act(lie::Se3Identity({2}, Options()), torch::zeros({2, 4}, Options())), c10::Error);
  EXPECT_THROW(lie::So3FromMatrix(torch::zeros({2, 3, 4}, Options())), c10::Error);
  EXPECT_THROW(lie::Se3Exp(torch::zeros({2, 6}, Options().dtype(torch::kInt32))), c10::Error);
}

// ---- Tensor -> Eigen validation (device-independent) ------------------------------------------------------

TEST(LieTensorConversionTest, FromTensorRejectsBadInput) {
  EXPECT_FALSE(lie::Se3FromTensor(torch::zeros({3, 6})).ok());
  EXPECT_FALSE(lie::Se3FromTensor(torch::Tensor()).ok());
  EXPECT_FALSE(lie::Se3FromTensor(torch::zeros({3, 7}, torch::kInt64)).ok());
  torch::Tensor poses = lie::Se3Identity({3}, torch::kFloat64);
  poses[1][2] = std::numeric_limits<double>::quiet_NaN();
  const auto nan = lie::Se3FromTensor(poses);
  ASSERT_FALSE(nan.ok());
  EXPECT_NE(nan.status().message().find("element 1"), std::string::npos) << nan.status();
  const auto zero_quaternion = lie::Se3FromTensor(torch::zeros({2, 7}));
  ASSERT_FALSE(zero_quaternion.ok());
  EXPECT_NE(zero_quaternion.status().message().find("zero quaternion"), std::string::npos);
  torch::Tensor sim3 = lie::Sim3Identity({2}, torch::kFloat32);
  sim3[1][7] = -1.0;
  const auto negative_scale = lie::Sim3FromTensor(sim3);
  ASSERT_FALSE(negative_scale.ok());
  EXPECT_NE(negative_scale.status().message().find("non-positive scale"), std::string::npos);
  EXPECT_TRUE(lie::Sim3FromTensor(lie::Sim3Identity({2}, torch::kFloat32)).ok());
}

}  // namespace
}  // namespace hislam
