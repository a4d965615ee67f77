#include "common/tracking/two_view_geometry.h"

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <limits>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/camera/projection_tensor.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

using Matrix3 = Eigen::Matrix3d;
using Vector3 = Eigen::Vector3d;

// Normalised image coordinates (x, y, 1) of pixels [..., 2] -> [..., 3].
torch::Tensor Normalised(const torch::Tensor& pixels, const std::array<double, 4>& k) {
  const torch::Tensor x = (pixels.select(-1, 0) - k[2]) / k[0];
  const torch::Tensor y = (pixels.select(-1, 1) - k[3]) / k[1];
  return torch::stack({x, y, torch::ones_like(x)}, -1);
}

torch::Tensor MatrixTensor(const Matrix3& m, const torch::TensorOptions& options) {
  std::vector<double> values;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) values.push_back(m(r, c));
  }
  return torch::tensor(values, torch::TensorOptions().dtype(torch::kFloat64)).reshape({3, 3}).to(options);
}

torch::Tensor VectorTensor(const Vector3& v, const torch::TensorOptions& options) {
  return torch::tensor({v(0), v(1), v(2)}, torch::TensorOptions().dtype(torch::kFloat64)).to(options);
}

// The essential matrix closest to the row-major 3x3 `e` (singular values (1, 1, 0)).
Matrix3 ClosestEssential(const Eigen::Matrix<double, 9, 1>& e) {
  Matrix3 raw;
  raw << e(0), e(1), e(2), e(3), e(4), e(5), e(6), e(7), e(8);
  Eigen::JacobiSVD<Matrix3> svd(raw, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return svd.matrixU() * Vector3(1.0, 1.0, 0.0).asDiagonal() * svd.matrixV().transpose();
}

// Signed Sampson distance (normalised units) of x1^T E x0 = 0: the algebraic residual over the norm of its
// gradient in the four image coordinates. essential [..., 3, 3] (a batch of hypotheses broadcasts),
// x0 and x1 [N, 3] -> [..., N].
torch::Tensor SampsonResidual(const torch::Tensor& essential, const torch::Tensor& x0,
                              const torch::Tensor& x1) {
  const torch::Tensor e_x0 = torch::matmul(x0, essential.transpose(-1, -2));  // rows: E x0
  const torch::Tensor et_x1 = torch::matmul(x1, essential);                   // rows: E^T x1
  const torch::Tensor algebraic = (x1 * e_x0).sum(-1);
  const torch::Tensor denominator = (e_x0.narrow(-1, 0, 2).pow(2).sum(-1) + et_x1.narrow(-1, 0, 2).pow(2).sum(-1))
                                        .clamp_min(1e-18);
  return algebraic / denominator.sqrt();
}

// Depth along x0 in the first view of the point seen at x1 in the second (x1 ~ R x0 z + t, least squares
// on the cross product), the depth in the second view and the ray angle (radians).
struct Triangulation {
  torch::Tensor depth_first;
  torch::Tensor depth_second;
  torch::Tensor angle;
};

Triangulation Triangulate(const torch::Tensor& rotation, const torch::Tensor& translation,
                          const torch::Tensor& x0, const torch::Tensor& x1) {
  const torch::Tensor rotated = torch::matmul(x0, rotation.t());  // R x0
  const torch::Tensor a = torch::cross(x1, rotated, -1);
  const torch::Tensor b = torch::cross(x1, translation.expand_as(x1), -1);
  const torch::Tensor z0 = -(a * b).sum(-1) / (a * a).sum(-1).clamp_min(1e-18);
  const torch::Tensor z1 = (rotated * z0.unsqueeze(-1) + translation).select(-1, 2);
  const torch::Tensor cosine =
      (rotated * x1).sum(-1) / (rotated.norm(2, -1) * x1.norm(2, -1)).clamp_min(1e-18);
  return {z0, z1, torch::acos(cosine.clamp(-1.0, 1.0))};
}

// The decomposition (R, +-t) of `essential` that puts most of its inliers (Sampson distance below
// `threshold`) in front of both cameras. Returns those inliers' indices (the same for every decomposition:
// they share E up to sign).
torch::Tensor DecomposeInFront(const Matrix3& essential, const torch::Tensor& x0, const torch::Tensor& x1,
                               double threshold, Matrix3* best_rotation, Vector3* best_translation) {
  const torch::TensorOptions f64 = x0.options().dtype(torch::kFloat64);
  const torch::Tensor start_inliers =
      (SampsonResidual(MatrixTensor(essential, f64), x0, x1).abs() < threshold).nonzero().squeeze(-1);
  const torch::Tensor in_x0 = x0.index_select(0, start_inliers), in_x1 = x1.index_select(0, start_inliers);
  Eigen::JacobiSVD<Matrix3> svd(essential, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Matrix3 u = svd.matrixU(), v = svd.matrixV();
  if (u.determinant() < 0.0) u.col(2) *= -1.0;
  if (v.determinant() < 0.0) v.col(2) *= -1.0;
  Matrix3 rotate;
  rotate << 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0;
  const std::array<Matrix3, 2> rotations = {u * rotate * v.transpose(),
                                            u * rotate.transpose() * v.transpose()};
  const std::array<Vector3, 2> translations = {Vector3(u.col(2)), Vector3(-u.col(2))};
  int64_t best_count = -1;
  *best_rotation = Matrix3::Identity();
  *best_translation = Vector3::UnitX();
  for (const Matrix3& r : rotations) {
    for (const Vector3& t : translations) {
      const Triangulation tri = Triangulate(MatrixTensor(r, f64), VectorTensor(t, f64), in_x0, in_x1);
      const int64_t count = ((tri.depth_first > 0.0) & (tri.depth_second > 0.0)).sum().item<int64_t>();
      if (count > best_count) {
        best_count = count;
        *best_rotation = r;
        *best_translation = t;
      }
    }
  }
  return start_inliers;
}

// Robust Gauss-Newton (Levenberg-Marquardt) on the essential manifold, E = [t]x R with
// R <- Exp(omega) R and t <- normalise(t + B beta) (B spans the plane normal to t): 5 parameters,
// residual the signed Sampson distance, Cauchy weights, then truncated least squares. Why not the linear
// reweighted 8-point: its relaxation drifts in the near null space of room-like scenes. Why the truncated
// stage: the Cauchy tails of the mismatches just outside the inlier band still biased the pose (5 % depth
// error on exact inliers with 10 % outliers). Returns the final truncated cost.
double RefineOnEssentialManifold(const torch::Tensor& x0, const torch::Tensor& x1, const torch::Tensor& c,
                                 double scale, double threshold, int iterations, Matrix3* rotation,
                                 Vector3* translation) {
  const torch::TensorOptions f64 = x0.options().dtype(torch::kFloat64);
  const auto residuals = [&](const Matrix3& r, const Vector3& t) {
    return SampsonResidual(MatrixTensor(So3<double>::Hat(t) * r, f64), x0, x1);
  };
  bool truncated = false;
  const auto robust_cost = [&](const torch::Tensor& residual) {
    if (truncated) return (c * residual.pow(2).clamp_max(threshold * threshold)).sum().item<double>();
    return (c * torch::log1p((residual / scale).pow(2))).sum().item<double>() * scale * scale;
  };
  const auto irls_weights = [&](const torch::Tensor& residual) {
    if (truncated) return c * (residual.abs() < threshold).to(c.scalar_type());
    return c / (1.0 + (residual / scale).pow(2));
  };
  const auto perturb = [](const Matrix3& r, const Vector3& t, const Eigen::Matrix<double, 5, 1>& delta,
                          Matrix3* r_out, Vector3* t_out) {
    Vector3 a = t.unitOrthogonal();
    const Vector3 b = t.cross(a);
    *r_out = So3<double>::Exp(delta.head<3>()).Matrix() * r;
    *t_out = (t + delta(3) * a + delta(4) * b).normalized();
  };
  torch::Tensor residual = residuals(*rotation, *translation);
  double current = robust_cost(residual);
  double damping = 1e-4;
  constexpr double kStep = 1e-6;
  for (int iteration = 0; iteration < 2 * iterations; ++iteration) {
    if (iteration == iterations) {
      truncated = true;
      current = robust_cost(residual);
      damping = 1e-4;
    }
    std::vector<torch::Tensor> columns;
    for (int p = 0; p < 5; ++p) {
      Eigen::Matrix<double, 5, 1> delta = Eigen::Matrix<double, 5, 1>::Zero();
      delta(p) = kStep;
      Matrix3 r;
      Vector3 t;
      perturb(*rotation, *translation, delta, &r, &t);
      columns.push_back((residuals(r, t) - residual) / kStep);
    }
    const torch::Tensor jacobian = torch::stack(columns, -1);  // [N, 5]
    const torch::Tensor irls = irls_weights(residual);
    const torch::Tensor normal = torch::matmul(jacobian.t() * irls, jacobian).to(torch::kCPU).contiguous();
    const torch::Tensor gradient = torch::matmul(jacobian.t(), irls * residual).to(torch::kCPU).contiguous();
    Eigen::Matrix<double, 5, 5> hessian;
    Eigen::Matrix<double, 5, 1> g;
    for (int r = 0; r < 5; ++r) {
      g(r) = gradient.data_ptr<double>()[r];
      for (int col = 0; col < 5; ++col) hessian(r, col) = normal.data_ptr<double>()[r * 5 + col];
    }
    bool improved = false;
    for (int attempt = 0; attempt < 8 && !improved; ++attempt) {
      Eigen::Matrix<double, 5, 5> damped = hessian;
      damped.diagonal() *= 1.0 + damping;
      damped.diagonal().array() += 1e-12;
      const Eigen::Matrix<double, 5, 1> step = -damped.ldlt().solve(g);
      if (!step.allFinite()) break;
      Matrix3 r;
      Vector3 t;
      perturb(*rotation, *translation, step, &r, &t);
      const torch::Tensor candidate = residuals(r, t);
      const double cost = robust_cost(candidate);
      if (cost < current) {
        *rotation = r;
        *translation = t;
        residual = candidate;
        current = cost;
        damping = std::max(damping * 0.1, 1e-9);
        improved = true;
      } else {
        damping *= 10.0;
      }
    }
    if (!improved && truncated) break;
    if (!improved) iteration = iterations - 1;  // converged: go on to the truncated stage
  }
  truncated = true;
  return robust_cost(residual);
}

// Median parallax (pixels of the correspondences' image) of x0 -> x1 after removing the rotation.
double MedianParallax(const Matrix3& rotation, const torch::Tensor& x0, const torch::Tensor& x1,
                      double focal) {
  const torch::Tensor rotated = torch::matmul(x0, MatrixTensor(rotation, x0.options()).t());
  const torch::Tensor rotated_pixels = rotated.narrow(-1, 0, 2) / rotated.narrow(-1, 2, 1).clamp_min(1e-9);
  return ((x1.narrow(-1, 0, 2) - rotated_pixels).norm(2, -1) * focal).median().item<double>();
}

double RotationAngle(const Matrix3& a, const Matrix3& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle();
}

}  // namespace

absl::Status TwoViewOptions::Validate() const {
  if (!(min_confidence >= 0.0 && min_confidence <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("TwoViewOptions.min_confidence must be in [0, 1], got ", min_confidence));
  }
  if (min_correspondences < 8) {
    return absl::InvalidArgumentError(
        absl::StrCat("TwoViewOptions.min_correspondences must be >= 8, got ", min_correspondences));
  }
  if (hypotheses < 1) {
    return absl::InvalidArgumentError(absl::StrCat("TwoViewOptions.hypotheses must be >= 1, got ", hypotheses));
  }
  if (starts < 1) {
    return absl::InvalidArgumentError(absl::StrCat("TwoViewOptions.starts must be >= 1, got ", starts));
  }
  if (!(ambiguity_cost_margin >= 0.0) || !std::isfinite(ambiguity_cost_margin)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "TwoViewOptions.ambiguity_cost_margin must be finite and >= 0, got ", ambiguity_cost_margin));
  }
  if (iterations < 1) {
    return absl::InvalidArgumentError(absl::StrCat("TwoViewOptions.iterations must be >= 1, got ", iterations));
  }
  if (!(robust_scale_pixels > 0.0) || !(min_parallax_pixels >= 0.0) ||
      !(min_triangulation_angle_degrees >= 0.0)) {
    return absl::InvalidArgumentError(
        "TwoViewOptions: robust_scale_pixels must be > 0, min_parallax_pixels and "
        "min_triangulation_angle_degrees >= 0");
  }
  return absl::OkStatus();
}

namespace {

absl::StatusOr<TwoViewGeometry> EstimateOnTheHost(const torch::Tensor& targets, const torch::Tensor& weights,
                                                  const torch::Tensor& intrinsics,
                                                  const TwoViewOptions& options) {
  if (targets.dim() != 3 || targets.size(2) != 2 || !weights.sizes().equals(targets.sizes()) ||
      intrinsics.numel() != 4) {
    return absl::InvalidArgumentError(
        absl::StrCat("EstimateTwoViewGeometry: expected targets and weights [h, w, 2] and intrinsics [4], got ",
                     targets.sizes().vec().size(), "-d targets, weights of ", weights.numel(),
                     " values, intrinsics of ", intrinsics.numel()));
  }
  const torch::TensorOptions f64 = targets.options().dtype(torch::kFloat64);
  const torch::Tensor k_host = intrinsics.to(torch::kCPU, torch::kFloat64).contiguous();
  const std::array<double, 4> k = {k_host[0].item<double>(), k_host[1].item<double>(),
                                   k_host[2].item<double>(), k_host[3].item<double>()};
  if (!(std::isfinite(k[0]) && std::isfinite(k[1]) && std::isfinite(k[2]) && std::isfinite(k[3]) &&
        k[0] > 0.0 && k[1] > 0.0)) {
    return absl::InvalidArgumentError("EstimateTwoViewGeometry: intrinsics must be finite with fx, fy > 0");
  }
  const double focal = 0.5 * (k[0] + k[1]);
  const int64_t h = targets.size(0), w = targets.size(1);
  ASSIGN_OR_RETURN(torch::Tensor grid, PixelGrid(h, w, targets.device(), torch::kFloat64));
  const torch::Tensor target64 = targets.to(torch::kFloat64);
  const torch::Tensor all_x0 = Normalised(grid, k).reshape({h * w, 3});
  const torch::Tensor finite = torch::isfinite(target64).all(-1).reshape({h * w});
  const torch::Tensor all_x1 =
      Normalised(torch::where(torch::isfinite(target64), target64, torch::zeros_like(target64)), k)
          .reshape({h * w, 3});
  const torch::Tensor confidence = std::get<0>(weights.to(torch::kFloat64).min(-1)).reshape({h * w});
  const torch::Tensor usable = finite & (confidence >= options.min_confidence) & (confidence > 0.0);
  const torch::Tensor index = usable.nonzero().squeeze(-1);
  TwoViewGeometry result;
  result.correspondences = index.numel();
  if (result.correspondences < options.min_correspondences) {
    return absl::FailedPreconditionError(absl::StrCat("EstimateTwoViewGeometry: ", result.correspondences,
                                                      " confident correspondences, need ",
                                                      options.min_correspondences));
  }
  const torch::Tensor x0 = all_x0.index_select(0, index), x1 = all_x1.index_select(0, index);
  const torch::Tensor c = confidence.index_select(0, index);
  const double scale = options.robust_scale_pixels / focal;  // in normalised units
  const double threshold = 3.0 * scale;

  // 1. RANSAC over 8-point samples. Why not linear least squares over all rows: on smooth room-like depth
  // the 8-point normal matrix is nearly rank-deficient (second-smallest / smallest eigenvalue about 1.1 on
  // exact data) and gross mismatches then pull it to a wrong essential matrix that explains the
  // translation by rotation; a minimal sample is exact on exact data.
  struct Candidate {
    Matrix3 rotation = Matrix3::Identity();
    Vector3 translation = Vector3::UnitX();
    double cost = 0.0;      // truncated (MSAC) cost after refinement
    double parallax = 0.0;  // median parallax after removing the rotation (pixels)
  };
  std::vector<Candidate> starts;
  {
    // Rows of the epipolar constraint: x1^T E x0 = sum_ij x1_i E_ij x0_j = row . vec(E) (row-major).
    const torch::Tensor design = (x1.unsqueeze(2) * x0.unsqueeze(1)).reshape({-1, 9}).to(torch::kCPU).contiguous();
    const double* rows = design.data_ptr<double>();
    const int64_t count = design.size(0);
    std::mt19937 random(12345);
    std::uniform_int_distribution<int64_t> pick(0, count - 1);
    std::vector<double> hypotheses;
    for (int k_sample = 0; k_sample < options.hypotheses; ++k_sample) {
      Eigen::Matrix<double, 9, 9> sample = Eigen::Matrix<double, 9, 9>::Zero();  // 8 rows, one zero row
      std::array<int64_t, 8> chosen{};
      for (int s = 0; s < 8; ++s) {
        int64_t candidate = pick(random);
        while (std::find(chosen.begin(), chosen.begin() + s, candidate) != chosen.begin() + s) {
          candidate = pick(random);
        }
        chosen[s] = candidate;
        for (int col = 0; col < 9; ++col) sample(s, col) = rows[candidate * 9 + col];
      }
      Eigen::JacobiSVD<Eigen::Matrix<double, 9, 9>> sample_svd(sample, Eigen::ComputeFullV);
      const Eigen::Matrix<double, 9, 1> e = sample_svd.matrixV().col(8);
      const Matrix3 projected = ClosestEssential(e);
      for (int r = 0; r < 3; ++r) {
        for (int col = 0; col < 3; ++col) hypotheses.push_back(projected(r, col));
      }
    }
    const torch::Tensor candidates =
        torch::tensor(hypotheses, torch::TensorOptions().dtype(torch::kFloat64)).reshape({-1, 3, 3}).to(f64);
    // Sampson distances of every hypothesis on every correspondence, [K, N]; MSAC cost (confidence-weighted
    // truncated squares).
    const torch::Tensor cost =
        (c * SampsonResidual(candidates, x0, x1).pow(2).clamp_max(threshold * threshold)).sum(-1);
    const torch::Tensor order = std::get<1>(cost.sort()).to(torch::kCPU).contiguous();
    const int64_t* sorted = order.data_ptr<int64_t>();
    // Starts: the cheapest hypotheses whose rotations differ by more than kDistinctStartRadians.
    constexpr double kDistinctStartRadians = 2.0 * M_PI / 180.0;
    for (int64_t rank = 0; rank < order.numel() && static_cast<int>(starts.size()) < options.starts; ++rank) {
      Matrix3 e;
      for (int r = 0; r < 3; ++r) {
        for (int col = 0; col < 3; ++col) e(r, col) = hypotheses[sorted[rank] * 9 + r * 3 + col];
      }
      Candidate start;
      DecomposeInFront(e, x0, x1, threshold, &start.rotation, &start.translation);
      const bool distinct = std::all_of(starts.begin(), starts.end(), [&](const Candidate& other) {
        return RotationAngle(other.rotation, start.rotation) > kDistinctStartRadians;
      });
      if (distinct) starts.push_back(start);
    }
  }

  // 2. Each start refined (see RefineOnEssentialManifold). Small-baseline pairs with few correspondences have
  // several minima of almost equal cost (the rotation/translation or bas-relief ambiguity): the wrong ones
  // explain part of the translation by rotation and so leave less parallax. Among the solutions whose cost is
  // within ambiguity_cost_margin of the cheapest, the one with the most parallax is kept.
  for (Candidate& candidate : starts) {
    candidate.cost = RefineOnEssentialManifold(x0, x1, c, scale, threshold, options.iterations,
                                               &candidate.rotation, &candidate.translation);
    // The refinement keeps E = [t]x R but may leave the cheirality of its start: decompose again.
    // Parallax over the candidate's own inliers (as the result's), so that mismatches do not count.
    const torch::Tensor inliers =
        DecomposeInFront(So3<double>::Hat(candidate.translation) * candidate.rotation, x0, x1, threshold,
                         &candidate.rotation, &candidate.translation);
    candidate.parallax = inliers.numel() == 0 ? 0.0
                                              : MedianParallax(candidate.rotation, x0.index_select(0, inliers),
                                                               x1.index_select(0, inliers), focal);
  }
  double cheapest = std::numeric_limits<double>::infinity();
  for (const Candidate& candidate : starts) cheapest = std::min(cheapest, candidate.cost);
  const Candidate* chosen = nullptr;
  for (const Candidate& candidate : starts) {
    if (!(candidate.cost <= cheapest * (1.0 + options.ambiguity_cost_margin))) continue;
    if (chosen == nullptr || candidate.parallax > chosen->parallax) chosen = &candidate;
  }
  if (chosen == nullptr) {
    return absl::FailedPreconditionError("EstimateTwoViewGeometry: no finite essential matrix");
  }
  const Matrix3 best_rotation = chosen->rotation;
  const Vector3 best_translation = chosen->translation;

  const torch::Tensor rotation = MatrixTensor(best_rotation, f64);
  const torch::Tensor translation = VectorTensor(best_translation, f64);
  const torch::Tensor essential_tensor = MatrixTensor(So3<double>::Hat(best_translation) * best_rotation, f64);
  const torch::Tensor inlier = usable & (SampsonResidual(essential_tensor, all_x0, all_x1).abs() < threshold);
  const torch::Tensor inlier_index = inlier.nonzero().squeeze(-1);
  result.inliers = inlier_index.numel();
  if (result.inliers < options.min_correspondences) {
    return absl::FailedPreconditionError(absl::StrCat("EstimateTwoViewGeometry: ", result.inliers,
                                                      " inliers, need ", options.min_correspondences));
  }
  const torch::Tensor in_x0 = all_x0.index_select(0, inlier_index);
  const torch::Tensor in_x1 = all_x1.index_select(0, inlier_index);

  // Parallax left after removing the rotation: the evidence for the translation.
  result.median_parallax_pixels = MedianParallax(best_rotation, in_x0, in_x1, focal);
  if (!(result.median_parallax_pixels >= options.min_parallax_pixels)) {
    return absl::FailedPreconditionError(
        absl::StrCat("EstimateTwoViewGeometry: median parallax ", result.median_parallax_pixels,
                     " px < ", options.min_parallax_pixels, " (rotation only or too short a baseline)"));
  }

  const Triangulation tri = Triangulate(rotation, translation, all_x0, all_x1);
  const double min_angle = options.min_triangulation_angle_degrees * M_PI / 180.0;
  const torch::Tensor good = inlier & (tri.depth_first > 0.0) & (tri.depth_second > 0.0) &
                             (tri.angle >= min_angle) & torch::isfinite(tri.depth_first);
  if (good.sum().item<int64_t>() < options.min_correspondences) {
    return absl::FailedPreconditionError("EstimateTwoViewGeometry: too few points triangulate in front");
  }
  const torch::Tensor inverse = 1.0 / tri.depth_first.clamp_min(1e-9);
  const torch::Tensor median = inverse.masked_select(good).median();
  result.inverse_depth = torch::where(good, inverse, median).reshape({h, w}).to(targets.scalar_type());
  result.triangulated = good.reshape({h, w});
  result.second_from_first =
      Se3d(So3<double>::FromMatrix(best_rotation), best_translation);
  return result;
}

}  // namespace

absl::StatusOr<TwoViewGeometry> EstimateTwoViewGeometry(const torch::Tensor& targets,
                                                        const torch::Tensor& weights,
                                                        const torch::Tensor& intrinsics,
                                                        const TwoViewOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  if (!targets.defined() || !weights.defined() || !intrinsics.defined()) {
    return absl::InvalidArgumentError("EstimateTwoViewGeometry: undefined input tensor");
  }
  // The per-correspondence work is a few thousand rows, and the refinement alternates small tensor ops
  // with host solves: on a GPU that is thousands of launches and round trips per pair (the frontend's
  // initialisation frame took 2.0 s on an H200), so it runs on the host and only the depth goes back.
  const torch::Device device = targets.device();
  ASSIGN_OR_RETURN(TwoViewGeometry result,
                   EstimateOnTheHost(targets.cpu(), weights.cpu(), intrinsics.cpu(), options));
  result.inverse_depth = result.inverse_depth.to(device);
  result.triangulated = result.triangulated.to(device);
  return result;
}

}  // namespace hislam
