hislam_add_test(NAME camera_test
  SRCS pinhole_camera_test.cc distortion_test.cc image_resize_test.cc projection_tensor_test.cc
  DEPS hislam_camera hislam_camera_tensor)
