#include "common/backend/loop_verification.h"

#include <ATen/ATen.h>
#include <c10/util/Exception.h>

#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/tracking/reprojection.h"

namespace hislam {

absl::Status LoopVerificationOptions::Validate() const {
  if (!(min_mean_weight >= 0.0 && min_mean_weight <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "LoopVerificationOptions.min_mean_weight must be in [0, 1], got %g", min_mean_weight));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<VerifiedLoop>> VerifyLoopCandidates(
    DenseMatcher& matcher, const std::vector<const FrameFeatures*>& features,
    const torch::Tensor& camera_from_world, const torch::Tensor& inverse_depths,
    const torch::Tensor& intrinsics8, const std::vector<LoopCandidate>& candidates,
    const LoopVerificationOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  std::vector<VerifiedLoop> verified;
  if (candidates.empty()) return verified;
  const int64_t n = camera_from_world.defined() ? camera_from_world.size(0) : 0;
  std::vector<int64_t> ii, jj;
  for (const LoopCandidate& c : candidates) {
    if (c.query < 0 || c.query >= n || c.match < 0 || c.match >= n || c.query == c.match ||
        c.query >= static_cast<int64_t>(features.size()) ||
        c.match >= static_cast<int64_t>(features.size())) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "VerifyLoopCandidates: candidate (%d, %d) outside the %d keyframes / %d feature entries", c.query,
          c.match, n, features.size()));
    }
    ii.push_back(c.query);
    jj.push_back(c.match);
  }
  for (const LoopCandidate& c : candidates) {
    ii.push_back(c.match);
    jj.push_back(c.query);
  }
  try {
    const auto index_options = camera_from_world.options().dtype(torch::kInt64);
    const torch::Tensor ii_t = at::tensor(ii, index_options), jj_t = at::tensor(jj, index_options);
    absl::StatusOr<torch::Tensor> coords =
        ReprojectEdges(camera_from_world, inverse_depths, intrinsics8, ii_t, jj_t);
    if (!coords.ok()) return coords.status();
    absl::StatusOr<MatchResult> match =
        matcher.Match(MatchRequest{ii_t, jj_t, *coords, torch::Tensor()}, features);
    if (!match.ok()) return match.status();
    const int64_t k = static_cast<int64_t>(candidates.size());
    const torch::Tensor mean = match->weights.reshape({2 * k, -1}).mean(1).to(torch::kCPU, torch::kFloat64);
    for (int64_t c = 0; c < k; ++c) {
      VerifiedLoop v;
      v.candidate = candidates[c];
      v.forward_mean_weight = mean[c].item<double>();
      v.backward_mean_weight = mean[k + c].item<double>();
      v.accepted = v.forward_mean_weight >= options.min_mean_weight &&
                   v.backward_mean_weight >= options.min_mean_weight;
      v.forward.targets = match->targets[c];
      v.forward.weights = match->weights[c];
      v.backward.targets = match->targets[k + c];
      v.backward.weights = match->weights[k + c];
      if (match->damping.defined()) {
        v.forward.damping = match->damping[c];
        v.backward.damping = match->damping[k + c];
      }
      verified.push_back(std::move(v));
    }
    return verified;
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(absl::StrCat("VerifyLoopCandidates: ", e.what_without_backtrace()));
  }
}

}  // namespace hislam
