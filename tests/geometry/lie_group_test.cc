// Generic property tests run over every Lie group (SO(3), SE(3), Sim(3)) in float and double.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "common/geometry/se3.h"
#include "common/geometry/sim3.h"
#include "common/geometry/so3.h"
#include "tests/geometry/lie_test_util.h"

namespace hislam {
namespace {

using testing_util::ExpOf;
using testing_util::GroupInfo;
using testing_util::GroupNames;
using testing_util::MaxAbsDiff;
using testing_util::NumericJacobian;
using testing_util::RandomTangent;
using testing_util::TangentWithAngle;
using testing_util::Tolerance;

constexpr double kPi = 3.14159265358979323846;
constexpr int kNumSamples = 50;

template <typename G>
class LieGroupTest : public ::testing::Test {
 protected:
  using Scalar = typename GroupInfo<G>::Scalar;
  using DoubleGroup = typename GroupInfo<G>::Double;
  using LongGroup = typename GroupInfo<G>::template As<long double>;
  using TangentD = Eigen::Matrix<double, G::kDoF, 1>;
  static constexpr int kDoF = G::kDoF;

  static double Tol() { return Tolerance<Scalar>(); }

  // Angles that exercise every branch: exact zero, far below / at / above the series thresholds of both types
  // (1 for float, 0.1 for double), and close to pi.
  static std::vector<double> SpecialAngles() {
    return {0.0,    1e-12, 1e-9,  1e-6, 1e-4,  1e-3, 1e-2,       0.0999,    0.1,
            0.1001, 0.3,   0.999, 1.0,  1.001, 2.0,  kPi - 1e-2, kPi - 1e-6};
  }
  static std::vector<double> SpecialSigmas() {
    if (GroupInfo<G>::kScaleIndex < 0) return {0.0};
    return {0.0, 1e-9, -1e-6, 1e-5, 1e-4, -1e-3, 1e-2, 0.2, -1.5};
  }

  // Reference matrix exponential of the algebra element, in long double.
  static Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic> ExpReference(const TangentD& xi) {
    const auto hat = LongGroup::Hat(xi.template cast<long double>());
    Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic> m = hat;
    return m.exp();
  }

  // Reference left Jacobian sum_k ad^k / (k+1)!, in long double.
  static Eigen::Matrix<long double, kDoF, kDoF> LeftJacobianReference(const TangentD& xi) {
    using M = Eigen::Matrix<long double, kDoF, kDoF>;
    const M ad = LongGroup::AlgebraAdjoint(xi.template cast<long double>());
    M sum = M::Identity(), term = M::Identity();
    for (int k = 1; k < 120; ++k) {
      term = term * ad / static_cast<long double>(k + 1);
      sum += term;
    }
    return sum;
  }

  std::mt19937 rng_{20240611};
};

using Groups = ::testing::Types<So3f, So3d, Se3f, Se3d, Sim3f, Sim3d>;
TYPED_TEST_SUITE(LieGroupTest, Groups, GroupNames);

TYPED_TEST(LieGroupTest, ExpOfLogReturnsTheElement) {
  for (int i = 0; i < kNumSamples; ++i) {
    const TypeParam g = ExpOf<TypeParam>(RandomTangent<TypeParam>(&this->rng_));
    const TypeParam round_trip = TypeParam::Exp(g.Log());
    EXPECT_LT(MaxAbsDiff(round_trip.Matrix(), g.Matrix()), 4 * this->Tol()) << "sample " << i;
  }
}

TYPED_TEST(LieGroupTest, LogOfExpReturnsTheTangentBelowPi) {
  for (int i = 0; i < kNumSamples; ++i) {
    const auto xi = RandomTangent<TypeParam>(&this->rng_);
    const auto log = ExpOf<TypeParam>(xi).Log();
    // Log near pi is ill-conditioned in float (d theta ~ eps / sin(theta/2) ... fine below 3 rad).
    EXPECT_LT(MaxAbsDiff(log, xi), 20 * this->Tol()) << "sample " << i << " xi " << xi.transpose();
  }
}

TYPED_TEST(LieGroupTest, ExpMatchesMatrixExponentialAtEveryAngle) {
  for (double theta : this->SpecialAngles()) {
    for (double sigma : this->SpecialSigmas()) {
      const auto xi = TangentWithAngle<TypeParam>(theta, sigma);
      const auto reference = this->ExpReference(xi);
      EXPECT_LT(MaxAbsDiff(ExpOf<TypeParam>(xi).Matrix(), reference), 4 * this->Tol())
          << "theta " << theta << " sigma " << sigma;
    }
  }
  for (int i = 0; i < kNumSamples; ++i) {
    const auto xi = RandomTangent<TypeParam>(&this->rng_);
    EXPECT_LT(MaxAbsDiff(ExpOf<TypeParam>(xi).Matrix(), this->ExpReference(xi)), 8 * this->Tol());
  }
}

TYPED_TEST(LieGroupTest, LogInvertsExpAtEveryAngle) {
  for (double theta : this->SpecialAngles()) {
    for (double sigma : this->SpecialSigmas()) {
      const auto xi = TangentWithAngle<TypeParam>(theta, sigma);
      const auto log = ExpOf<TypeParam>(xi).Log();
      // Near pi, a rotation error of eps moves the angle by about eps / sin: allow that in float.
      const double slack = theta > 3.0 ? 50.0 : 4.0;
      EXPECT_LT(MaxAbsDiff(log, xi), slack * this->Tol()) << "theta " << theta << " sigma " << sigma;
    }
  }
}

TYPED_TEST(LieGroupTest, HatAndVeeAreInverse) {
  const auto xi = RandomTangent<TypeParam>(&this->rng_).template cast<typename TestFixture::Scalar>().eval();
  EXPECT_LT(MaxAbsDiff(TypeParam::Vee(TypeParam::Hat(xi)), xi), this->Tol());
}

TYPED_TEST(LieGroupTest, CompositionIsAssociativeAndMatchesMatrices) {
  for (int i = 0; i < kNumSamples; ++i) {
    const TypeParam a = ExpOf<TypeParam>(RandomTangent<TypeParam>(&this->rng_));
    const TypeParam b = ExpOf<TypeParam>(RandomTangent<TypeParam>(&this->rng_));
    const TypeParam c = ExpOf<TypeParam>(RandomTangent<TypeParam>(&this->rng_));
    EXPECT_LT(MaxAbsDiff(((a * b) * c).Matrix(), (a * (b * c)).Matrix()), 20 * this->Tol());
    EXPECT_LT(MaxAbsDiff((a * b).Matrix(), a.Matrix() * b.Matrix()), 20 * this->Tol());
  }
}

TYPED_TEST(LieGroupTest, InverseComposesToIdentity) {
  for (int i = 0; i < kNumSamples; ++i) {
    const TypeParam a = ExpOf<TypeParam>(RandomTangent<TypeParam>(&this->rng_));
    const TypeParam b = ExpOf<TypeParam>(RandomTangent<TypeParam>(&this->rng_));
    const auto identity = TypeParam().Matrix();
    EXPECT_LT(MaxAbsDiff((a * a.Inverse()).Matrix(), identity), 10 * this->Tol());
    EXPECT_LT(MaxAbsDiff((a.Inverse() * a).Matrix(), identity), 10 * this->Tol());
    EXPECT_LT(MaxAbsDiff((a * b).Inverse().Matrix(), (b.Inverse() * a.Inverse()).Matrix()), 20 * this->Tol());
    EXPECT_LT(MaxAbsDiff(a.Inverse().Matrix(), a.Matrix().inverse()), 20 * this->Tol());
  }
}

TYPED_TEST(LieGroupTest, ActionMatchesMatrixAndComposition) {
  using Vector3 = Eigen::Matrix<typename TestFixture::Scalar, 3, 1>;
  for (int i = 0; i < kNumSamples; ++i) {
    const TypeParam a = ExpOf<TypeParam>(RandomTangent<TypeParam>(&this->rng_));
    const TypeParam b = ExpOf<TypeParam>(RandomTangent<TypeParam>(&this->rng_));
    const Vector3 x = Vector3::Random() * 3;
    const auto m = a.Matrix();
    Vector3 via_matrix;
    if constexpr (TypeParam::kDoF == 3) {
      via_matrix = m * x;
    } else {
      via_matrix = (m * x.homogeneous()).template head<3>();
    }
    EXPECT_LT(MaxAbsDiff(a * x, via_matrix), 20 * this->Tol());
    EXPECT_LT(MaxAbsDiff((a * b) * x, a * (b * x)), 50 * this->Tol());
  }
}

TYPED_TEST(LieGroupTest, AdjointConjugatesExp) {
  using Scalar = typename TestFixture::Scalar;
  for (int i = 0; i < kNumSamples; ++i) {
    const TypeParam g = ExpOf<TypeParam>(RandomTangent<TypeParam>(&this->rng_));
    const auto xi = (0.5 * RandomTangent<TypeParam>(&this->rng_, 1.0)).template cast<Scalar>().eval();
    const TypeParam lhs = TypeParam::Exp(g.Adjoint() * xi);
    const TypeParam rhs = g * TypeParam::Exp(xi) * g.Inverse();
    EXPECT_LT(MaxAbsDiff(lhs.Matrix(), rhs.Matrix()), 50 * this->Tol()) << "sample " << i;
  }
}

TYPED_TEST(LieGroupTest, AlgebraAdjointIsTheLieBracketAndGeneratesAdjoint) {
  using Scalar = typename TestFixture::Scalar;
  for (int i = 0; i < 10; ++i) {
    const auto a = RandomTangent<TypeParam>(&this->rng_).template cast<Scalar>().eval();
    const auto b = RandomTangent<TypeParam>(&this->rng_).template cast<Scalar>().eval();
    const auto bracket =
        (TypeParam::Hat(a) * TypeParam::Hat(b) - TypeParam::Hat(b) * TypeParam::Hat(a)).eval();
    EXPECT_LT(MaxAbsDiff(TypeParam::Hat(TypeParam::AlgebraAdjoint(a) * b), bracket), 20 * this->Tol());

    // Ad(Exp(xi)) = exp(ad(xi)).
    const auto xi = RandomTangent<TypeParam>(&this->rng_);
    Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic> ad =
        TestFixture::LongGroup::AlgebraAdjoint(xi.template cast<long double>());
    EXPECT_LT(MaxAbsDiff(ExpOf<TypeParam>(xi).Adjoint(), ad.exp()), 50 * this->Tol());
  }
}

TYPED_TEST(LieGroupTest, CastToOtherScalarKeepsTheElement) {
  const TypeParam g = ExpOf<TypeParam>(RandomTangent<TypeParam>(&this->rng_));
  const auto as_double = g.template Cast<double>();
  const auto as_float = g.template Cast<float>();
  EXPECT_LT(MaxAbsDiff(as_double.Matrix(), g.Matrix()), this->Tol());
  EXPECT_LT(MaxAbsDiff(as_float.Matrix(), g.Matrix()), 1e-5);
  EXPECT_LT(MaxAbsDiff(TypeParam::FromMatrix(g.Matrix()).Matrix(), g.Matrix()), 10 * this->Tol());
}

// ---- Jacobians --------------------------------------------------------------------------------------------

// Numeric Jacobians (central differences in double) of the defining relations:
//   Jl: Log(Exp(xi + d) Exp(xi)^-1),  Jr: Log(Exp(xi)^-1 Exp(xi + d)),
//   Jl^-1: Log(Exp(d) Exp(xi)),       Jr^-1: Log(Exp(xi) Exp(d)).
template <typename G>
struct NumericLieJacobians {
  using D = typename GroupInfo<G>::Double;
  using TangentD = Eigen::Matrix<double, G::kDoF, 1>;
  using Matrix = Eigen::Matrix<double, G::kDoF, G::kDoF>;
  explicit NumericLieJacobians(const TangentD& xi) {
    const D g = D::Exp(xi);
    const D g_inv = g.Inverse();
    const TangentD zero = TangentD::Zero();
    left = NumericJacobian<G::kDoF>([&](const TangentD& d) { return (D::Exp(xi + d) * g_inv).Log(); }, zero);
    right = NumericJacobian<G::kDoF>([&](const TangentD& d) { return (g_inv * D::Exp(xi + d)).Log(); }, zero);
    inverse_left = NumericJacobian<G::kDoF>([&](const TangentD& d) { return (D::Exp(d) * g).Log(); }, zero);
    inverse_right = NumericJacobian<G::kDoF>([&](const TangentD& d) { return (g * D::Exp(d)).Log(); }, zero);
  }
  Matrix left, right, inverse_left, inverse_right;
};

TYPED_TEST(LieGroupTest, JacobiansMatchNumericDifferentiation) {
  using Scalar = typename TestFixture::Scalar;
  // Numeric differentiation in double has error ~1e-9; the float Jacobians are accurate to ~1e-6.
  const double tolerance = sizeof(Scalar) == 4 ? 5e-5 : 1e-7;
  for (int i = 0; i < kNumSamples; ++i) {
    const auto xi = RandomTangent<TypeParam>(&this->rng_, 2.8);
    const auto xi_s = xi.template cast<Scalar>();
    const NumericLieJacobians<TypeParam> numeric(xi);
    EXPECT_LT(MaxAbsDiff(TypeParam::LeftJacobian(xi_s), numeric.left), tolerance) << xi.transpose();
    EXPECT_LT(MaxAbsDiff(TypeParam::RightJacobian(xi_s), numeric.right), tolerance) << xi.transpose();
    EXPECT_LT(MaxAbsDiff(TypeParam::InverseLeftJacobian(xi_s), numeric.inverse_left), tolerance)
        << xi.transpose();
    EXPECT_LT(MaxAbsDiff(TypeParam::InverseRightJacobian(xi_s), numeric.inverse_right), tolerance)
        << xi.transpose();
  }
}

TYPED_TEST(LieGroupTest, JacobiansMatchSeriesReferenceAtEveryAngle) {
  using Scalar = typename TestFixture::Scalar;
  for (double theta : this->SpecialAngles()) {
    for (double sigma : this->SpecialSigmas()) {
      const auto xi = TangentWithAngle<TypeParam>(theta, sigma);
      const auto xi_s = xi.template cast<Scalar>();
      const auto jl = this->LeftJacobianReference(xi);
      const auto jr = this->LeftJacobianReference(-xi);
      const Eigen::Matrix<long double, TestFixture::kDoF, TestFixture::kDoF> jl_inv = jl.inverse();
      const Eigen::Matrix<long double, TestFixture::kDoF, TestFixture::kDoF> jr_inv = jr.inverse();
      // The inverse Jacobians grow like 1 / (2 pi - theta); scale the tolerance with them.
      const double scale = std::max(1.0, static_cast<double>(jl_inv.cwiseAbs().maxCoeff()));
      const double tolerance = 4 * this->Tol() * scale;
      EXPECT_LT(MaxAbsDiff(TypeParam::LeftJacobian(xi_s), jl), tolerance) << theta << " " << sigma;
      EXPECT_LT(MaxAbsDiff(TypeParam::RightJacobian(xi_s), jr), tolerance) << theta << " " << sigma;
      EXPECT_LT(MaxAbsDiff(TypeParam::InverseLeftJacobian(xi_s), jl_inv), tolerance * scale)
          << theta << " " << sigma;
      EXPECT_LT(MaxAbsDiff(TypeParam::InverseRightJacobian(xi_s), jr_inv), tolerance * scale)
          << theta << " " << sigma;
    }
  }
}

TYPED_TEST(LieGroupTest, JacobianTimesInverseIsIdentity) {
  using Scalar = typename TestFixture::Scalar;
  using Matrix = Eigen::Matrix<Scalar, TestFixture::kDoF, TestFixture::kDoF>;
  for (int i = 0; i < kNumSamples; ++i) {
    const auto xi = RandomTangent<TypeParam>(&this->rng_).template cast<Scalar>().eval();
    EXPECT_LT(
        MaxAbsDiff(TypeParam::LeftJacobian(xi) * TypeParam::InverseLeftJacobian(xi), Matrix::Identity()),
        50 * this->Tol());
    EXPECT_LT(
        MaxAbsDiff(TypeParam::RightJacobian(xi) * TypeParam::InverseRightJacobian(xi), Matrix::Identity()),
        50 * this->Tol());
    // Jr = Jl Ad(Exp(-xi))... equivalently Jl = Ad(Exp(xi)) Jr.
    EXPECT_LT(
        MaxAbsDiff(TypeParam::Exp(xi).Adjoint() * TypeParam::RightJacobian(xi), TypeParam::LeftJacobian(xi)),
        50 * this->Tol());
  }
}

// ---- Float against double ---------------------------------------------------------------------------------

TYPED_TEST(LieGroupTest, FloatAgreesWithDouble) {
  using Float = typename GroupInfo<TypeParam>::template As<float>;
  using Double = typename GroupInfo<TypeParam>::template As<double>;
  std::vector<Eigen::Matrix<double, TypeParam::kDoF, 1>> tangents;
  for (double theta : this->SpecialAngles()) {
    for (double sigma : this->SpecialSigmas()) tangents.push_back(TangentWithAngle<TypeParam>(theta, sigma));
  }
  for (int i = 0; i < kNumSamples; ++i) tangents.push_back(RandomTangent<TypeParam>(&this->rng_));
  constexpr double kFloatTolerance = 1e-5;
  for (const auto& xi : tangents) {
    const Float f = Float::Exp(xi.template cast<float>());
    const Double d = Double::Exp(xi);
    EXPECT_LT(MaxAbsDiff(f.Matrix(), d.Matrix()), kFloatTolerance) << xi.transpose();
    EXPECT_LT(MaxAbsDiff(d.template Cast<float>().Log(), d.Log()), xi.norm() > 3.0 ? 1e-3 : 1e-4)
        << xi.transpose();
    EXPECT_LT(MaxAbsDiff(Float::LeftJacobian(xi.template cast<float>()), Double::LeftJacobian(xi)),
              kFloatTolerance)
        << xi.transpose();
    EXPECT_LT(
        MaxAbsDiff(Float::InverseRightJacobian(xi.template cast<float>()), Double::InverseRightJacobian(xi)),
        50 * kFloatTolerance)
        << xi.transpose();
  }
}

// ---- Sim(3) translation Jacobian --------------------------------------------------------------------------

template <typename S>
class Sim3TranslationJacobianTest : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
TYPED_TEST_SUITE(Sim3TranslationJacobianTest, Scalars);

TYPED_TEST(Sim3TranslationJacobianTest, MatchesIntegralAndInverseAtEveryScaleAndAngle) {
  using S = TypeParam;
  const double tolerance = Tolerance<S>();
  // Around the thresholds: r = |(sigma, theta)| of 1e-2 (float) / 1e-5 (double); |sigma| of 1e-2 / 1e-4.
  const std::vector<double> values = {0.0,  1e-12,  1e-7, 9.9e-6,  1e-5, 1.01e-5, 9.9e-5, 1e-4, 1.01e-4,
                                      1e-3, 9.9e-3, 1e-2, 1.01e-2, 0.1,  0.5,     1.0,    2.5};
  const Eigen::Vector3d axis = Eigen::Vector3d(0.2, -0.7, 0.4).normalized();
  for (double theta : values) {
    for (double sigma : values) {
      for (double sign : {1.0, -1.0}) {
        const Eigen::Vector3d omega = theta * axis;
        // Reference: translation column of exp([[Hat(omega) + sigma I, e_k], [0, 0]]) in long double.
        Eigen::Matrix<long double, 4, 4> hat = Eigen::Matrix<long double, 4, 4>::Zero();
        hat.topLeftCorner<3, 3>() =
            So3<long double>::Hat(omega.cast<long double>()) +
            static_cast<long double>(sign * sigma) * Eigen::Matrix<long double, 3, 3>::Identity();
        Eigen::Matrix<long double, 3, 3> reference;
        for (int k = 0; k < 3; ++k) {
          Eigen::Matrix<long double, 4, 4> m = hat;
          m(k, 3) = 1;
          reference.col(k) = Eigen::Matrix<long double, 4, 4>(m.exp()).template topRightCorner<3, 1>();
        }
        const auto w = Sim3<S>::TranslationJacobian(omega.cast<S>(), S(sign * sigma));
        const auto w_inv = Sim3<S>::InverseTranslationJacobian(omega.cast<S>(), S(sign * sigma));
        EXPECT_LT(MaxAbsDiff(w, reference), 4 * tolerance) << "theta " << theta << " sigma " << sign * sigma;
        EXPECT_LT(MaxAbsDiff(w_inv, Eigen::Matrix<long double, 3, 3>(reference.inverse())), 8 * tolerance)
            << "theta " << theta << " sigma " << sign * sigma;
      }
    }
  }
}

// ---- SE(3) closed form against the series -----------------------------------------------------------------

TEST(Se3JacobianTest, ClosedFormEqualsSim3SeriesRestrictedToRigidMotions) {
  // se(3) is the sigma = 0 subalgebra of sim(3): the upper-left 6x6 block of the Sim(3) series Jacobian is
  // the SE(3) Jacobian, which checks Barfoot's closed-form Q block independently of the numeric tests.
  std::mt19937 rng(7);
  for (int i = 0; i < kNumSamples; ++i) {
    Eigen::Matrix<double, 7, 1> xi7 = RandomTangent<Sim3d>(&rng);
    xi7(6) = 0.0;
    const Eigen::Matrix<double, 6, 1> xi6 = xi7.head<6>();
    EXPECT_LT(MaxAbsDiff(Se3d::LeftJacobian(xi6), Sim3d::LeftJacobian(xi7).topLeftCorner<6, 6>()), 1e-12);
    EXPECT_LT(
        MaxAbsDiff(Se3d::InverseLeftJacobian(xi6), Sim3d::InverseLeftJacobian(xi7).topLeftCorner<6, 6>()),
        1e-11);
  }
}

TEST(Se3Test, KeepsTheSo3JacobianAliases) {
  const Eigen::Vector3d omega(0.3, -0.2, 0.9);
  EXPECT_EQ(Se3d::LeftJacobianSo3(omega), So3d::LeftJacobian(omega));
  EXPECT_EQ(Se3d::InverseLeftJacobianSo3(omega), So3d::InverseLeftJacobian(omega));
  // Exp([v; omega]) has translation Jl(omega) v.
  Eigen::Matrix<double, 6, 1> xi;
  xi << 1.0, 2.0, 3.0, omega;
  EXPECT_LT(MaxAbsDiff(Se3d::Exp(xi).translation(), So3d::LeftJacobian(omega) * xi.head<3>()), 1e-15);
}

TEST(Sim3Test, ToSe3DropsTheScale) {
  const Sim3d sim3 = Sim3d::Exp((Eigen::Matrix<double, 7, 1>() << 1, 2, 3, 0.1, 0.2, 0.3, 0.5).finished());
  const Se3d se3 = sim3.ToSe3();
  EXPECT_EQ(se3.translation(), sim3.translation());
  EXPECT_LT(MaxAbsDiff(se3.rotation().Matrix(), sim3.rotation().Matrix()), 1e-15);
  EXPECT_LT(MaxAbsDiff(Sim3d(se3).Matrix(), se3.Matrix()), 1e-15);
}

}  // namespace
}  // namespace hislam
