# The SLAM pipeline put together: configuration (slam_config), the keyframe-to-map feed (keyframe_mapping)
# and the per-camera sessions the services run (tracker_session, mapper_session).
#
# hislam_pipeline exposes torch types (hislam_run links it). hislam_sessions is the torch-free face of it:
# its headers name no torch type and it links torch PRIVATE, so that the gRPC services, whose translation
# units include generated protobuf headers, never see the CUDA libtorch's own protobuf headers.
hislam_add_library(NAME hislam_pipeline SHARED
  SRCS slam_config.cc keyframe_mapping.cc
  DEPS hislam_backend_tensor hislam_tracking hislam_mapping hislam_prior_model hislam_priors hislam_camera
       hislam_io hislam_core yaml-cpp ${TORCH_LIBRARIES})
hislam_add_library(NAME hislam_sessions SHARED
  SRCS tracker_session.cc mapper_session.cc backend_session.cc operator_profile.cc cuda_allocator_stats.cc
  DEPS hislam_camera hislam_geometry hislam_io hislam_core absl::status absl::statusor
  PRIVATE_DEPS hislam_pipeline ${TORCH_LIBRARIES})
if(HISLAM_WITH_CUDA)
  target_compile_definitions(hislam_sessions PRIVATE HISLAM_WITH_CUDA)
endif()
if(NOT HISLAM_OPERATOR_PROFILE)
  target_compile_definitions(hislam_sessions PRIVATE HISLAM_NO_OPERATOR_PROFILE)
endif()
