// Sim(3): similarity transforms x -> s R x + t. Tangent vector [v; omega; sigma] with s = exp(sigma)
// (as in lietorch), used by the loop-closure pose-graph BA to correct scale drift.
#pragma once

#include "common/geometry/se3.h"

namespace hislam {

template <typename Scalar>
class Sim3 {
 public:
  using Vector3 = Eigen::Matrix<Scalar, 3, 1>;
  using Matrix3 = Eigen::Matrix<Scalar, 3, 3>;
  using Matrix4 = Eigen::Matrix<Scalar, 4, 4>;
  using Tangent = Eigen::Matrix<Scalar, 7, 1>;
  using AdjointMatrix = Eigen::Matrix<Scalar, 7, 7>;
  static constexpr int kDoF = 7;

  Sim3() : translation_(Vector3::Zero()), scale_(Scalar(1)) {}
  // scale must be positive.
  Sim3(const So3<Scalar>& rotation, const Vector3& translation, Scalar scale)
      : rotation_(rotation), translation_(translation), scale_(scale) {}
  explicit Sim3(const Se3<Scalar>& rigid) : Sim3(rigid.rotation(), rigid.translation(), Scalar(1)) {}
  // The upper-left block must be s R with s > 0.
  static Sim3 FromMatrix(const Matrix4& m) {
    const Matrix3 sr = m.template topLeftCorner<3, 3>();
    const Scalar scale = std::cbrt(sr.determinant());
    return Sim3(So3<Scalar>::FromMatrix(sr / scale), m.template topRightCorner<3, 1>(), scale);
  }

  static Sim3 Exp(const Tangent& xi) {
    const Vector3 v = xi.template head<3>();
    const Vector3 omega = xi.template segment<3>(3);
    const Scalar sigma = xi(6);
    return Sim3(So3<Scalar>::Exp(omega), TranslationJacobian(omega, sigma) * v, std::exp(sigma));
  }

  Tangent Log() const {
    const Vector3 omega = rotation_.Log();
    const Scalar sigma = std::log(scale_);
    Tangent xi;
    xi.template head<3>() = TranslationJacobian(omega, sigma).partialPivLu().solve(translation_);
    xi.template segment<3>(3) = omega;
    xi(6) = sigma;
    return xi;
  }

  Sim3 Inverse() const {
    const So3<Scalar> inverse_rotation = rotation_.Inverse();
    const Scalar inverse_scale = Scalar(1) / scale_;
    return Sim3(inverse_rotation, -(inverse_scale * (inverse_rotation * translation_)), inverse_scale);
  }
  Sim3 operator*(const Sim3& other) const {
    return Sim3(rotation_ * other.rotation_, scale_ * (rotation_ * other.translation_) + translation_,
                scale_ * other.scale_);
  }
  Vector3 operator*(const Vector3& point) const { return scale_ * (rotation_ * point) + translation_; }

  // Adjoint for [v; omega; sigma]: Exp(Adj() * xi) = T Exp(xi) T^-1.
  AdjointMatrix Adjoint() const {
    const Matrix3 r = rotation_.Matrix();
    AdjointMatrix adjoint = AdjointMatrix::Zero();
    adjoint.template block<3, 3>(0, 0) = scale_ * r;
    adjoint.template block<3, 3>(0, 3) = So3<Scalar>::Hat(translation_) * r;
    adjoint.template block<3, 1>(0, 6) = -translation_;
    adjoint.template block<3, 3>(3, 3) = r;
    adjoint(6, 6) = Scalar(1);
    return adjoint;
  }

  Matrix4 Matrix() const {
    Matrix4 m = Matrix4::Identity();
    m.template topLeftCorner<3, 3>() = scale_ * rotation_.Matrix();
    m.template topRightCorner<3, 1>() = translation_;
    return m;
  }

  // Drops the scale (poses go back to SE(3) after PGBA; depths are rescaled separately).
  Se3<Scalar> ToSe3() const { return Se3<Scalar>(rotation_, translation_); }

  const So3<Scalar>& rotation() const { return rotation_; }
  const Vector3& translation() const { return translation_; }
  Scalar scale() const { return scale_; }

  template <typename Other>
  Sim3<Other> Cast() const {
    return Sim3<Other>(rotation_.template Cast<Other>(), translation_.template cast<Other>(), Other(scale_));
  }

  // W(omega, sigma) = integral_0^1 exp(sigma t) Exp(omega t) dt = a I + b Hat(omega) + c Hat(omega)^2, the map
  // from v to the translation of Exp([v; omega; sigma]).
  static Matrix3 TranslationJacobian(const Vector3& omega, Scalar sigma) {
    const Scalar theta_sq = omega.squaredNorm();
    const Scalar theta = std::sqrt(theta_sq);
    const Scalar small = So3<Scalar>::SmallAngle();
    const Scalar es = std::exp(sigma);
    Scalar a, b, c;
    if (std::abs(sigma) < small) {
      a = Scalar(1) + Scalar(0.5) * sigma;
    } else {
      a = (es - Scalar(1)) / sigma;
    }
    if (theta < small) {
      // integral e^{s t} t dt and integral e^{s t} t^2 / 2 dt
      if (std::abs(sigma) < small) {
        b = Scalar(0.5) + sigma / Scalar(3);
        c = Scalar(1) / Scalar(6) + sigma / Scalar(8);
      } else {
        b = (es * (sigma - Scalar(1)) + Scalar(1)) / (sigma * sigma);
        c = (es * (sigma * sigma - Scalar(2) * sigma + Scalar(2)) - Scalar(2)) / (Scalar(2) * sigma * sigma * sigma);
      }
    } else if (std::abs(sigma) < small) {
      b = (Scalar(1) - std::cos(theta)) / theta_sq;
      c = (theta - std::sin(theta)) / (theta_sq * theta);
    } else {
      const Scalar denom = sigma * sigma + theta_sq;
      const Scalar sin_t = std::sin(theta), cos_t = std::cos(theta);
      b = (es * (sigma * sin_t - theta * cos_t) + theta) / (denom * theta);
      c = (a - (es * (sigma * cos_t + theta * sin_t) - sigma) / denom) / theta_sq;
    }
    const Matrix3 w = So3<Scalar>::Hat(omega);
    return a * Matrix3::Identity() + b * w + c * w * w;
  }

 private:
  So3<Scalar> rotation_;
  Vector3 translation_;
  Scalar scale_;
};

using Sim3d = Sim3<double>;
using Sim3f = Sim3<float>;

}  // namespace hislam
