#include "common/tracking/keyframe_depth_evaluation.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/core/status_macros.h"
#include "common/eval/trajectory_metrics.h"
#include "common/tracking/jdsa.h"

namespace hislam {
namespace {

// Estimated depths are clamped to this (metres) before the error is taken: an unconstrained BA pixel can
// sit at the minimum inverse depth (1000 map units away), which would let a handful of pixels dominate the
// mean; clamped, such a pixel still costs up to the room's size.
constexpr double kMaxEvaluatedDepthM = 10.0;

// Mean of the valid depths among the four pixels nearest (8 x + 3.5, 8 y + 3.5); 0 when none is valid.
float GridGroundTruth(const DepthImage& depth, int x, int y) {
  double sum = 0.0;
  int count = 0;
  for (int dy = 3; dy <= 4; ++dy) {
    for (int dx = 3; dx <= 4; ++dx) {
      const int u = 8 * x + dx, v = 8 * y + dy;
      if (u >= depth.width || v >= depth.height) continue;
      const float z = depth.at(u, v);
      if (z > 0.0f && std::isfinite(z)) sum += z, ++count;
    }
  }
  return count > 0 ? static_cast<float>(sum / count) : 0.0f;
}

}  // namespace

absl::StatusOr<KeyframeDepthEvaluation> EvaluateKeyframeDepths(
    const Frontend& frontend, const std::map<int64_t, DepthImage>& ground_truth_depth,
    const Trajectory& ground_truth) {
  KeyframeDepthEvaluation out;
  const KeyframeBuffer& buffer = frontend.buffer();
  if (buffer.size() < 3 || ground_truth.size() < 3) {
    return absl::FailedPreconditionError("keyframe depth evaluation needs three keyframes with ground truth");
  }
  ASSIGN_OR_RETURN(TrajectoryEvaluation alignment,
                   EvaluateTrajectory(ground_truth, frontend.KeyframeTrajectory()));
  out.scale = alignment.scale();
  out.keyframe_ate_m = alignment.ate_m.rmse;
  try {
    const torch::NoGradGuard no_grad;
    const torch::Tensor disps = buffer.inverse_depths().to(torch::kCPU, torch::kFloat32).contiguous();
    const torch::Tensor aligned =
        AlignedPriorInverseDepths(buffer.prior_inverse_depths(), buffer.prior_parameters())
            .to(torch::kCPU, torch::kFloat32)
            .contiguous();
    const torch::Tensor prior = buffer.prior_inverse_depths().to(torch::kCPU, torch::kFloat32).contiguous();
    const torch::Tensor estimated =
        torch::isfinite(buffer.prior_parameters()).all(-1).to(torch::kCPU).contiguous();
    const int64_t h = disps.size(1), w = disps.size(2);
    double estimate_sum = 0.0, prior_sum = 0.0, oracle_sum = 0.0;
    int64_t oracle_pixels = 0;
    for (int64_t k = 0; k < buffer.size(); ++k) {
      auto it = ground_truth_depth.find(buffer.timestamps_ns()[k]);
      if (it == ground_truth_depth.end()) continue;
      ++out.keyframes;
      const float* d = disps[k].data_ptr<float>();
      const float* a = aligned[k].data_ptr<float>();
      const float* p = prior[k].data_ptr<float>();
      const bool has_alignment = estimated[k].item<bool>();
      std::vector<float> truth(static_cast<size_t>(h * w));  // the keyframe's ground truth on the 1/8 grid
      for (int64_t y = 0; y < h; ++y) {
        for (int64_t x = 0; x < w; ++x)
          truth[y * w + x] = GridGroundTruth(it->second, static_cast<int>(x), static_cast<int>(y));
      }
      // Least-squares s, o with s * prior + o = 1 / gt over the keyframe's pixels.
      double sp = 0, spp = 0, sg = 0, spg = 0, count = 0;
      for (int64_t y = 0; y < h; ++y) {
        for (int64_t x = 0; x < w; ++x) {
          const float gt = truth[y * w + x];
          const float q = p[y * w + x];
          if (!(gt > 0.0f) || !(q > 0.0f)) continue;
          sp += q, spp += double{q} * q, sg += 1.0 / gt, spg += q / gt, count += 1;
        }
      }
      const double det = count * spp - sp * sp;
      if (count >= 2 && det > 1e-12 * count * spp) {
        const double scale = (count * spg - sp * sg) / det, offset = (sg - scale * sp) / count;
        for (int64_t y = 0; y < h; ++y) {
          for (int64_t x = 0; x < w; ++x) {
            const float gt = truth[y * w + x];
            const float q = p[y * w + x];
            const double inverse = scale * q + offset;
            if (!(gt > 0.0f) || !(q > 0.0f) || !(inverse > 0.0)) continue;
            oracle_sum += std::abs(std::min(1.0 / inverse, kMaxEvaluatedDepthM) - gt);
            ++oracle_pixels;
          }
        }
      }
      for (int64_t y = 0; y < h; ++y) {
        for (int64_t x = 0; x < w; ++x) {
          const float gt = truth[y * w + x];
          if (!(gt > 0.0f)) continue;
          const int64_t i = y * w + x;
          if (d[i] > 0.0f) {
            estimate_sum += std::abs(std::min(out.scale / d[i], kMaxEvaluatedDepthM) - gt);
            ++out.estimate_pixels;
          }
          if (has_alignment && p[i] > 0.0f && a[i] > 0.0f) {
            prior_sum += std::abs(std::min(out.scale / a[i], kMaxEvaluatedDepthM) - gt);
            ++out.aligned_prior_pixels;
          }
        }
      }
    }
    if (out.estimate_pixels > 0) out.estimate_l1_m = estimate_sum / out.estimate_pixels;
    if (out.aligned_prior_pixels > 0) out.aligned_prior_l1_m = prior_sum / out.aligned_prior_pixels;
    if (oracle_pixels > 0) out.oracle_prior_l1_m = oracle_sum / oracle_pixels;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("EvaluateKeyframeDepths: ", e.what_without_backtrace()));
  }
  return out;
}

}  // namespace hislam
