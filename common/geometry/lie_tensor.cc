#include "common/geometry/lie_tensor.h"

#include <cmath>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "common/geometry/lie_coefficients.h"

namespace hislam {
namespace lie {
namespace {

using torch::Tensor;
namespace lc = lie_coefficients;

// ---- Argument checks (programmer errors) ------------------------------------------------------------------

void CheckFloating(const Tensor& t, const char* function) {
  TORCH_CHECK(t.scalar_type() == torch::kFloat || t.scalar_type() == torch::kDouble, function,
              ": expected a float32 or float64 tensor, got ", t.scalar_type());
}

void CheckLastDim(const Tensor& t, int64_t size, const char* function) {
  TORCH_CHECK(t.dim() >= 1 && t.size(-1) == size, function, ": expected a tensor of shape [..., ", size,
              "], got ", t.sizes());
  CheckFloating(t, function);
}

void CheckMatrix(const Tensor& t, int64_t rows, int64_t cols, const char* function) {
  TORCH_CHECK(t.dim() >= 2 && t.size(-2) == rows && t.size(-1) == cols, function,
              ": expected a tensor of shape [..., ", rows, ", ", cols, "], got ", t.sizes());
  CheckFloating(t, function);
}

bool IsDouble(const Tensor& t) { return t.scalar_type() == torch::kDouble; }
double SeriesThreshold(const Tensor& t) {
  return IsDouble(t) ? lc::SeriesThreshold<double>() : lc::SeriesThreshold<float>();
}
double Sim3SeriesThreshold(const Tensor& t) {
  return IsDouble(t) ? lc::Sim3SeriesThreshold<double>() : lc::Sim3SeriesThreshold<float>();
}
double ExpM1OverXThreshold(const Tensor& t) {
  return IsDouble(t) ? lc::ExpM1OverXThreshold<double>() : lc::ExpM1OverXThreshold<float>();
}
double LogSmallAngle(const Tensor& t) { return IsDouble(t) ? So3d::SmallAngle() : So3f::SmallAngle(); }

// ---- Small building blocks (all broadcasting) -------------------------------------------------------------

Tensor Component(const Tensor& t, int64_t i) { return t.select(-1, i); }

Tensor Cross(const Tensor& a, const Tensor& b) {
  const Tensor a0 = Component(a, 0), a1 = Component(a, 1), a2 = Component(a, 2);
  const Tensor b0 = Component(b, 0), b1 = Component(b, 1), b2 = Component(b, 2);
  return torch::stack({a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0}, -1);
}

Tensor Dot(const Tensor& a, const Tensor& b) { return (a * b).sum(-1, /*keepdim=*/true); }

Tensor QuatMul(const Tensor& p, const Tensor& q) {
  const Tensor px = Component(p, 0), py = Component(p, 1), pz = Component(p, 2), pw = Component(p, 3);
  const Tensor qx = Component(q, 0), qy = Component(q, 1), qz = Component(q, 2), qw = Component(q, 3);
  return torch::stack({pw * qx + px * qw + py * qz - pz * qy,  //
                       pw * qy - px * qz + py * qw + pz * qx,  //
                       pw * qz + px * qy - py * qx + pz * qw,  //
                       pw * qw - px * qx - py * qy - pz * qz},
                      -1);
}

Tensor QuatConjugate(const Tensor& q) { return torch::cat({-q.narrow(-1, 0, 3), q.narrow(-1, 3, 1)}, -1); }

Tensor Normalized(const Tensor& q) { return q / q.norm(2, -1, /*keepdim=*/true); }

// R(q) p = p + w t + u x t with t = 2 u x p (u = vector part, w = real part).
Tensor QuatRotate(const Tensor& q, const Tensor& p) {
  const Tensor u = q.narrow(-1, 0, 3);
  const Tensor w = q.narrow(-1, 3, 1);
  const Tensor t = 2 * Cross(u, p);
  return p + w * t + Cross(u, t);
}

Tensor Translation(const Tensor& pose) { return pose.narrow(-1, 0, 3); }
Tensor Rotation(const Tensor& pose) { return pose.narrow(-1, 3, 4); }
Tensor Scale(const Tensor& sim3) { return sim3.narrow(-1, 7, 1); }

// Horner evaluation of a series in x = theta^2.
Tensor Horner(const double (&c)[lc::kNumSeriesTerms], const Tensor& x) {
  Tensor result = x * c[lc::kNumSeriesTerms - 1] + c[lc::kNumSeriesTerms - 2];
  for (int k = lc::kNumSeriesTerms - 3; k >= 0; --k) result = result * x + c[k];
  return result;
}

// Coefficients of one rotation angle theta ([..., 1]), mirroring lie_coefficients.h branch for branch: below
// the series threshold the Taylor series, above it the closed form evaluated at a theta that is never small
// (so the unused branch of torch::where never divides by zero).
struct AngleTerms {
  explicit AngleTerms(const Tensor& omega) {
    theta_sq = Dot(omega, omega);
    theta = theta_sq.sqrt();
    small = theta < SeriesThreshold(omega);
    safe_theta = torch::where(small, torch::ones_like(theta), theta);
    safe_theta_sq = safe_theta * safe_theta;
  }
  Tensor HalfSinc() const {
    return torch::where(small, Horner(lc::kHalfSincSeries, theta_sq), (0.5 * safe_theta).sin() / safe_theta);
  }
  Tensor Sinc() const { return torch::where(small, Horner(lc::kSincSeries, theta_sq), ClosedSinc()); }
  Tensor Cos1() const {
    const Tensor h = HalfSinc();
    return 2 * h * h;
  }
  Tensor Sin3() const {
    return torch::where(small, Horner(lc::kSin3Series, theta_sq), (1 - ClosedSinc()) / safe_theta_sq);
  }
  Tensor InvJ() const {
    const Tensor h = (0.5 * safe_theta).sin() / safe_theta;
    const Tensor closed = (1 - ClosedSinc() / (4 * h * h)) / safe_theta_sq;
    return torch::where(small, Horner(lc::kInvJSeries, theta_sq), closed);
  }
  Tensor ClosedSinc() const { return safe_theta.sin() / safe_theta; }

  Tensor theta, theta_sq, small, safe_theta, safe_theta_sq;
};

// J v = v + a w x v + b w x (w x v) for J = I + a W + b W^2.
Tensor ApplySpan(const Tensor& omega, const Tensor& c0, const Tensor& c1, const Tensor& c2, const Tensor& v) {
  const Tensor wv = Cross(omega, v);
  return c0 * v + c1 * wv + c2 * Cross(omega, wv);
}

// Sim(3) translation Jacobian coefficients (see lie_coefficients.h ComputeSim3Coefficients).
struct Sim3Terms {
  Sim3Terms(const Tensor& omega, const Tensor& sigma) {
    const AngleTerms angle(omega);
    const Tensor theta_sq = angle.theta_sq;
    const Tensor sigma_sq = sigma * sigma;
    const Tensor r_sq = sigma_sq + theta_sq;

    const Tensor small_sigma = sigma.abs() < ExpM1OverXThreshold(sigma);
    const Tensor safe_sigma = torch::where(small_sigma, torch::ones_like(sigma), sigma);
    a = torch::where(small_sigma, 1 + sigma * (0.5 + sigma * (1.0 / 6 + sigma / 24)),
                     torch::expm1(safe_sigma) / safe_sigma);

    const double r_threshold = Sim3SeriesThreshold(sigma);
    const Tensor small_r = r_sq < r_threshold * r_threshold;
    const Tensor safe_r_sq = torch::where(small_r, torch::ones_like(r_sq), r_sq);
    const Tensor es = sigma.exp();
    const Tensor sinc = angle.Sinc();
    const Tensor cos1 = angle.Cos1();
    const Tensor b_closed =
        (sigma * es * sinc - torch::expm1(sigma) * angle.theta.cos() + theta_sq * cos1) / safe_r_sq;
    const Tensor c_closed = (sigma * es * cos1 + a - es * sinc) / safe_r_sq;
    const Tensor b_series = 0.5 + sigma / 3 + sigma_sq / 8 - theta_sq / 24;
    const Tensor c_series = 1.0 / 6 + sigma / 8 + sigma_sq / 20 - theta_sq / 120;
    b = torch::where(small_r, b_series, b_closed);
    c = torch::where(small_r, c_series, c_closed);

    const Tensor p = a - theta_sq * c;
    const Tensor det = p * p + theta_sq * b * b;
    alpha = 1 / a;
    beta = -b / det;
    gamma = (b * b - p * c) / (a * det);
  }
  Tensor a, b, c, alpha, beta, gamma;
};

Tensor Sim3ActJacobianImpl(const Tensor& y) {
  const Tensor y0 = Component(y, 0), y1 = Component(y, 1), y2 = Component(y, 2);
  const Tensor o = torch::ones_like(y0);
  const Tensor z = torch::zeros_like(y0);
  // [I, -Hat(y), y]
  std::vector<int64_t> shape(y.sizes().begin(), y.sizes().end() - 1);
  shape.push_back(3);
  shape.push_back(7);
  return torch::stack({o, z, z, z,   y2,  -y1, y0,  //
                       z, o, z, -y2, z,   y0,  y1,  //
                       z, z, o, y1,  -y0, z,   y2},
                      -1)
      .reshape(shape);
}

Tensor IdentityQuaternion(at::IntArrayRef batch_shape, const torch::TensorOptions& options) {
  std::vector<int64_t> shape(batch_shape.begin(), batch_shape.end());
  shape.push_back(4);
  Tensor q = torch::zeros(shape, options);
  q.select(-1, 3).fill_(1);
  return q;
}

}  // namespace

// ---- SO(3) ------------------------------------------------------------------------------------------------

Tensor So3Exp(const Tensor& omega) {
  CheckLastDim(omega, 3, "So3Exp");
  const AngleTerms angle(omega);
  return torch::cat({angle.HalfSinc() * omega, (0.5 * angle.theta).cos()}, -1);
}

Tensor So3Log(const Tensor& q_in) {
  CheckLastDim(q_in, 4, "So3Log");
  // q and -q are the same rotation; the one with w >= 0 has angle <= pi.
  const Tensor sign = torch::where(q_in.narrow(-1, 3, 1) < 0, -torch::ones_like(q_in.narrow(-1, 3, 1)),
                                   torch::ones_like(q_in.narrow(-1, 3, 1)));
  const Tensor q = q_in * sign;
  const Tensor u = q.narrow(-1, 0, 3);
  const Tensor w = q.narrow(-1, 3, 1);
  const Tensor n_sq = Dot(u, u);
  const Tensor n = n_sq.sqrt();
  const Tensor small = n < LogSmallAngle(q);
  const Tensor safe_n = torch::where(small, torch::ones_like(n), n);
  // 2 atan(n / w) / n ~ (2 / w) (1 - n^2 / (3 w^2)) for small n (w ~ 1 there).
  const Tensor factor =
      torch::where(small, (2 / w) * (1 - n_sq / (3 * w * w)), 2 * torch::atan2(safe_n, w) / safe_n);
  return factor * u;
}

Tensor So3Compose(const Tensor& a, const Tensor& b) {
  CheckLastDim(a, 4, "So3Compose");
  CheckLastDim(b, 4, "So3Compose");
  return Normalized(QuatMul(a, b));
}

Tensor So3Inverse(const Tensor& q) {
  CheckLastDim(q, 4, "So3Inverse");
  return QuatConjugate(q);
}

Tensor So3Act(const Tensor& q, const Tensor& points) {
  CheckLastDim(q, 4, "So3Act");
  CheckLastDim(points, 3, "So3Act");
  return QuatRotate(q, points);
}

Tensor So3ToMatrix(const Tensor& q) {
  CheckLastDim(q, 4, "So3ToMatrix");
  const Tensor x = Component(q, 0), y = Component(q, 1), z = Component(q, 2), w = Component(q, 3);
  std::vector<int64_t> shape(q.sizes().begin(), q.sizes().end() - 1);
  shape.push_back(3);
  shape.push_back(3);
  return torch::stack({1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),  //
                       2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),  //
                       2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)},
                      -1)
      .reshape(shape);
}

Tensor So3FromMatrix(const Tensor& r) {
  CheckMatrix(r, 3, 3, "So3FromMatrix");
  auto e = [&r](int64_t i, int64_t j) { return r.select(-2, i).select(-1, j); };
  const Tensor r00 = e(0, 0), r11 = e(1, 1), r22 = e(2, 2);
  // Four candidates, each 4 q_k q (k = w, x, y, z); the one with the largest q_k^2 is the best conditioned
  // (Shepperd's method), chosen per element without a host round trip.
  const Tensor cw =
      torch::stack({e(2, 1) - e(1, 2), e(0, 2) - e(2, 0), e(1, 0) - e(0, 1), 1 + r00 + r11 + r22}, -1);
  const Tensor cx =
      torch::stack({1 + r00 - r11 - r22, e(0, 1) + e(1, 0), e(0, 2) + e(2, 0), e(2, 1) - e(1, 2)}, -1);
  const Tensor cy =
      torch::stack({e(0, 1) + e(1, 0), 1 - r00 + r11 - r22, e(1, 2) + e(2, 1), e(0, 2) - e(2, 0)}, -1);
  const Tensor cz =
      torch::stack({e(0, 2) + e(2, 0), e(1, 2) + e(2, 1), 1 - r00 - r11 + r22, e(1, 0) - e(0, 1)}, -1);
  const Tensor candidates = torch::stack({cw, cx, cy, cz}, -2);  // [..., 4, 4]
  const Tensor leading =
      torch::stack({1 + r00 + r11 + r22, 1 + r00 - r11 - r22, 1 - r00 + r11 - r22, 1 - r00 - r11 + r22},
                   -1);  // 4 [w^2, x^2, y^2, z^2]
  std::vector<int64_t> index_shape(candidates.sizes().begin(), candidates.sizes().end());
  index_shape[index_shape.size() - 2] = 1;
  const Tensor index = leading.argmax(-1, /*keepdim=*/true).unsqueeze(-1).expand(index_shape);
  return Normalized(candidates.gather(-2, index).squeeze(-2));
}

Tensor Hat(const Tensor& omega) {
  CheckLastDim(omega, 3, "Hat");
  const Tensor x = Component(omega, 0), y = Component(omega, 1), z = Component(omega, 2);
  const Tensor o = torch::zeros_like(x);
  std::vector<int64_t> shape(omega.sizes().begin(), omega.sizes().end() - 1);
  shape.push_back(3);
  shape.push_back(3);
  return torch::stack({o, -z, y, z, o, -x, -y, x, o}, -1).reshape(shape);
}

// ---- SE(3) ------------------------------------------------------------------------------------------------

Tensor Se3Identity(at::IntArrayRef batch_shape, const torch::TensorOptions& options) {
  std::vector<int64_t> shape(batch_shape.begin(), batch_shape.end());
  shape.push_back(3);
  return torch::cat({torch::zeros(shape, options), IdentityQuaternion(batch_shape, options)}, -1);
}

Tensor Se3Exp(const Tensor& xi) {
  CheckLastDim(xi, 6, "Se3Exp");
  const Tensor v = xi.narrow(-1, 0, 3);
  const Tensor omega = xi.narrow(-1, 3, 3);
  const AngleTerms angle(omega);
  const Tensor h = angle.HalfSinc();
  const Tensor q = torch::cat({h * omega, (0.5 * angle.theta).cos()}, -1);
  // t = Jl(omega) v (so3.h LeftJacobian).
  const Tensor t = ApplySpan(omega, torch::ones_like(h), 2 * h * h, angle.Sin3(), v);
  return torch::cat({t, q}, -1);
}

Tensor Se3Log(const Tensor& pose) {
  CheckLastDim(pose, 7, "Se3Log");
  const Tensor omega = So3Log(Rotation(pose));
  const AngleTerms angle(omega);
  const Tensor one = torch::ones_like(angle.theta);
  const Tensor v = ApplySpan(omega, one, -0.5 * one, angle.InvJ(), Translation(pose));
  return torch::cat({v, omega}, -1);
}

Tensor Se3Compose(const Tensor& a, const Tensor& b) {
  CheckLastDim(a, 7, "Se3Compose");
  CheckLastDim(b, 7, "Se3Compose");
  const Tensor qa = Rotation(a);
  const Tensor t = QuatRotate(qa, Translation(b)) + Translation(a);
  const Tensor q = Normalized(QuatMul(qa, Rotation(b)));
  return torch::cat({t, q}, -1);
}

Tensor Se3Inverse(const Tensor& pose) {
  CheckLastDim(pose, 7, "Se3Inverse");
  const Tensor q_inv = QuatConjugate(Rotation(pose));
  return torch::cat({-QuatRotate(q_inv, Translation(pose)), q_inv}, -1);
}

Tensor Se3Adjoint(const Tensor& pose) {
  CheckLastDim(pose, 7, "Se3Adjoint");
  const Tensor r = So3ToMatrix(Rotation(pose));
  const Tensor tr = torch::matmul(Hat(Translation(pose)), r);
  const Tensor zero = torch::zeros_like(r);
  return torch::cat({torch::cat({r, tr}, -1), torch::cat({zero, r}, -1)}, -2);
}

Tensor Se3AdjointTimes(const Tensor& pose, const Tensor& xi) {
  CheckLastDim(pose, 7, "Se3AdjointTimes");
  CheckLastDim(xi, 6, "Se3AdjointTimes");
  const Tensor q = Rotation(pose);
  const Tensor r_omega = QuatRotate(q, xi.narrow(-1, 3, 3));
  const Tensor v = QuatRotate(q, xi.narrow(-1, 0, 3)) + Cross(Translation(pose), r_omega);
  return torch::cat({v, r_omega}, -1);
}

Tensor Se3AdjointTransposeTimes(const Tensor& pose, const Tensor& a) {
  CheckLastDim(pose, 7, "Se3AdjointTransposeTimes");
  CheckLastDim(a, 6, "Se3AdjointTransposeTimes");
  // Ad^T = [[R^T, 0], [-R^T Hat(t), R^T]].
  const Tensor q_inv = QuatConjugate(Rotation(pose));
  const Tensor a_v = a.narrow(-1, 0, 3);
  const Tensor a_w = a.narrow(-1, 3, 3);
  return torch::cat({QuatRotate(q_inv, a_v), QuatRotate(q_inv, a_w - Cross(Translation(pose), a_v))}, -1);
}

Tensor Se3Act(const Tensor& pose, const Tensor& points) {
  CheckLastDim(pose, 7, "Se3Act");
  CheckLastDim(points, 3, "Se3Act");
  return QuatRotate(Rotation(pose), points) + Translation(pose);
}

Tensor Se3ActJacobianAtPoint(const Tensor& y) {
  CheckLastDim(y, 3, "Se3ActJacobianAtPoint");
  return Sim3ActJacobianImpl(y).narrow(-1, 0, 6).contiguous();
}

Tensor Se3ActJacobian(const Tensor& pose, const Tensor& points) {
  return Se3ActJacobianAtPoint(Se3Act(pose, points));
}

Tensor Se3ToMatrix(const Tensor& pose) {
  CheckLastDim(pose, 7, "Se3ToMatrix");
  // [..., 3, 4] = [R, t]
  const Tensor top = torch::cat({So3ToMatrix(Rotation(pose)), Translation(pose).unsqueeze(-1)}, -1);
  Tensor bottom = torch::zeros_like(top.narrow(-2, 0, 1));
  bottom.select(-1, 3).fill_(1);
  return torch::cat({top, bottom}, -2);
}

Tensor Se3FromMatrix(const Tensor& m) {
  TORCH_CHECK(m.dim() >= 2 && (m.size(-2) == 3 || m.size(-2) == 4) && m.size(-1) == 4,
              "Se3FromMatrix: expected a tensor of shape [..., 4, 4] or [..., 3, 4], got ", m.sizes());
  CheckFloating(m, "Se3FromMatrix");
  const Tensor q = So3FromMatrix(m.narrow(-2, 0, 3).narrow(-1, 0, 3));
  return torch::cat({m.narrow(-2, 0, 3).select(-1, 3), q}, -1);
}

// ---- Sim(3) -----------------------------------------------------------------------------------------------

Tensor Sim3Identity(at::IntArrayRef batch_shape, const torch::TensorOptions& options) {
  std::vector<int64_t> shape(batch_shape.begin(), batch_shape.end());
  shape.push_back(1);
  return torch::cat({Se3Identity(batch_shape, options), torch::ones(shape, options)}, -1);
}

Tensor Sim3Exp(const Tensor& xi) {
  CheckLastDim(xi, 7, "Sim3Exp");
  const Tensor v = xi.narrow(-1, 0, 3);
  const Tensor omega = xi.narrow(-1, 3, 3);
  const Tensor sigma = xi.narrow(-1, 6, 1);
  const Tensor q = So3Exp(omega);
  const Sim3Terms k(omega, sigma);
  const Tensor t = ApplySpan(omega, k.a, k.b, k.c, v);  // W(omega, sigma) v
  return torch::cat({t, q, sigma.exp()}, -1);
}

Tensor Sim3Log(const Tensor& pose) {
  CheckLastDim(pose, 8, "Sim3Log");
  const Tensor omega = So3Log(Rotation(pose));
  const Tensor sigma = Scale(pose).log();
  const Sim3Terms k(omega, sigma);
  const Tensor v = ApplySpan(omega, k.alpha, k.beta, k.gamma, Translation(pose));  // W^-1 t
  return torch::cat({v, omega, sigma}, -1);
}

Tensor Sim3Compose(const Tensor& a, const Tensor& b) {
  CheckLastDim(a, 8, "Sim3Compose");
  CheckLastDim(b, 8, "Sim3Compose");
  const Tensor qa = Rotation(a);
  const Tensor sa = Scale(a);
  const Tensor t = sa * QuatRotate(qa, Translation(b)) + Translation(a);
  const Tensor q = Normalized(QuatMul(qa, Rotation(b)));
  return torch::cat({t, q, sa * Scale(b)}, -1);
}

Tensor Sim3Inverse(const Tensor& pose) {
  CheckLastDim(pose, 8, "Sim3Inverse");
  const Tensor q_inv = QuatConjugate(Rotation(pose));
  const Tensor s_inv = 1 / Scale(pose);
  return torch::cat({-s_inv * QuatRotate(q_inv, Translation(pose)), q_inv, s_inv}, -1);
}

Tensor Sim3Adjoint(const Tensor& pose) {
  CheckLastDim(pose, 8, "Sim3Adjoint");
  // [[s R, Hat(t) R, -t], [0, R, 0], [0, 0, 1]]
  const Tensor r = So3ToMatrix(Rotation(pose));
  const Tensor t = Translation(pose).unsqueeze(-1);  // [..., 3, 1]
  const Tensor s = Scale(pose).unsqueeze(-1);        // [..., 1, 1]
  const Tensor tr = torch::matmul(Hat(Translation(pose)), r);
  const Tensor zero33 = torch::zeros_like(r);
  const Tensor zero31 = torch::zeros_like(t);
  std::vector<int64_t> row_shape(r.sizes().begin(), r.sizes().end() - 2);
  row_shape.push_back(1);
  row_shape.push_back(7);
  Tensor last_row = torch::zeros(row_shape, r.options());  // [..., 1, 7] = [0 0 0 0 0 0 1]
  last_row.select(-1, 6).fill_(1);
  return torch::cat({torch::cat({s * r, tr, -t}, -1), torch::cat({zero33, r, zero31}, -1), last_row}, -2);
}

Tensor Sim3AdjointTimes(const Tensor& pose, const Tensor& xi) {
  CheckLastDim(pose, 8, "Sim3AdjointTimes");
  CheckLastDim(xi, 7, "Sim3AdjointTimes");
  const Tensor q = Rotation(pose);
  const Tensor t = Translation(pose);
  const Tensor sigma = xi.narrow(-1, 6, 1);
  const Tensor r_omega = QuatRotate(q, xi.narrow(-1, 3, 3));
  const Tensor v = Scale(pose) * QuatRotate(q, xi.narrow(-1, 0, 3)) + Cross(t, r_omega) - sigma * t;
  return torch::cat({v, r_omega, sigma.expand_as(v.narrow(-1, 0, 1))}, -1);
}

Tensor Sim3AdjointTransposeTimes(const Tensor& pose, const Tensor& a) {
  CheckLastDim(pose, 8, "Sim3AdjointTransposeTimes");
  CheckLastDim(a, 7, "Sim3AdjointTransposeTimes");
  // Ad^T = [[s R^T, 0, 0], [-R^T Hat(t), R^T, 0], [-t^T, 0, 1]].
  const Tensor q_inv = QuatConjugate(Rotation(pose));
  const Tensor t = Translation(pose);
  const Tensor a_v = a.narrow(-1, 0, 3);
  const Tensor a_w = a.narrow(-1, 3, 3);
  const Tensor a_s = a.narrow(-1, 6, 1);
  return torch::cat(
      {Scale(pose) * QuatRotate(q_inv, a_v), QuatRotate(q_inv, a_w - Cross(t, a_v)), a_s - Dot(t, a_v)}, -1);
}

Tensor Sim3Act(const Tensor& pose, const Tensor& points) {
  CheckLastDim(pose, 8, "Sim3Act");
  CheckLastDim(points, 3, "Sim3Act");
  return Scale(pose) * QuatRotate(Rotation(pose), points) + Translation(pose);
}

Tensor Sim3ActJacobianAtPoint(const Tensor& y) {
  CheckLastDim(y, 3, "Sim3ActJacobianAtPoint");
  return Sim3ActJacobianImpl(y);
}

Tensor Sim3ActJacobian(const Tensor& pose, const Tensor& points) {
  return Sim3ActJacobianAtPoint(Sim3Act(pose, points));
}

Tensor Sim3ToMatrix(const Tensor& pose) {
  CheckLastDim(pose, 8, "Sim3ToMatrix");
  Tensor m = Se3ToMatrix(pose.narrow(-1, 0, 7));
  const Tensor s = Scale(pose).unsqueeze(-1);  // [..., 1, 1]
  const Tensor sr = s * m.narrow(-2, 0, 3).narrow(-1, 0, 3);
  return torch::cat({torch::cat({sr, m.narrow(-2, 0, 3).narrow(-1, 3, 1)}, -1), m.narrow(-2, 3, 1)}, -2);
}

Tensor Sim3FromMatrix(const Tensor& m) {
  TORCH_CHECK(m.dim() >= 2 && (m.size(-2) == 3 || m.size(-2) == 4) && m.size(-1) == 4,
              "Sim3FromMatrix: expected a tensor of shape [..., 4, 4] or [..., 3, 4], got ", m.sizes());
  CheckFloating(m, "Sim3FromMatrix");
  const Tensor sr = m.narrow(-2, 0, 3).narrow(-1, 0, 3);
  auto e = [&sr](int64_t i, int64_t j) { return sr.select(-2, i).select(-1, j); };
  const Tensor det = e(0, 0) * (e(1, 1) * e(2, 2) - e(1, 2) * e(2, 1)) -
                     e(0, 1) * (e(1, 0) * e(2, 2) - e(1, 2) * e(2, 0)) +
                     e(0, 2) * (e(1, 0) * e(2, 1) - e(1, 1) * e(2, 0));
  const Tensor s = det.pow(1.0 / 3).unsqueeze(-1);  // [...,1]; NaN for det <= 0 (not a similarity)
  const Tensor q = So3FromMatrix(sr / s.unsqueeze(-1));
  return torch::cat({m.narrow(-2, 0, 3).select(-1, 3), q, s}, -1);
}

// ---- Conversions ------------------------------------------------------------------------------------------

Tensor Se3ToSim3(const Tensor& pose) {
  CheckLastDim(pose, 7, "Se3ToSim3");
  return torch::cat({pose, torch::ones_like(pose.narrow(-1, 0, 1))}, -1);
}

Tensor Sim3ToSe3(const Tensor& pose) {
  CheckLastDim(pose, 8, "Sim3ToSe3");
  return pose.narrow(-1, 0, 7).contiguous();
}

namespace {

void AppendSe3(const Se3d& pose, std::vector<double>* data) {
  const Eigen::Vector3d& t = pose.translation();
  const Eigen::Quaterniond& q = pose.rotation().quaternion();
  data->insert(data->end(), {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()});
}

Tensor FromData(std::vector<double> data, std::vector<int64_t> shape, const torch::TensorOptions& options) {
  return torch::from_blob(data.data(), shape, torch::TensorOptions().dtype(torch::kFloat64))
      .clone()
      .to(options, /*non_blocking=*/true);  // no wait for queued GPU work (pageable: staged at once)
}

// Validated copy of a [..., size] tensor as row-major doubles on the CPU.
absl::StatusOr<std::vector<double>> ToHostDoubles(const Tensor& tensor, int64_t size, const char* function) {
  if (!tensor.defined() || tensor.dim() < 1 || tensor.size(-1) != size) {
    return absl::InvalidArgumentError(
        absl::StrCat(function, ": expected a tensor of shape [..., ", size, "], got ",
                     tensor.defined() ? c10::str(tensor.sizes()) : "undefined"));
  }
  if (!tensor.is_floating_point()) {
    return absl::InvalidArgumentError(absl::StrCat(function, ": expected a floating-point tensor, got ",
                                                   c10::toString(tensor.scalar_type())));
  }
  try {
    const Tensor host = tensor.detach().to(torch::kCPU, torch::kFloat64).contiguous();
    std::vector<double> data(host.data_ptr<double>(), host.data_ptr<double>() + host.numel());
    for (size_t i = 0; i < data.size(); ++i) {
      if (!std::isfinite(data[i])) {
        return absl::InvalidArgumentError(absl::StrCat(function, ": non-finite value in element ", i / size,
                                                       " (component ", i % size, ")"));
      }
    }
    return data;
  } catch (const c10::Error& error) {
    return absl::InvalidArgumentError(absl::StrCat(function, ": ", error.what_without_backtrace()));
  }
}

absl::StatusOr<Se3d> Se3FromData(const double* d, size_t element, const char* function) {
  const Eigen::Quaterniond q(d[6], d[3], d[4], d[5]);
  if (!(q.norm() > 1e-12)) {
    return absl::InvalidArgumentError(
        absl::StrCat(function, ": element ", element, " has a zero quaternion"));
  }
  return Se3d(So3d(q), Eigen::Vector3d(d[0], d[1], d[2]));
}

}  // namespace

Tensor Se3ToTensor(const std::vector<Se3d>& poses, const torch::TensorOptions& options) {
  std::vector<double> data;
  data.reserve(poses.size() * kSe3Size);
  for (const Se3d& pose : poses) AppendSe3(pose, &data);
  return FromData(std::move(data), {static_cast<int64_t>(poses.size()), kSe3Size}, options);
}

Tensor Se3ToTensor(const Se3d& pose, const torch::TensorOptions& options) {
  std::vector<double> data;
  AppendSe3(pose, &data);
  return FromData(std::move(data), {kSe3Size}, options);
}

Tensor Sim3ToTensor(const std::vector<Sim3d>& poses, const torch::TensorOptions& options) {
  std::vector<double> data;
  data.reserve(poses.size() * kSim3Size);
  for (const Sim3d& pose : poses) {
    AppendSe3(pose.ToSe3(), &data);
    data.push_back(pose.scale());
  }
  return FromData(std::move(data), {static_cast<int64_t>(poses.size()), kSim3Size}, options);
}

Tensor Sim3ToTensor(const Sim3d& pose, const torch::TensorOptions& options) {
  std::vector<double> data;
  AppendSe3(pose.ToSe3(), &data);
  data.push_back(pose.scale());
  return FromData(std::move(data), {kSim3Size}, options);
}

absl::StatusOr<std::vector<Se3d>> Se3FromTensor(const Tensor& poses) {
  constexpr const char* kFunction = "Se3FromTensor";
  auto data_or = ToHostDoubles(poses, kSe3Size, kFunction);
  if (!data_or.ok()) return data_or.status();
  const std::vector<double>& data = *data_or;
  std::vector<Se3d> result;
  result.reserve(data.size() / kSe3Size);
  for (size_t i = 0; i < data.size() / kSe3Size; ++i) {
    auto pose = Se3FromData(&data[i * kSe3Size], i, kFunction);
    if (!pose.ok()) return pose.status();
    result.push_back(*pose);
  }
  return result;
}

absl::StatusOr<std::vector<Sim3d>> Sim3FromTensor(const Tensor& poses) {
  constexpr const char* kFunction = "Sim3FromTensor";
  auto data_or = ToHostDoubles(poses, kSim3Size, kFunction);
  if (!data_or.ok()) return data_or.status();
  const std::vector<double>& data = *data_or;
  std::vector<Sim3d> result;
  result.reserve(data.size() / kSim3Size);
  for (size_t i = 0; i < data.size() / kSim3Size; ++i) {
    const double* d = &data[i * kSim3Size];
    auto rigid = Se3FromData(d, i, kFunction);
    if (!rigid.ok()) return rigid.status();
    if (!(d[7] > 0)) {
      return absl::InvalidArgumentError(
          absl::StrCat(kFunction, ": element ", i, " has a non-positive scale ", d[7]));
    }
    result.emplace_back(rigid->rotation(), rigid->translation(), d[7]);
  }
  return result;
}

}  // namespace lie
}  // namespace hislam
