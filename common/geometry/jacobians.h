// Jacobians of the point action y = T * x used by bundle adjustment (dense BA, PGBA), for SO(3), SE(3),
// Sim(3).
//
// Two perturbations (see so3.h):
//   left:  d(Exp(delta) * T * x) / d(delta) at delta = 0 -- the perturbation lives in T's target frame (world
//          when T = world_from_camera, camera when T = camera_from_world). Depends only on y = T * x.
//   right: d(T * Exp(delta) * x) / d(delta) at delta = 0 -- the perturbation lives in T's source frame.
// The two are related by the adjoint: ActionJacobianRight(T, x) = ActionJacobianLeft(T, x) * T.Adjoint().
// Column order follows the tangent order: SE(3) [v; omega], Sim(3) [v; omega; sigma].
#pragma once

#include <Eigen/Core>

#include "common/geometry/se3.h"
#include "common/geometry/sim3.h"
#include "common/geometry/so3.h"

namespace hislam {

// ---- SO(3): 3x3 -------------------------------------------------------------------------------------------
// Exp(w) y ~ y + w x y = y - Hat(y) w.
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 3> So3ActionJacobianLeftAtPoint(const Eigen::Matrix<Scalar, 3, 1>& point_in_target) {
  return -So3<Scalar>::Hat(point_in_target);
}
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 3> ActionJacobianLeft(const So3<Scalar>& rotation,
                                               const Eigen::Matrix<Scalar, 3, 1>& x) {
  return So3ActionJacobianLeftAtPoint<Scalar>(rotation * x);
}
// R Exp(w) x ~ R (x - Hat(x) w).
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 3> ActionJacobianRight(const So3<Scalar>& rotation,
                                                const Eigen::Matrix<Scalar, 3, 1>& x) {
  return -rotation.Matrix() * So3<Scalar>::Hat(x);
}
// d(R x)/dx = R.
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 3> PointJacobian(const So3<Scalar>& rotation) {
  return rotation.Matrix();
}

// ---- SE(3): 3x6 -------------------------------------------------------------------------------------------
// Exp([v; w]) y ~ y + v + w x y: [I, -Hat(y)].
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 6> Se3ActionJacobianLeftAtPoint(const Eigen::Matrix<Scalar, 3, 1>& point_in_target) {
  Eigen::Matrix<Scalar, 3, 6> jacobian;
  jacobian.template leftCols<3>().setIdentity();
  jacobian.template rightCols<3>() = -So3<Scalar>::Hat(point_in_target);
  return jacobian;
}
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 6> ActionJacobianLeft(const Se3<Scalar>& pose,
                                               const Eigen::Matrix<Scalar, 3, 1>& x) {
  return Se3ActionJacobianLeftAtPoint<Scalar>(pose * x);
}
// T Exp([v; w]) x ~ R (x + v + w x x) + t: R [I, -Hat(x)].
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 6> ActionJacobianRight(const Se3<Scalar>& pose,
                                                const Eigen::Matrix<Scalar, 3, 1>& x) {
  const Eigen::Matrix<Scalar, 3, 3> r = pose.rotation().Matrix();
  Eigen::Matrix<Scalar, 3, 6> jacobian;
  jacobian.template leftCols<3>() = r;
  jacobian.template rightCols<3>() = -r * So3<Scalar>::Hat(x);
  return jacobian;
}
// d(R x + t)/dx = R.
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 3> PointJacobian(const Se3<Scalar>& pose) {
  return pose.rotation().Matrix();
}

// ---- Sim(3): 3x7 ------------------------------------------------------------------------------------------
// Exp([v; w; sigma]) y ~ y + v + w x y + sigma y: [I, -Hat(y), y].
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 7> Sim3ActionJacobianLeftAtPoint(
    const Eigen::Matrix<Scalar, 3, 1>& point_in_target) {
  Eigen::Matrix<Scalar, 3, 7> jacobian;
  jacobian.template leftCols<3>().setIdentity();
  jacobian.template block<3, 3>(0, 3) = -So3<Scalar>::Hat(point_in_target);
  jacobian.col(6) = point_in_target;
  return jacobian;
}
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 7> ActionJacobianLeft(const Sim3<Scalar>& pose,
                                               const Eigen::Matrix<Scalar, 3, 1>& x) {
  return Sim3ActionJacobianLeftAtPoint<Scalar>(pose * x);
}
// T Exp([v; w; sigma]) x ~ s R (x + v + w x x + sigma x) + t: s R [I, -Hat(x), x].
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 7> ActionJacobianRight(const Sim3<Scalar>& pose,
                                                const Eigen::Matrix<Scalar, 3, 1>& x) {
  const Eigen::Matrix<Scalar, 3, 3> sr = pose.scale() * pose.rotation().Matrix();
  Eigen::Matrix<Scalar, 3, 7> jacobian;
  jacobian.template leftCols<3>() = sr;
  jacobian.template block<3, 3>(0, 3) = -sr * So3<Scalar>::Hat(x);
  jacobian.col(6) = sr * x;
  return jacobian;
}
// d(s R x + t)/dx = s R.
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 3> PointJacobian(const Sim3<Scalar>& pose) {
  return pose.scale() * pose.rotation().Matrix();
}

}  // namespace hislam
