# Pinhole camera model, lens distortion and DROID-style input resizing (plain C++, no torch).
hislam_add_library(NAME hislam_camera
  SRCS pinhole_camera.cc distortion.cc image_resize.cc
  DEPS hislam_geometry hislam_core Eigen3::Eigen absl::status absl::statusor absl::strings)

# Batched projection on torch tensors for dense bundle adjustment. Shared so that torch stays out of the
# static libraries; torch is PUBLIC because the API takes and returns tensors.
hislam_add_library(NAME hislam_camera_tensor SHARED
  SRCS projection_tensor.cc image_tensor.cc
  DEPS hislam_camera ${TORCH_LIBRARIES})
