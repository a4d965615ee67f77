hislam_add_test(NAME geometry_test
  SRCS lie_group_test.cc jacobians_test.cc umeyama_test.cc lie_tensor_test.cc
  DEPS hislam_geometry hislam_geometry_tensor)
