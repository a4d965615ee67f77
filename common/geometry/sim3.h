// Sim(3): similarity transforms x -> s R x + t. Tangent vector [v; omega; sigma] with s = exp(sigma)
// (as in lietorch), used by the loop-closure pose-graph BA to correct scale drift.
#pragma once

#include <cmath>
#include <limits>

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
    xi.template head<3>() = InverseTranslationJacobian(omega, sigma) * translation_;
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
  // Every coefficient finite and the scale positive: a usable similarity.
  bool IsValid() const {
    return translation_.allFinite() && rotation_.quaternion().coeffs().allFinite() && std::isfinite(scale_) &&
           scale_ > Scalar(0);
  }

  template <typename Other>
  Sim3<Other> Cast() const {
    return Sim3<Other>(rotation_.template Cast<Other>(), translation_.template cast<Other>(), Other(scale_));
  }

  // 4x4 algebra element of xi = [v; omega; sigma]: [[Hat(omega) + sigma I, v], [0, 0]], and its inverse.
  static Matrix4 Hat(const Tangent& xi) {
    Matrix4 m = Matrix4::Zero();
    m.template topLeftCorner<3, 3>() =
        So3<Scalar>::Hat(xi.template segment<3>(3)) + xi(6) * Matrix3::Identity();
    m.template topRightCorner<3, 1>() = xi.template head<3>();
    return m;
  }
  static Tangent Vee(const Matrix4& m) {
    Tangent xi;
    const Matrix3 a = m.template topLeftCorner<3, 3>();
    xi.template head<3>() = m.template topRightCorner<3, 1>();
    xi.template segment<3>(3) = So3<Scalar>::Vee(Scalar(0.5) * (a - a.transpose()));
    xi(6) = a.trace() / Scalar(3);
    return xi;
  }

  // Adjoint of the Lie algebra, ad(a) b = Vee([Hat(a), Hat(b)]):
  //   [[Hat(w) + sigma I, Hat(v), -v], [0, Hat(w), 0], [0, 0, 0]].   Ad(Exp(xi)) = exp(ad(xi)).
  static AdjointMatrix AlgebraAdjoint(const Tangent& xi) {
    const Vector3 v = xi.template head<3>();
    const Matrix3 w = So3<Scalar>::Hat(xi.template segment<3>(3));
    AdjointMatrix ad = AdjointMatrix::Zero();
    ad.template block<3, 3>(0, 0) = w + xi(6) * Matrix3::Identity();
    ad.template block<3, 3>(0, 3) = So3<Scalar>::Hat(v);
    ad.template block<3, 1>(0, 6) = -v;
    ad.template block<3, 3>(3, 3) = w;
    return ad;
  }

  // Jacobians of Exp with the same meaning as So3's / Se3's. Jl = sum_k ad(xi)^k / (k+1)!, summed until the
  // terms fall below machine precision (at most kMaxSeriesTerms terms, enough for rotation angle <= pi and
  // |sigma| <= 3 to full precision; pose-graph residuals are far smaller). The inverses are LU inverses of
  // that 7x7 matrix; Jr(xi) = Jl(-xi).
  static AdjointMatrix LeftJacobian(const Tangent& xi) {
    const AdjointMatrix ad = AlgebraAdjoint(xi);
    // The terms shrink by about rho / k once k > rho (the translation part of ad is nilpotent and adds at
    // most a factor k), so stop only past that point.
    const Scalar rho = xi.template segment<3>(3).norm() + std::abs(xi(6));
    AdjointMatrix sum = AdjointMatrix::Identity();
    AdjointMatrix term = AdjointMatrix::Identity();
    for (int k = 1; k <= kMaxSeriesTerms; ++k) {
      term = term * ad / Scalar(k + 1);
      sum += term;
      if (Scalar(k + 1) > Scalar(2) * rho &&
          term.template lpNorm<Eigen::Infinity>() <= std::numeric_limits<Scalar>::epsilon() * Scalar(0.01) *
                                                         sum.template lpNorm<Eigen::Infinity>()) {
        break;
      }
    }
    return sum;
  }
  static AdjointMatrix RightJacobian(const Tangent& xi) { return LeftJacobian(-xi); }
  static AdjointMatrix InverseLeftJacobian(const Tangent& xi) {
    return LeftJacobian(xi).partialPivLu().inverse();
  }
  static AdjointMatrix InverseRightJacobian(const Tangent& xi) { return InverseLeftJacobian(-xi); }

  // W(omega, sigma) = integral_0^1 exp(sigma t) Exp(omega t) dt = a I + b Hat(omega) + c Hat(omega)^2, the
  // map from v to the translation of Exp([v; omega; sigma]). Coefficients in lie_coefficients.h (accurate at
  // every angle and scale, including sigma = 0 and theta = 0).
  static Matrix3 TranslationJacobian(const Vector3& omega, Scalar sigma) {
    const auto k = lie_coefficients::ComputeSim3Coefficients(omega.norm(), sigma);
    const Matrix3 w = So3<Scalar>::Hat(omega);
    return k.a * Matrix3::Identity() + k.b * w + k.c * w * w;
  }
  // W^-1 in closed form (same span {I, W, W^2}); used by Log. Invertible for rotation angle < 2 pi.
  static Matrix3 InverseTranslationJacobian(const Vector3& omega, Scalar sigma) {
    const auto k = lie_coefficients::ComputeSim3Coefficients(omega.norm(), sigma);
    const Matrix3 w = So3<Scalar>::Hat(omega);
    return k.alpha * Matrix3::Identity() + k.beta * w + k.gamma * w * w;
  }

  static constexpr int kMaxSeriesTerms = 80;

 private:
  So3<Scalar> rotation_;
  Vector3 translation_;
  Scalar scale_;
};

using Sim3d = Sim3<double>;
using Sim3f = Sim3<float>;

}  // namespace hislam
