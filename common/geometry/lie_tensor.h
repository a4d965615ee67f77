// Batched SO(3) / SE(3) / Sim(3) on torch tensors, for the dense BA and the pose-graph BA. Same conventions
// as the Eigen classes in so3.h / se3.h / sim3.h (which serve as their reference in the tests):
//
//   SO(3)  [..., 4] = (qx qy qz qw), unit quaternion          tangent [..., 3] = omega
//   SE(3)  [..., 7] = (tx ty tz qx qy qz qw)                   tangent [..., 6] = [v; omega]
//   Sim(3) [..., 8] = (tx ty tz qx qy qz qw s), s > 0          tangent [..., 7] = [v; omega; sigma]
//                                                                (s = exp(sigma))
//
// (the group layout is lietorch's). Composition a * b applies b first; "left perturbation" means
// Exp(delta) * T.
//
// All functions work on any device (CPU or CUDA, chosen by the inputs) for float32 and float64, broadcast
// over the leading (batch) dimensions where they take two arguments (e.g. poses [N, 1, 7] acting on points
// [N, HW, 3]), never synchronise with the host, and are stable at zero angle (series below the thresholds of
// lie_coefficients.h, selected with torch::where). They are not written for autograd: derivatives come from
// the closed-form Jacobians here. Wrong shapes or dtypes are programmer errors and throw c10::Error
// (TORCH_CHECK).
//
// The conversions from tensors to the Eigen types validate their input and return absl::Status errors
// instead.
#pragma once

#include <torch/types.h>

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/geometry/se3.h"
#include "common/geometry/sim3.h"
#include "common/geometry/so3.h"

namespace hislam {
namespace lie {

inline constexpr int64_t kSo3Size = 4;
inline constexpr int64_t kSe3Size = 7;
inline constexpr int64_t kSim3Size = 8;
inline constexpr int64_t kSo3DoF = 3;
inline constexpr int64_t kSe3DoF = 6;
inline constexpr int64_t kSim3DoF = 7;

// ---- SO(3) ------------------------------------------------------------------------------------------------
torch::Tensor So3Exp(const torch::Tensor& omega);  // [..., 3] -> [..., 4]
// [..., 4] -> [..., 3], rotation angle in [0, pi].
torch::Tensor So3Log(const torch::Tensor& q);
torch::Tensor So3Compose(const torch::Tensor& a, const torch::Tensor& b);  // a * b, renormalised
torch::Tensor So3Inverse(const torch::Tensor& q);
// R x: [..., 4] x [..., 3] -> [..., 3] (broadcasting).
torch::Tensor So3Act(const torch::Tensor& q, const torch::Tensor& points);
torch::Tensor So3ToMatrix(const torch::Tensor& q);           // [..., 3, 3]
torch::Tensor So3FromMatrix(const torch::Tensor& rotation);  // [..., 3, 3] rotation matrices -> [..., 4]
torch::Tensor Hat(const torch::Tensor& omega);               // [..., 3] -> skew-symmetric [..., 3, 3]

// ---- SE(3) ------------------------------------------------------------------------------------------------
torch::Tensor Se3Identity(at::IntArrayRef batch_shape, const torch::TensorOptions& options);
torch::Tensor Se3Exp(const torch::Tensor& xi);                             // [..., 6] -> [..., 7]
torch::Tensor Se3Log(const torch::Tensor& pose);                           // [..., 7] -> [..., 6]
torch::Tensor Se3Compose(const torch::Tensor& a, const torch::Tensor& b);  // a * b, broadcasting
torch::Tensor Se3Inverse(const torch::Tensor& pose);
// Adjoint matrix Ad(T) [..., 6, 6] with Exp(Ad(T) xi) = T Exp(xi) T^-1.
torch::Tensor Se3Adjoint(const torch::Tensor& pose);
// Ad(T) xi [..., 6]: moves a tangent vector (perturbation) from T's source frame to its target frame.
torch::Tensor Se3AdjointTimes(const torch::Tensor& pose, const torch::Tensor& xi);
// Ad(T)^T a [..., 6]: moves a row Jacobian / gradient the other way, from a left perturbation of T (target
// frame) to a right one (source frame): d r / d(right delta) = (d r / d(left delta)) Ad(T).
torch::Tensor Se3AdjointTransposeTimes(const torch::Tensor& pose, const torch::Tensor& a);
// T x for poses [..., 7] and points [..., 3] (broadcasting) -> [..., 3].
torch::Tensor Se3Act(const torch::Tensor& pose, const torch::Tensor& points);
// d(Exp(delta) T x)/d(delta) at delta = 0, i.e. the left perturbation, -> [..., 3, 6] = [I, -Hat(T x)].
torch::Tensor Se3ActJacobian(const torch::Tensor& pose, const torch::Tensor& points);
// The same Jacobian from the already transformed points y = T x: [..., 3] -> [..., 3, 6].
torch::Tensor Se3ActJacobianAtPoint(const torch::Tensor& points_in_target);
torch::Tensor Se3ToMatrix(const torch::Tensor& pose);      // [..., 4, 4]
torch::Tensor Se3FromMatrix(const torch::Tensor& matrix);  // [..., 4, 4] (or [..., 3, 4]) -> [..., 7]

// ---- Sim(3) -----------------------------------------------------------------------------------------------
torch::Tensor Sim3Identity(at::IntArrayRef batch_shape, const torch::TensorOptions& options);
torch::Tensor Sim3Exp(const torch::Tensor& xi);                             // [..., 7] -> [..., 8]
torch::Tensor Sim3Log(const torch::Tensor& pose);                           // [..., 8] -> [..., 7]
torch::Tensor Sim3Compose(const torch::Tensor& a, const torch::Tensor& b);  // a * b, broadcasting
torch::Tensor Sim3Inverse(const torch::Tensor& pose);
torch::Tensor Sim3Adjoint(const torch::Tensor& pose);  // [..., 7, 7]
torch::Tensor Sim3AdjointTimes(const torch::Tensor& pose, const torch::Tensor& xi);
torch::Tensor Sim3AdjointTransposeTimes(const torch::Tensor& pose, const torch::Tensor& a);
torch::Tensor Sim3Act(const torch::Tensor& pose, const torch::Tensor& points);  // s R x + t
// Left perturbation: [..., 3, 7] = [I, -Hat(y), y] with y = T x.
torch::Tensor Sim3ActJacobian(const torch::Tensor& pose, const torch::Tensor& points);
torch::Tensor Sim3ActJacobianAtPoint(const torch::Tensor& points_in_target);
torch::Tensor Sim3ToMatrix(const torch::Tensor& pose);      // [..., 4, 4] with s R in the upper-left block
torch::Tensor Sim3FromMatrix(const torch::Tensor& matrix);  // s = cbrt(det(s R)); det must be > 0

// ---- Conversions ------------------------------------------------------------------------------------------
torch::Tensor Se3ToSim3(const torch::Tensor& pose);  // appends s = 1
torch::Tensor Sim3ToSe3(const torch::Tensor& pose);  // drops the scale (as Sim3::ToSe3)

// Eigen -> tensor: [N, 7] / [N, 8] (or [7] / [8] for one element) with the given dtype and device.
torch::Tensor Se3ToTensor(const std::vector<Se3d>& poses,
                          const torch::TensorOptions& options = torch::kFloat64);
torch::Tensor Se3ToTensor(const Se3d& pose, const torch::TensorOptions& options = torch::kFloat64);
torch::Tensor Sim3ToTensor(const std::vector<Sim3d>& poses,
                           const torch::TensorOptions& options = torch::kFloat64);
torch::Tensor Sim3ToTensor(const Sim3d& pose, const torch::TensorOptions& options = torch::kFloat64);
// Tensor -> Eigen: any [..., 7] / [..., 8] floating tensor on any device, batch dimensions flattened in
// row-major order. InvalidArgument for a wrong shape or dtype, non-finite values, a zero quaternion or a
// non-positive scale.
absl::StatusOr<std::vector<Se3d>> Se3FromTensor(const torch::Tensor& poses);
absl::StatusOr<std::vector<Sim3d>> Sim3FromTensor(const torch::Tensor& poses);

}  // namespace lie
}  // namespace hislam
