# Mesh extraction from SDF fields (marching cubes, chunked queries of the neural field) and keyframe-based
# culling for evaluation. Plain C++ (no torch): the field is reached through callbacks.
hislam_add_library(NAME hislam_meshing
  SRCS marching_cubes.cc mesh_culling.cc
  DEPS hislam_core hislam_geometry hislam_camera hislam_io Eigen3::Eigen absl::status absl::statusor
       absl::strings)
