// SE(3): rigid transforms x -> R x + t. Tangent vector xi = [v; omega] (translation part first, as in
// DROID-SLAM / lietorch), so Exp([v; 0]) is a pure translation by v.
#pragma once

#include "common/geometry/so3.h"

namespace hislam {

template <typename Scalar>
class Se3 {
 public:
  using Vector3 = Eigen::Matrix<Scalar, 3, 1>;
  using Matrix3 = Eigen::Matrix<Scalar, 3, 3>;
  using Matrix4 = Eigen::Matrix<Scalar, 4, 4>;
  using Tangent = Eigen::Matrix<Scalar, 6, 1>;
  using AdjointMatrix = Eigen::Matrix<Scalar, 6, 6>;
  static constexpr int kDoF = 6;

  Se3() : translation_(Vector3::Zero()) {}
  Se3(const So3<Scalar>& rotation, const Vector3& translation)
      : rotation_(rotation), translation_(translation) {}
  Se3(const Eigen::Quaternion<Scalar>& rotation, const Vector3& translation)
      : rotation_(rotation), translation_(translation) {}
  // The upper-left block must be a rotation; the last row is ignored.
  static Se3 FromMatrix(const Matrix4& m) {
    return Se3(So3<Scalar>::FromMatrix(m.template topLeftCorner<3, 3>()), m.template topRightCorner<3, 1>());
  }

  static Se3 Exp(const Tangent& xi) {
    const Vector3 v = xi.template head<3>();
    const Vector3 omega = xi.template tail<3>();
    return Se3(So3<Scalar>::Exp(omega), LeftJacobianSo3(omega) * v);
  }

  Tangent Log() const {
    const Vector3 omega = rotation_.Log();
    Tangent xi;
    xi.template head<3>() = InverseLeftJacobianSo3(omega) * translation_;
    xi.template tail<3>() = omega;
    return xi;
  }

  Se3 Inverse() const {
    const So3<Scalar> inverse_rotation = rotation_.Inverse();
    return Se3(inverse_rotation, -(inverse_rotation * translation_));
  }
  Se3 operator*(const Se3& other) const {
    return Se3(rotation_ * other.rotation_, rotation_ * other.translation_ + translation_);
  }
  Vector3 operator*(const Vector3& point) const { return rotation_ * point + translation_; }

  // Adjoint for xi = [v; omega]: Exp(Adj() * xi) = T Exp(xi) T^-1.
  AdjointMatrix Adjoint() const {
    const Matrix3 r = rotation_.Matrix();
    AdjointMatrix adjoint = AdjointMatrix::Zero();
    adjoint.template topLeftCorner<3, 3>() = r;
    adjoint.template topRightCorner<3, 3>() = So3<Scalar>::Hat(translation_) * r;
    adjoint.template bottomRightCorner<3, 3>() = r;
    return adjoint;
  }

  Matrix4 Matrix() const {
    Matrix4 m = Matrix4::Identity();
    m.template topLeftCorner<3, 3>() = rotation_.Matrix();
    m.template topRightCorner<3, 1>() = translation_;
    return m;
  }

  const So3<Scalar>& rotation() const { return rotation_; }
  const Vector3& translation() const { return translation_; }
  So3<Scalar>& rotation() { return rotation_; }
  Vector3& translation() { return translation_; }
  // Every coefficient finite (the check inputs from outside need before they are used).
  bool AllFinite() const { return translation_.allFinite() && rotation_.quaternion().coeffs().allFinite(); }

  template <typename Other>
  Se3<Other> Cast() const {
    return Se3<Other>(rotation_.template Cast<Other>(), translation_.template cast<Other>());
  }

  // 4x4 algebra element of xi = [v; omega]: [[Hat(omega), v], [0, 0]], and its inverse.
  static Matrix4 Hat(const Tangent& xi) {
    Matrix4 m = Matrix4::Zero();
    m.template topLeftCorner<3, 3>() = So3<Scalar>::Hat(xi.template tail<3>());
    m.template topRightCorner<3, 1>() = xi.template head<3>();
    return m;
  }
  static Tangent Vee(const Matrix4& m) {
    Tangent xi;
    xi.template head<3>() = m.template topRightCorner<3, 1>();
    xi.template tail<3>() = So3<Scalar>::Vee(m.template topLeftCorner<3, 3>());
    return xi;
  }

  // Adjoint of the Lie algebra, ad(a) b = Vee(Hat(a) Hat(b) - Hat(b) Hat(a)):
  //   ad([v; w]) = [[Hat(w), Hat(v)], [0, Hat(w)]],   Ad(Exp(xi)) = exp(ad(xi)).
  static AdjointMatrix AlgebraAdjoint(const Tangent& xi) {
    AdjointMatrix ad = AdjointMatrix::Zero();
    const Matrix3 w = So3<Scalar>::Hat(xi.template tail<3>());
    ad.template topLeftCorner<3, 3>() = w;
    ad.template topRightCorner<3, 3>() = So3<Scalar>::Hat(xi.template head<3>());
    ad.template bottomRightCorner<3, 3>() = w;
    return ad;
  }

  // Jacobians of Exp with the same meaning as So3's (Exp(xi + d) ~ Exp(Jl d) Exp(xi) = Exp(xi) Exp(Jr d), and
  // the inverses for Log). Closed form Jl = [[J, Q], [0, J]] with J the SO(3) left Jacobian and Q(v, omega)
  // from Barfoot, "State Estimation for Robotics", eq. 7.86 (his xi = [rho; phi] is our [v; omega]); Jr(xi) =
  // Jl(-xi), Jl^-1 = [[J^-1, -J^-1 Q J^-1], [0, J^-1]]. The pose-graph BA uses InverseRightJacobian of the
  // relative-pose residual. The inverses are singular at rotation angle 2 pi.
  static AdjointMatrix LeftJacobian(const Tangent& xi) {
    const Vector3 omega = xi.template tail<3>();
    const Matrix3 j = So3<Scalar>::LeftJacobian(omega);
    AdjointMatrix jacobian = AdjointMatrix::Zero();
    jacobian.template topLeftCorner<3, 3>() = j;
    jacobian.template topRightCorner<3, 3>() = QMatrix(xi.template head<3>(), omega);
    jacobian.template bottomRightCorner<3, 3>() = j;
    return jacobian;
  }
  static AdjointMatrix RightJacobian(const Tangent& xi) { return LeftJacobian(-xi); }
  static AdjointMatrix InverseLeftJacobian(const Tangent& xi) {
    const Vector3 omega = xi.template tail<3>();
    const Matrix3 j_inv = So3<Scalar>::InverseLeftJacobian(omega);
    AdjointMatrix jacobian = AdjointMatrix::Zero();
    jacobian.template topLeftCorner<3, 3>() = j_inv;
    jacobian.template topRightCorner<3, 3>() = -j_inv * QMatrix(xi.template head<3>(), omega) * j_inv;
    jacobian.template bottomRightCorner<3, 3>() = j_inv;
    return jacobian;
  }
  static AdjointMatrix InverseRightJacobian(const Tangent& xi) { return InverseLeftJacobian(-xi); }

  // The off-diagonal block of the SE(3) left Jacobian (Barfoot eq. 7.86), with cancellation-free
  // coefficients.
  static Matrix3 QMatrix(const Vector3& v, const Vector3& omega) {
    const Scalar theta = omega.norm();
    const Matrix3 p = So3<Scalar>::Hat(omega);
    const Matrix3 r = So3<Scalar>::Hat(v);
    const Matrix3 pr = p * r;
    const Matrix3 rp = r * p;
    const Matrix3 prp = pr * p;
    return Scalar(0.5) * r + lie_coefficients::Sin3(theta) * (pr + rp + prp) +
           lie_coefficients::Q2(theta) * (p * pr + rp * p - Scalar(3) * prp) +
           lie_coefficients::Q3(theta) * (prp * p + p * prp);
  }

  // SO(3) left Jacobian and its inverse; kept for callers that use these names (So3 has the full set).
  static Matrix3 LeftJacobianSo3(const Vector3& omega) { return So3<Scalar>::LeftJacobian(omega); }
  static Matrix3 InverseLeftJacobianSo3(const Vector3& omega) {
    return So3<Scalar>::InverseLeftJacobian(omega);
  }

 private:
  So3<Scalar> rotation_;
  Vector3 translation_;
};

using Se3d = Se3<double>;
using Se3f = Se3<float>;

}  // namespace hislam
