# Lie groups (header-only Eigen classes so3.h / se3.h / sim3.h, Jacobians) and Umeyama alignment.
hislam_add_library(NAME hislam_geometry
  SRCS umeyama.cc
  DEPS hislam_core Eigen3::Eigen absl::status absl::statusor absl::strings absl::str_format)

# Batched Lie groups on torch tensors. Shared, so that libtorch's include directories stay with its users;
# torch is PUBLIC because the API takes and returns tensors.
hislam_add_library(NAME hislam_geometry_tensor SHARED
  SRCS lie_tensor.cc
  DEPS hislam_geometry ${TORCH_LIBRARIES})
