# Dataset readers: one interface, one file pair per format, a factory. No torch; OpenCV only for video.
set(HISLAM_DATASETS_SRCS
  dataset_reader.cc
  dataset_files.cc
  frame_list_reader.cc
  tum_reader.cc
  replica_reader.cc
  scannet_reader.cc
  folder_reader.cc
  dataset_factory.cc)
if(HISLAM_WITH_OPENCV)
  list(APPEND HISLAM_DATASETS_SRCS video_reader.cc)
endif()

hislam_add_library(NAME hislam_datasets
  SRCS ${HISLAM_DATASETS_SRCS}
  DEPS hislam_io hislam_camera absl::status absl::statusor absl::strings absl::str_format Eigen3::Eigen)

if(HISLAM_WITH_OPENCV)
  # PUBLIC so that users (tests, tools) can tell whether the "video" format is available.
  target_compile_definitions(hislam_datasets PUBLIC HISLAM_HAVE_OPENCV)
  target_include_directories(hislam_datasets SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(hislam_datasets PRIVATE ${OpenCV_LIBS})
endif()
