hislam_add_test(NAME io_test
  SRCS image_codec_test.cc trajectory_io_test.cc ply_io_test.cc
  DEPS hislam_io)
