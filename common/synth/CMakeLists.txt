# Synthetic room generator: procedural scenes, camera paths, exact CPU ray casting, GT mesh, Replica writer.
# No torch. yaml-cpp stays private (only synth_options.cc parses or writes YAML).
hislam_add_library(NAME hislam_synth
  SRCS random.cc texture.cc scene.cc camera_path.cc raycaster.cc mesh_export.cc synth_options.cc sequence.cc
       writer.cc
  DEPS hislam_core hislam_geometry hislam_camera hislam_io Eigen3::Eigen absl::status absl::statusor
       absl::strings absl::str_format
  PRIVATE_DEPS yaml-cpp)
