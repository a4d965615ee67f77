set(HISLAM_DATASETS_TEST_SRCS
  dataset_files_test.cc
  tum_reader_test.cc
  replica_reader_test.cc
  scannet_reader_test.cc
  folder_reader_test.cc
  dataset_factory_test.cc)
if(HISLAM_WITH_OPENCV)
  list(APPEND HISLAM_DATASETS_TEST_SRCS video_reader_test.cc)
endif()

hislam_add_test(NAME datasets_test SRCS ${HISLAM_DATASETS_TEST_SRCS} DEPS hislam_datasets hislam_io)

if(HISLAM_WITH_OPENCV)
  # The video test writes its clip with cv::VideoWriter.
  target_include_directories(datasets_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(datasets_test PRIVATE ${OpenCV_LIBS})
endif()
