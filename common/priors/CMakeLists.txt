# Monocular depth and normal priors (HI-SLAM Eq. (2), (13)): the plain prior type, the prior folder format
# and resizing (no torch here; the TorchScript model provider lives in its own shared library).
hislam_add_library(NAME hislam_priors
  SRCS monocular_priors.cc ground_truth_priors.cc
  DEPS hislam_io hislam_camera hislam_core Eigen3::Eigen absl::status absl::statusor absl::strings absl::str_format)

# TorchScript prior networks (Omnidata-style depth / normal models exported by the user). Shared, like every
# library whose headers expose torch types.
hislam_add_library(NAME hislam_prior_model SHARED
  SRCS prior_model.cc
  DEPS hislam_priors hislam_core ${TORCH_LIBRARIES})
