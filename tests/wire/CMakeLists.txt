# hislam_wire exists only with HISLAM_WITH_GRPC.
if(TARGET hislam_wire)
  hislam_add_test(NAME wire_test
    SRCS geometry_wire_test.cc image_wire_test.cc keyframe_wire_test.cc mesh_chunks_test.cc
         packed_array_test.cc
    DEPS hislam_wire)
endif()
