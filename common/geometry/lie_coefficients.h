// Scalar coefficient functions of the SO(3) / SE(3) / Sim(3) exponential maps and their Jacobians, evaluated
// accurately for float and double at every angle, including theta = 0.
//
// Why this file exists: the closed forms (1 - cos t) / t^2, (t - sin t) / t^3, ... cancel catastrophically
// for small t (in float, (1 - cos t) / t^2 is already 10% wrong at t = 1e-3). Each function below switches to
// its Taylor series (five terms, Horner in t^2) below a per-type threshold where the series' truncation error
// is far below machine precision, and uses a cancellation-free closed form above it. The same series
// coefficients are used by the batched libtorch code (lie_tensor.cc), so both implementations agree branch
// for branch.
//
// Names (theta = rotation angle):
//   HalfSinc(t)  = sin(t/2) / t                      (imaginary factor of the quaternion Exp)
//   Sinc(t)      = sin(t) / t
//   Cos1(t)      = (1 - cos t) / t^2 = 2 HalfSinc^2   (first-order term of the SO(3) left Jacobian)
//   Sin3(t)      = (t - sin t) / t^3                  (second-order term of the SO(3) left Jacobian)
//   InvJ(t)      = (1 - (t/2) cot(t/2)) / t^2        (second-order term of the inverse SO(3) left Jacobian)
//   Q2(t), Q3(t) = the t^-4 and t^-5 coefficients of the SE(3) Jacobian's Q block (Barfoot, "State
//                  Estimation for Robotics", eq. 7.86).
#pragma once

#include <cmath>

namespace hislam {
namespace lie_coefficients {

inline constexpr int kNumSeriesTerms = 5;

// Taylor coefficients in x = theta^2 (term k multiplies x^k).
inline constexpr double kHalfSincSeries[kNumSeriesTerms] = {1.0 / 2, -1.0 / 48, 1.0 / 3840, -1.0 / 645120,
                                                            1.0 / 185794560};
inline constexpr double kSincSeries[kNumSeriesTerms] = {1.0, -1.0 / 6, 1.0 / 120, -1.0 / 5040, 1.0 / 362880};
inline constexpr double kSin3Series[kNumSeriesTerms] = {1.0 / 6, -1.0 / 120, 1.0 / 5040, -1.0 / 362880,
                                                        1.0 / 39916800};
// (x/2) cot(x/2) = 1 - x^2/12 - x^4/720 - ... (Bernoulli numbers), so InvJ = 1/12 + x^2/720 + ...
inline constexpr double kInvJSeries[kNumSeriesTerms] = {1.0 / 12, 1.0 / 720, 1.0 / 30240, 1.0 / 1209600,
                                                        1.0 / 47900160};
// Q2 = (t^2 + 2 cos t - 2) / (2 t^4) = sum_{k>=2} (-1)^k t^(2k-4) / (2k)!
inline constexpr double kQ2Series[kNumSeriesTerms] = {1.0 / 24, -1.0 / 720, 1.0 / 40320, -1.0 / 3628800,
                                                      1.0 / 479001600};
// Q3 = (2t - 3 sin t + t cos t) / (2 t^5) = sum_{k>=2} (-1)^k (k-1) t^(2k-4) / (2k+1)!
inline constexpr double kQ3Series[kNumSeriesTerms] = {1.0 / 120, -1.0 / 2520, 1.0 / 120960, -1.0 / 9979200,
                                                      1.0 / 1245404160};

// Angle below which the series above are used. At the threshold the first omitted term (t^10) is < 1e-9 of
// the leading one for float (t = 1) and < 1e-19 for double (t = 0.1), while the closed forms' cancellation
// error there is a few ulps of the products they enter.
template <typename Scalar>
constexpr Scalar SeriesThreshold() {
  return sizeof(Scalar) == 4 ? Scalar(1.0) : Scalar(0.1);
}

// Sim(3): below this norm of (sigma, theta) the translation Jacobian uses its second-order double series;
// above it the cancellation-free closed form (see Sim3Coefficients) is accurate to a few ulps of its
// products.
template <typename Scalar>
constexpr Scalar Sim3SeriesThreshold() {
  return sizeof(Scalar) == 4 ? Scalar(1e-2) : Scalar(1e-5);
}

// |sigma| below which (exp(sigma) - 1) / sigma uses its series 1 + s/2 + s^2/6 + s^3/24 (next term < 1e-10).
template <typename Scalar>
constexpr Scalar ExpM1OverXThreshold() {
  return sizeof(Scalar) == 4 ? Scalar(1e-2) : Scalar(1e-4);
}

template <typename Scalar>
Scalar Horner(const double (&coefficients)[kNumSeriesTerms], Scalar x) {
  Scalar result = Scalar(coefficients[kNumSeriesTerms - 1]);
  for (int k = kNumSeriesTerms - 2; k >= 0; --k) result = result * x + Scalar(coefficients[k]);
  return result;
}

template <typename Scalar>
Scalar HalfSinc(Scalar theta) {
  if (theta < SeriesThreshold<Scalar>()) return Horner(kHalfSincSeries, theta * theta);
  return std::sin(Scalar(0.5) * theta) / theta;
}

template <typename Scalar>
Scalar Sinc(Scalar theta) {
  if (theta < SeriesThreshold<Scalar>()) return Horner(kSincSeries, theta * theta);
  return std::sin(theta) / theta;
}

template <typename Scalar>
Scalar Cos1(Scalar theta) {
  const Scalar h = HalfSinc(theta);
  return Scalar(2) * h * h;  // 1 - cos t = 2 sin^2(t/2): no cancellation
}

template <typename Scalar>
Scalar Sin3(Scalar theta) {
  if (theta < SeriesThreshold<Scalar>()) return Horner(kSin3Series, theta * theta);
  return (Scalar(1) - std::sin(theta) / theta) / (theta * theta);
}

// Valid for theta < 2 pi (the inverse Jacobian is singular at 2 pi); Log returns theta <= pi.
template <typename Scalar>
Scalar InvJ(Scalar theta) {
  if (theta < SeriesThreshold<Scalar>()) return Horner(kInvJSeries, theta * theta);
  return (Scalar(1) - Sinc(theta) / (Scalar(2) * Cos1(theta))) / (theta * theta);
}

template <typename Scalar>
Scalar Q2(Scalar theta) {
  if (theta < SeriesThreshold<Scalar>()) return Horner(kQ2Series, theta * theta);
  return (Scalar(1) - Scalar(2) * Cos1(theta)) / (Scalar(2) * theta * theta);
}

template <typename Scalar>
Scalar Q3(Scalar theta) {
  if (theta < SeriesThreshold<Scalar>()) return Horner(kQ3Series, theta * theta);
  const Scalar theta_sq = theta * theta;
  return (Scalar(2) - Scalar(3) * Sinc(theta) + std::cos(theta)) / (Scalar(2) * theta_sq * theta_sq);
}

// (exp(sigma) - 1) / sigma.
template <typename Scalar>
Scalar ExpM1OverX(Scalar sigma) {
  if (std::abs(sigma) < ExpM1OverXThreshold<Scalar>()) {
    return Scalar(1) + sigma * (Scalar(0.5) + sigma * (Scalar(1) / Scalar(6) + sigma / Scalar(24)));
  }
  return std::expm1(sigma) / sigma;
}

// Coefficients of the Sim(3) translation Jacobian W = a I + b Hat(omega) + c Hat(omega)^2, where W =
// integral_0^1 exp(sigma t) Exp(omega t) dt maps v to the translation of Exp([v; omega; sigma]), and of its
// inverse W^-1 = alpha I + beta Hat(omega) + gamma Hat(omega)^2 (closed form because Hat^3 = -theta^2 Hat).
template <typename Scalar>
struct Sim3Coefficients {
  Scalar a, b, c;
  Scalar alpha, beta, gamma;
};

// With r^2 = sigma^2 + theta^2, the integrals written so that nothing is divided by theta alone:
//   b = (sigma e^s Sinc - expm1(s) cos t + t^2 Cos1) / r^2,   c = (sigma e^s Cos1 + a - e^s Sinc) / r^2.
// Their rounding error is O(eps / r) relative, i.e. O(eps) in b Hat and c Hat^2, which is why the series is
// needed only for r -> 0 (where r^2 would underflow).
template <typename Scalar>
Sim3Coefficients<Scalar> ComputeSim3Coefficients(Scalar theta, Scalar sigma) {
  Sim3Coefficients<Scalar> k;
  const Scalar theta_sq = theta * theta;
  const Scalar r_sq = sigma * sigma + theta_sq;
  k.a = ExpM1OverX(sigma);
  if (std::sqrt(r_sq) < Sim3SeriesThreshold<Scalar>()) {
    // Second-order terms of b = sum s^m (-1)^j t^2j / (m! (2j+1)! (m+2j+2)), c = ... / (m! (2j+2)! (m+2j+3)).
    k.b = Scalar(0.5) + sigma / Scalar(3) + sigma * sigma / Scalar(8) - theta_sq / Scalar(24);
    k.c = Scalar(1) / Scalar(6) + sigma / Scalar(8) + sigma * sigma / Scalar(20) - theta_sq / Scalar(120);
  } else {
    const Scalar es = std::exp(sigma);
    const Scalar sinc = Sinc(theta);
    const Scalar cos1 = Cos1(theta);
    k.b = (sigma * es * sinc - std::expm1(sigma) * std::cos(theta) + theta_sq * cos1) / r_sq;
    k.c = (sigma * es * cos1 + k.a - es * sinc) / r_sq;
  }
  // (a I + b H + c H^2)(alpha I + beta H + gamma H^2) = I with H^3 = -t^2 H, H^4 = -t^2 H^2.
  const Scalar p = k.a - theta_sq * k.c;
  const Scalar det = p * p + theta_sq * k.b * k.b;
  k.alpha = Scalar(1) / k.a;
  k.beta = -k.b / det;
  k.gamma = (k.b * k.b - p * k.c) / (k.a * det);
  return k;
}

}  // namespace lie_coefficients
}  // namespace hislam
