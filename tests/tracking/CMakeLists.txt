file(GLOB HISLAM_TRACKING_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
if(HISLAM_TRACKING_TESTS AND TARGET hislam_tracking)
# The frontend tests track whole synthetic clips (up to about 80 s of CPU each on the 2-core CI machine).
hislam_add_test(NAME tracking_test TIMEOUT 300
  SRCS ${HISLAM_TRACKING_TESTS}
  DEPS hislam_tracking hislam_synth hislam_io hislam_eval hislam_datasets)
endif()
