# Evaluation metrics: ATE / RPE (evo protocol), mesh accuracy / completion (iMAP / NICE-SLAM), depth L1.
# No libtorch: the CLI and CI use it on any machine.
hislam_add_library(NAME hislam_eval
  SRCS error_statistics.cc trajectory_association.cc trajectory_metrics.cc point_kdtree.cc
       surface_sampling.cc mesh_metrics.cc depth_metrics.cc view_coverage.cc loop_metrics.cc
  DEPS hislam_core hislam_geometry hislam_io hislam_camera hislam_datasets Eigen3::Eigen absl::status absl::statusor absl::strings
       absl::str_format)
target_include_directories(hislam_eval PRIVATE ${HISLAM_NANOFLANN_INCLUDE})
