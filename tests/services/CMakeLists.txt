# End-to-end tests of the gRPC services as separate processes (they exist only with HISLAM_WITH_GRPC).
if(TARGET hislam_tracker AND TARGET hislam_mapper AND TARGET hislam_backend_server)
  hislam_add_test(NAME services_test TIMEOUT 900
    SRCS services_test.cc
    DEPS hislam_slam_client hislam_eval hislam_datasets hislam_io hislam_wire)
  target_compile_definitions(services_test PRIVATE
    HISLAM_TRACKER_BIN="$<TARGET_FILE:hislam_tracker>"
    HISLAM_MAPPER_BIN="$<TARGET_FILE:hislam_mapper>"
    HISLAM_BACKEND_BIN="$<TARGET_FILE:hislam_backend_server>"
    HISLAM_SYNTH_BIN="$<TARGET_FILE:hislam_synth_tool>")
  add_dependencies(services_test hislam_tracker hislam_mapper hislam_backend_server hislam_synth_tool)
  hislam_add_test(NAME mapper_feeder_test SRCS mapper_feeder_test.cc DEPS hislam_tracker_service)
endif()
