// Closed-form least-squares similarity (or rigid) alignment of two corresponding point sets (Umeyama,
// "Least-squares estimation of transformation parameters between two point patterns", PAMI 1991). The ATE
// evaluator uses it to reproduce `evo_ape tum -as`: with 1/n covariances, the reflection fix, and scale c =
// trace(D S) / sigma_x^2.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "absl/status/statusor.h"
#include "common/geometry/sim3.h"

namespace hislam {

// Returns target_from_source = (s, R, t) minimising sum_i ||target_i - (s R source_i + t)||^2 over rotations
// R (det +1), translations t and, when with_scale, scales s > 0 (s = 1 otherwise).
//
// Errors (InvalidArgument): the two sets differ in size, fewer than 3 points, a non-finite coordinate, or a
// degenerate configuration for which the rotation is not unique: the cross-covariance has rank < 2 (all
// points identical, or collinear), judged relative to its largest singular value: second singular value <=
// 1e-12 times the first. (evo's check counts singular values above an absolute 2.2e-16 instead; the two agree
// except for near-collinear sets, which evo accepts with an ill-determined rotation.)
absl::StatusOr<Sim3d> UmeyamaAlignment(const std::vector<Eigen::Vector3d>& source,
                                       const std::vector<Eigen::Vector3d>& target, bool with_scale);

}  // namespace hislam
