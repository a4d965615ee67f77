// Helpers shared by the geometry tests: group traits for typed tests, random elements, numeric Jacobians.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <random>
#include <string>

#include "common/geometry/se3.h"
#include "common/geometry/sim3.h"
#include "common/geometry/so3.h"

namespace hislam {
namespace testing_util {

template <typename G>
struct GroupInfo;

template <typename S>
struct GroupInfo<So3<S>> {
  using Scalar = S;
  using Double = So3<double>;
  template <typename T>
  using As = So3<T>;
  static constexpr int kRotationOffset = 0;
  static constexpr int kScaleIndex = -1;
  static constexpr const char* kName = "So3";
};
template <typename S>
struct GroupInfo<Se3<S>> {
  using Scalar = S;
  using Double = Se3<double>;
  template <typename T>
  using As = Se3<T>;
  static constexpr int kRotationOffset = 3;
  static constexpr int kScaleIndex = -1;
  static constexpr const char* kName = "Se3";
};
template <typename S>
struct GroupInfo<Sim3<S>> {
  using Scalar = S;
  using Double = Sim3<double>;
  template <typename T>
  using As = Sim3<T>;
  static constexpr int kRotationOffset = 3;
  static constexpr int kScaleIndex = 6;
  static constexpr const char* kName = "Sim3";
};

// Absolute tolerance for results of order one computed in Scalar.
template <typename Scalar>
double Tolerance() {
  return sizeof(Scalar) == 4 ? 2e-5 : 1e-11;
}

// Random tangent vector of G (as double): translation part in [-2, 2]^3, rotation angle uniform in
// [0, max_angle), log-scale in [-1, 1].
template <typename G>
Eigen::Matrix<double, G::kDoF, 1> RandomTangent(std::mt19937* rng, double max_angle = 3.0) {
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  std::uniform_real_distribution<double> angle(0.0, max_angle);
  Eigen::Matrix<double, G::kDoF, 1> xi;
  for (int i = 0; i < G::kDoF; ++i) xi(i) = 2.0 * uniform(*rng);
  Eigen::Vector3d axis(uniform(*rng), uniform(*rng), uniform(*rng));
  axis = axis.norm() > 1e-3 ? axis.normalized() : Eigen::Vector3d::UnitX();
  xi.template segment<3>(GroupInfo<G>::kRotationOffset) = angle(*rng) * axis;
  if (GroupInfo<G>::kScaleIndex >= 0) xi(GroupInfo<G>::kScaleIndex) = uniform(*rng);
  return xi;
}

// Tangent vector with rotation angle theta about a fixed oblique axis and (for Sim3) log-scale sigma.
template <typename G>
Eigen::Matrix<double, G::kDoF, 1> TangentWithAngle(double theta, double sigma = 0.0) {
  Eigen::Matrix<double, G::kDoF, 1> xi;
  for (int i = 0; i < G::kDoF; ++i) xi(i) = 0.3 + 0.2 * i;
  xi.template segment<3>(GroupInfo<G>::kRotationOffset) =
      theta * Eigen::Vector3d(1.0, -2.0, 0.5).normalized();
  if (GroupInfo<G>::kScaleIndex >= 0) xi(GroupInfo<G>::kScaleIndex) = sigma;
  return xi;
}

template <typename G>
G ExpOf(const Eigen::Matrix<double, G::kDoF, 1>& xi) {
  return G::Exp(xi.template cast<typename GroupInfo<G>::Scalar>());
}

// Central-difference Jacobian of f: R^N -> R^M at x, in double.
template <int M, int N, typename F>
Eigen::Matrix<double, M, N> NumericJacobian(const F& f, const Eigen::Matrix<double, N, 1>& x,
                                            double step = 1e-6) {
  Eigen::Matrix<double, M, N> jacobian;
  for (int i = 0; i < N; ++i) {
    Eigen::Matrix<double, N, 1> plus = x, minus = x;
    plus(i) += step;
    minus(i) -= step;
    jacobian.col(i) = (f(plus) - f(minus)) / (2.0 * step);
  }
  return jacobian;
}

// Largest absolute difference between two matrices of the same size (any scalar types).
template <typename A, typename B>
double MaxAbsDiff(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) {
  return (a.template cast<double>() - b.template cast<double>()).cwiseAbs().maxCoeff();
}

// Typed-test name generator: "So3f", "Se3d", ...
class GroupNames {
 public:
  template <typename G>
  static std::string GetName(int) {
    return std::string(GroupInfo<G>::kName) + (sizeof(typename GroupInfo<G>::Scalar) == 4 ? "f" : "d");
  }
};

}  // namespace testing_util
}  // namespace hislam
