# Loop-closure backend (paper Sec. III-B): Sim(3) pose-graph optimisation so far. Plain C++ (Eigen): the
# pose graph has a few 7x7 blocks per keyframe, no per-pixel math.
hislam_add_library(NAME hislam_backend
  SRCS sim3_pose_graph.cc global_update.cc
  DEPS hislam_geometry hislam_core Eigen3::Eigen absl::status absl::statusor absl::str_format)

# The parts on the keyframe buffer's tensors: loop candidates (induced-flow distance of the tracking library)
# and relative-pose factors (motion-only dense BA). Shared, as every library that takes torch tensors.
hislam_add_library(NAME hislam_backend_tensor SHARED
  SRCS loop_detection.cc loop_verification.cc relative_pose_factor.cc apply_global_update.cc pgba.cc loop_closure.cc loop_closure_worker.cc
  DEPS hislam_backend hislam_tracking hislam_geometry_tensor ${TORCH_LIBRARIES})
