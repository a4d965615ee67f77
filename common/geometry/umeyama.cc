#include "common/geometry/umeyama.h"

#include <Eigen/SVD>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"

namespace hislam {
namespace {

// Relative rank threshold on the singular values of the cross-covariance (see umeyama.h).
constexpr double kRankTolerance = 1e-12;

}  // namespace

absl::StatusOr<Sim3d> UmeyamaAlignment(const std::vector<Eigen::Vector3d>& source,
                                       const std::vector<Eigen::Vector3d>& target, bool with_scale) {
  if (source.size() != target.size()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "UmeyamaAlignment: %d source points but %d target points", source.size(), target.size()));
  }
  if (source.size() < 3) {
    return absl::InvalidArgumentError(
        absl::StrFormat("UmeyamaAlignment: needs at least 3 point pairs, got %d", source.size()));
  }
  for (size_t i = 0; i < source.size(); ++i) {
    if (!source[i].allFinite() || !target[i].allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("UmeyamaAlignment: point pair %d has a non-finite coordinate", i));
    }
  }

  // Umeyama (1991), eqs. 34-42, with the 1/n normalisation of the covariances.
  const double inverse_n = 1.0 / static_cast<double>(source.size());
  Eigen::Vector3d mean_source = Eigen::Vector3d::Zero();
  Eigen::Vector3d mean_target = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < source.size(); ++i) {
    mean_source += source[i];
    mean_target += target[i];
  }
  mean_source *= inverse_n;
  mean_target *= inverse_n;

  double variance_source = 0.0;                          // sigma_x^2
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  // Sigma_xy = 1/n sum (y - mu_y)(x - mu_x)^T
  for (size_t i = 0; i < source.size(); ++i) {
    const Eigen::Vector3d x = source[i] - mean_source;
    const Eigen::Vector3d y = target[i] - mean_target;
    variance_source += x.squaredNorm();
    covariance += y * x.transpose();
  }
  variance_source *= inverse_n;
  covariance *= inverse_n;

  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(covariance, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d singular_values = svd.singularValues();  // descending
  if (!(singular_values(1) > kRankTolerance * singular_values(0))) {
    return absl::InvalidArgumentError(
        absl::StrFormat("UmeyamaAlignment: degenerate point sets (cross-covariance singular values %g %g %g: "
                        "points identical or "
                        "collinear), the rotation is not unique",
                        singular_values(0), singular_values(1), singular_values(2)));
  }

  // S = diag(1, 1, -1) when U V^T would be a reflection.
  Eigen::Vector3d s_diagonal = Eigen::Vector3d::Ones();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0.0) s_diagonal(2) = -1.0;
  const Eigen::Matrix3d rotation = svd.matrixU() * s_diagonal.asDiagonal() * svd.matrixV().transpose();
  const double scale = with_scale ? singular_values.dot(s_diagonal) / variance_source : 1.0;
  const Eigen::Vector3d translation = mean_target - scale * rotation * mean_source;
  return Sim3d(So3d::FromMatrix(rotation), translation, scale);
}

}  // namespace hislam
