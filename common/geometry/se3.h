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

  template <typename Other>
  Se3<Other> Cast() const {
    return Se3<Other>(rotation_.template Cast<Other>(), translation_.template cast<Other>());
  }

  // Left Jacobian of SO(3), V(omega) = sum_k Hat(omega)^k / (k+1)!; maps v to the translation of Exp([v; omega]).
  static Matrix3 LeftJacobianSo3(const Vector3& omega) {
    const Scalar theta_sq = omega.squaredNorm();
    const Scalar theta = std::sqrt(theta_sq);
    const Matrix3 w = So3<Scalar>::Hat(omega);
    Scalar a, b;  // V = I + a W + b W^2
    if (theta < So3<Scalar>::SmallAngle()) {
      a = Scalar(0.5) - theta_sq / Scalar(24);
      b = Scalar(1) / Scalar(6) - theta_sq / Scalar(120);
    } else {
      a = (Scalar(1) - std::cos(theta)) / theta_sq;
      b = (theta - std::sin(theta)) / (theta_sq * theta);
    }
    return Matrix3::Identity() + a * w + b * w * w;
  }

  static Matrix3 InverseLeftJacobianSo3(const Vector3& omega) {
    const Scalar theta_sq = omega.squaredNorm();
    const Scalar theta = std::sqrt(theta_sq);
    const Matrix3 w = So3<Scalar>::Hat(omega);
    Scalar b;  // V^-1 = I - W / 2 + b W^2
    if (theta < So3<Scalar>::SmallAngle()) {
      b = Scalar(1) / Scalar(12) + theta_sq / Scalar(720);
    } else {
      b = (Scalar(1) - theta * std::sin(theta) / (Scalar(2) * (Scalar(1) - std::cos(theta)))) / theta_sq;
    }
    return Matrix3::Identity() - Scalar(0.5) * w + b * w * w;
  }

 private:
  So3<Scalar> rotation_;
  Vector3 translation_;
};

using Se3d = Se3<double>;
using Se3f = Se3<float>;

}  // namespace hislam
