// SO(3): 3D rotations stored as unit quaternions. Scalar (Eigen) form; the batched libtorch form with the
// same conventions lives in lie_tensor.h.
//
// Conventions (shared by So3, Se3, Sim3 and the tensor functions):
//   - Exp/Log map between the group and its tangent vector (rotation vector omega for SO(3)).
//   - Composition a * b applies b first, then a; transforms are named target_from_source.
//   - Perturbations: "left" means T <- Exp(delta) * T, "right" means T <- T * Exp(delta).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

#include "common/geometry/lie_coefficients.h"

namespace hislam {

template <typename Scalar>
class So3 {
 public:
  using Vector3 = Eigen::Matrix<Scalar, 3, 1>;
  using Matrix3 = Eigen::Matrix<Scalar, 3, 3>;
  using Quaternion = Eigen::Quaternion<Scalar>;
  using Tangent = Vector3;
  static constexpr int kDoF = 3;

  So3() : quaternion_(Quaternion::Identity()) {}
  // The quaternion is normalised; it must not be zero.
  explicit So3(const Quaternion& quaternion) : quaternion_(quaternion.normalized()) {}
  // The matrix must be a rotation (orthonormal, det +1) up to rounding.
  static So3 FromMatrix(const Matrix3& rotation) { return So3(Quaternion(rotation)); }

  static So3 Exp(const Tangent& omega) {
    const Scalar theta = omega.norm();
    const Scalar real = std::cos(Scalar(0.5) * theta);
    const Scalar imag_factor = lie_coefficients::HalfSinc(theta);  // sin(theta/2) / theta, series near 0
    return So3(Quaternion(real, imag_factor * omega.x(), imag_factor * omega.y(), imag_factor * omega.z()));
  }

  // Rotation vector with angle in [0, pi].
  Tangent Log() const {
    Quaternion q = quaternion_;
    if (q.w() < Scalar(0)) q.coeffs() = -q.coeffs();  // the same rotation, angle <= pi
    const Vector3 imag = q.vec();
    const Scalar imag_norm = imag.norm();
    Scalar factor;
    if (imag_norm < SmallAngle()) {
      // 2 atan(n / w) / n ~ 2 / w (1 - n^2 / (3 w^2))
      const Scalar w_sq = q.w() * q.w();
      factor = Scalar(2) / q.w() * (Scalar(1) - imag_norm * imag_norm / (Scalar(3) * w_sq));
    } else {
      factor = Scalar(2) * std::atan2(imag_norm, q.w()) / imag_norm;
    }
    return factor * imag;
  }

  static Matrix3 Hat(const Vector3& v) {
    Matrix3 m;
    m << Scalar(0), -v.z(), v.y(), v.z(), Scalar(0), -v.x(), -v.y(), v.x(), Scalar(0);
    return m;
  }
  static Vector3 Vee(const Matrix3& m) { return Vector3(m(2, 1), m(0, 2), m(1, 0)); }

  So3 Inverse() const { return So3(quaternion_.conjugate(), NoNormalize{}); }
  So3 operator*(const So3& other) const { return So3(quaternion_ * other.quaternion_); }
  Vector3 operator*(const Vector3& point) const { return quaternion_ * point; }
  // Adjoint: Exp(Adj() * omega) = R Exp(omega) R^-1.
  Matrix3 Adjoint() const { return Matrix(); }
  // Adjoint of the Lie algebra: ad(a) b = [a, b] = a x b.
  static Matrix3 AlgebraAdjoint(const Tangent& omega) { return Hat(omega); }

  // Jacobians of Exp (Barfoot, "State Estimation for Robotics", Sec. 7.1.3), for small delta:
  //   Exp(omega + delta) ~ Exp(LeftJacobian(omega) delta) Exp(omega)
  //                      = Exp(omega) Exp(RightJacobian(omega) delta),
  //   Log(Exp(delta) R) ~ Log(R) + InverseLeftJacobian(Log(R)) delta,
  //   Log(R Exp(delta)) ~ Log(R) + InverseRightJacobian(Log(R)) delta.
  // Jl = I + (1 - cos t)/t^2 W + (t - sin t)/t^3 W^2 with W = Hat(omega); Jr(omega) = Jl(-omega). The
  // inverses are singular at t = 2 pi (Log returns t <= pi).
  static Matrix3 LeftJacobian(const Tangent& omega) {
    const Scalar theta = omega.norm();
    const Matrix3 w = Hat(omega);
    return Matrix3::Identity() + lie_coefficients::Cos1(theta) * w + lie_coefficients::Sin3(theta) * w * w;
  }
  static Matrix3 RightJacobian(const Tangent& omega) { return LeftJacobian(-omega); }
  static Matrix3 InverseLeftJacobian(const Tangent& omega) {
    const Scalar theta = omega.norm();
    const Matrix3 w = Hat(omega);
    return Matrix3::Identity() - Scalar(0.5) * w + lie_coefficients::InvJ(theta) * w * w;
  }
  static Matrix3 InverseRightJacobian(const Tangent& omega) { return InverseLeftJacobian(-omega); }

  Matrix3 Matrix() const { return quaternion_.toRotationMatrix(); }
  const Quaternion& quaternion() const { return quaternion_; }

  template <typename Other>
  So3<Other> Cast() const {
    return So3<Other>(quaternion_.template cast<Other>());
  }

  // Angle threshold below which Log uses its Taylor expansion (2 atan2(n, w) / n is exact above it). The
  // Jacobian coefficients use the thresholds in lie_coefficients.h.
  static constexpr Scalar SmallAngle() { return sizeof(Scalar) == 4 ? Scalar(1e-4) : Scalar(1e-8); }

 private:
  struct NoNormalize {};
  So3(const Quaternion& q, NoNormalize) : quaternion_(q) {}
  Quaternion quaternion_;
};

using So3d = So3<double>;
using So3f = So3<float>;

}  // namespace hislam
