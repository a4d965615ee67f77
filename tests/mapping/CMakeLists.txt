file(GLOB HISLAM_MAPPING_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
if(HISLAM_MAPPING_TESTS AND TARGET hislam_mapping)
hislam_add_test(NAME mapping_test
  SRCS ${HISLAM_MAPPING_TESTS}
  DEPS hislam_mapping hislam_synth hislam_eval hislam_meshing)
endif()
