hislam_add_test(NAME meshing_test
  SRCS marching_cubes_test.cc mesh_culling_test.cc
  DEPS hislam_meshing)
