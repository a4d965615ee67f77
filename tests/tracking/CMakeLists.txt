file(GLOB HISLAM_TRACKING_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
if(HISLAM_TRACKING_TESTS AND TARGET hislam_tracking)
hislam_add_test(NAME tracking_test
  SRCS ${HISLAM_TRACKING_TESTS}
  DEPS hislam_tracking hislam_synth hislam_io hislam_eval hislam_datasets)
endif()
