# Image, trajectory and mesh files. libpng and libjpeg-turbo stay private: users only see the plain types.
hislam_add_library(NAME hislam_io
  SRCS image_codec.cc trajectory_io.cc ply_io.cc
  DEPS hislam_core hislam_geometry
  PRIVATE_DEPS PNG::PNG ${HISLAM_TURBOJPEG_LIBRARY})
target_include_directories(hislam_io PRIVATE ${HISLAM_TURBOJPEG_INCLUDE})
