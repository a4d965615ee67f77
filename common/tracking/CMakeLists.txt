# The frontend (paper Sec. III-A): keyframe buffer, motion filter, keyframe graph, dense matcher and dense
# bundle adjustment, all on libtorch tensors (CPU or CUDA by configuration). A shared library because its
# headers expose torch::Tensor; consumers that must not see torch (the services) will go through a facade.
file(GLOB HISLAM_TRACKING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
if(HISLAM_TRACKING_SOURCES)
hislam_add_library(NAME hislam_tracking SHARED
  SRCS ${HISLAM_TRACKING_SOURCES}
  DEPS hislam_geometry_tensor hislam_camera_tensor hislam_priors hislam_eval hislam_camera hislam_geometry hislam_core ${TORCH_LIBRARIES})
endif()
