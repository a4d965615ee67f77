// Point-action Jacobians (common/geometry/jacobians.h) against central differences, over SO(3), SE(3),
// Sim(3).
#include "common/geometry/jacobians.h"

#include <gtest/gtest.h>

#include <random>
#include <string>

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

template <typename G>
class ActionJacobianTest : public ::testing::Test {
 protected:
  using Scalar = typename GroupInfo<G>::Scalar;
  using D = typename GroupInfo<G>::Double;
  using TangentD = Eigen::Matrix<double, G::kDoF, 1>;
  // Analytic Jacobians in float are accurate to ~1e-6 of the point's magnitude (here up to ~10).
  static double Tol() { return sizeof(Scalar) == 4 ? 2e-5 : 1e-8; }

  // Poses at random and special angles (including zero, where the series branches are used).
  std::vector<TangentD> Tangents() {
    std::vector<TangentD> tangents;
    for (double theta : {0.0, 1e-9, 1e-3, 0.5, 3.1}) tangents.push_back(TangentWithAngle<G>(theta, 0.3));
    for (int i = 0; i < 30; ++i) tangents.push_back(RandomTangent<G>(&rng_));
    return tangents;
  }
  Eigen::Vector3d RandomPoint() {
    std::uniform_real_distribution<double> uniform(-3.0, 3.0);
    return Eigen::Vector3d(uniform(rng_), uniform(rng_), uniform(rng_));
  }

  std::mt19937 rng_{99};
};

using Groups = ::testing::Types<So3f, So3d, Se3f, Se3d, Sim3f, Sim3d>;
TYPED_TEST_SUITE(ActionJacobianTest, Groups, GroupNames);

TYPED_TEST(ActionJacobianTest, LeftPerturbationMatchesNumeric) {
  using D = typename TestFixture::D;
  using TangentD = typename TestFixture::TangentD;
  using Scalar = typename TestFixture::Scalar;
  for (const TangentD& xi : this->Tangents()) {
    const D pose = D::Exp(xi);
    const Eigen::Vector3d x = this->RandomPoint();
    const auto numeric =
        NumericJacobian<3>([&](const TangentD& delta) -> Eigen::Vector3d { return D::Exp(delta) * pose * x; },
                           TangentD::Zero().eval());
    const TypeParam pose_s = ExpOf<TypeParam>(xi);
    EXPECT_LT(MaxAbsDiff(ActionJacobianLeft(pose_s, x.cast<Scalar>().eval()), numeric), this->Tol())
        << xi.transpose();
  }
}

TYPED_TEST(ActionJacobianTest, RightPerturbationMatchesNumeric) {
  using D = typename TestFixture::D;
  using TangentD = typename TestFixture::TangentD;
  using Scalar = typename TestFixture::Scalar;
  for (const TangentD& xi : this->Tangents()) {
    const D pose = D::Exp(xi);
    const Eigen::Vector3d x = this->RandomPoint();
    const auto numeric =
        NumericJacobian<3>([&](const TangentD& delta) -> Eigen::Vector3d { return pose * D::Exp(delta) * x; },
                           TangentD::Zero().eval());
    const TypeParam pose_s = ExpOf<TypeParam>(xi);
    EXPECT_LT(MaxAbsDiff(ActionJacobianRight(pose_s, x.cast<Scalar>().eval()), numeric), this->Tol())
        << xi.transpose();
  }
}

TYPED_TEST(ActionJacobianTest, PointJacobianMatchesNumeric) {
  using D = typename TestFixture::D;
  using TangentD = typename TestFixture::TangentD;
  for (const TangentD& xi : this->Tangents()) {
    const D pose = D::Exp(xi);
    const Eigen::Vector3d x = this->RandomPoint();
    const auto numeric =
        NumericJacobian<3>([&](const Eigen::Vector3d& p) -> Eigen::Vector3d { return pose * p; }, x);
    EXPECT_LT(MaxAbsDiff(PointJacobian(ExpOf<TypeParam>(xi)), numeric), this->Tol()) << xi.transpose();
  }
}

TYPED_TEST(ActionJacobianTest, RightJacobianIsLeftJacobianTimesAdjoint) {
  using TangentD = typename TestFixture::TangentD;
  using Scalar = typename TestFixture::Scalar;
  for (const TangentD& xi : this->Tangents()) {
    const TypeParam pose = ExpOf<TypeParam>(xi);
    const Eigen::Matrix<Scalar, 3, 1> x = this->RandomPoint().template cast<Scalar>();
    EXPECT_LT(MaxAbsDiff(ActionJacobianRight(pose, x), ActionJacobianLeft(pose, x) * pose.Adjoint()),
              this->Tol());
  }
}

TEST(ActionJacobianTest, AtPointVariantsUseTheTransformedPoint) {
  const Sim3d pose =
      Sim3d::Exp((Eigen::Matrix<double, 7, 1>() << 0.5, -1, 2, 0.3, 0.1, -0.4, 0.2).finished());
  const Eigen::Vector3d x(1.0, 2.0, -0.5);
  EXPECT_EQ(Sim3ActionJacobianLeftAtPoint<double>(pose * x), ActionJacobianLeft(pose, x));
  EXPECT_EQ(Se3ActionJacobianLeftAtPoint<double>(pose.ToSe3() * x), ActionJacobianLeft(pose.ToSe3(), x));
  EXPECT_EQ(So3ActionJacobianLeftAtPoint<double>(pose.rotation() * x),
            ActionJacobianLeft(pose.rotation(), x));
  // The first six columns of the Sim(3) Jacobian at a point are the SE(3) one.
  EXPECT_EQ(Sim3ActionJacobianLeftAtPoint<double>(x).leftCols<6>(), Se3ActionJacobianLeftAtPoint<double>(x));
}

}  // namespace
}  // namespace hislam
