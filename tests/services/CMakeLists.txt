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

  # The independent Python client (clients/python) needs python3-grpcio, protoc, grpc_python_plugin and
  # openssl (scripts/install_deps.sh installs them); without them the test is not registered, and says so.
  find_program(HISLAM_SYSTEM_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
  find_program(HISLAM_GRPC_PYTHON_PLUGIN grpc_python_plugin)
  find_program(HISLAM_OPENSSL openssl)
  set(HISLAM_PYTHON_GRPC_FOUND FALSE)
  if(HISLAM_SYSTEM_PYTHON3)
    execute_process(COMMAND ${HISLAM_SYSTEM_PYTHON3} -c "import grpc, google.protobuf"
                    RESULT_VARIABLE python_grpc_result OUTPUT_QUIET ERROR_QUIET)
    if(python_grpc_result EQUAL 0)
      set(HISLAM_PYTHON_GRPC_FOUND TRUE)
    endif()
  endif()
  if(HISLAM_PYTHON_GRPC_FOUND AND HISLAM_GRPC_PYTHON_PLUGIN AND HISLAM_OPENSSL)
    add_test(NAME PythonClient.StreamsARoomOverTlsAndGetsTrajectoryAndMesh
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/python_client_test.sh ${HISLAM_SYSTEM_PYTHON3}
                     $<TARGET_FILE:hislam_tracker> $<TARGET_FILE:hislam_mapper> $<TARGET_FILE:hislam_synth_tool>
                     $<TARGET_FILE:hislam_eval_tool> ${PROJECT_SOURCE_DIR} $<TARGET_FILE:hislam_healthcheck>)
    set_tests_properties(PythonClient.StreamsARoomOverTlsAndGetsTrajectoryAndMesh PROPERTIES
                         TIMEOUT 900 ENVIRONMENT "OMP_NUM_THREADS=1")
  else()
    message(STATUS "PythonClient test skipped: needs /usr/bin/python3 with grpc (python3-grpcio), "
                   "grpc_python_plugin and openssl")
  endif()
endif()
