// The map optimisation losses (Sec. III-C, Eq. (6)-(10)). All terms are means (the 1/N of the paper) over the
// rays that have the supervision in question, so every term is a scalar tensor on the inputs' device and the
// total is differentiable w.r.t. whatever produced the rendered values and the sample SDFs.
//
//   Eq. (6)  L_c   = mean over valid rays and the 3 channels of (C_hat - C)^2.
//   Eq. (7)  L_d   = mean over valid rays with a depth of (D_hat - D)^2 / max(sigma^2, min_depth_variance).
//   Eq. (normal) L_n: the paper prints (N_hat - N) without a norm; we follow MonoSDF (whose analytic-gradient
//            normals the paper adopts): per ray |N_hat/|N_hat| - N|_1 + (1 - <N_hat/|N_hat|, N>), mean over
//            rays with a prior. N is the prior normal in the world frame (rotate Omnidata's camera-frame
//            normals with the current pose before calling); rows with |N| < 1e-6 (absent) are skipped.
//   Eq. (8)  L_sdf = mean over rays with a depth of the per-ray mean over samples in the band |D - z| <= tr
//            of (s - (D - z))^2 (metres).
//   Eq. (9)  L_fs  = mean over rays with a depth of the per-ray mean over free-space samples of the squared
//            difference to tr. Free space is in front of the band only (z < D - tr): behind the surface the
//            space is unobserved (occluded), and pushing s to +tr there would erase the object's inside
//            (Co-SLAM does the same). With free_space_in_truncation_units (default) the residual is
//            (s - tr) / tr, as in the code family the weights come from (Co-SLAM's network predicts the SDF
//            in units of tr, so its free-space loss is unit-less while its SDF loss is metric); in metres the
//            weight 2 would make free space 1/tr^2 = 100 times weaker than intended.
//   Eq. (10) L = 10 L_c + 0.1 L_d + 1 L_n + 1000 L_sdf + 2 L_fs (paper's lambda_c, d, n, sdf, fs).
// A term without any supervised ray is 0.
#pragma once

#include <torch/types.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace hislam {

struct MappingLossOptions {
  double colour_weight = 10.0;     // lambda_c
  double depth_weight = 0.1;       // lambda_d
  double normal_weight = 1.0;      // lambda_n
  double sdf_weight = 1000.0;      // lambda_sdf
  double free_space_weight = 2.0;  // lambda_fs
  double truncation_m = 0.10;      // tr, metres (paper: 10 cm)
  // Floor of sigma^2 in Eq. (7), m^2: keeps near-certain depths from dominating. Default 1e-4 (1 cm std).
  double min_depth_variance = 1e-4;
  bool free_space_in_truncation_units = true;  // see the file comment

  absl::Status Validate() const;
};

// Per-ray tensors [R, ...] and per-sample tensors [R, S]; optional ones may be left undefined.
struct MappingLossInputs {
  torch::Tensor rendered_colour;  // [R, 3] (RenderRays)
  torch::Tensor target_colour;    // [R, 3] in [0, 1]
  torch::Tensor rendered_depth;   // [R]
  torch::Tensor target_depth;     // [R] metres (dense-SLAM depth); <= 0 or non-finite: none
  torch::Tensor depth_variance;   // [R] m^2, optional (undefined: 1, i.e. an unweighted L2)
  torch::Tensor rendered_normal;  // [R, 3], optional (no normal loss without it)
  torch::Tensor prior_normal;     // [R, 3] world frame, optional; zero rows = no prior
  torch::Tensor ray_valid;        // [R] bool, optional (RenderRays' valid): colour, depth, normal terms only
  torch::Tensor sample_depths;    // [R, S] the z of the samples
  torch::Tensor sample_sdf;       // [R, S] metres, the field's SDF at the samples
};

struct MappingLosses {
  torch::Tensor colour, depth, normal, sdf, free_space;  // unweighted terms, scalars
  torch::Tensor total;                                   // Eq. (10)
};

// InvalidArgument for missing or mis-shaped inputs, bad options, or mixed devices.
absl::StatusOr<MappingLosses> ComputeMappingLosses(const MappingLossOptions& options,
                                                   const MappingLossInputs& inputs);

}  // namespace hislam
