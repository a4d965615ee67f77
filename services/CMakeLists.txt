# gRPC services: they adapt the SLAM library (common/) to the wire API (proto/). Their translation units
# include generated protobuf headers and therefore never see torch's include directories: the SLAM parts
# come through hislam_sessions, whose headers are torch-free and which links torch PRIVATE.
if(NOT HISLAM_WITH_GRPC)
  return()
endif()

add_library(hislam_service_support STATIC common/service_support.cc common/backend_messages.cc)
target_include_directories(hislam_service_support PUBLIC ${PROJECT_SOURCE_DIR} ${HISLAM_CLI11_INCLUDE})
target_link_libraries(hislam_service_support PUBLIC hislam_grpc_api hislam_grpc_channel hislam_wire hislam_sessions gRPC::grpc++ gRPC::grpc++_reflection
                                                    absl::status absl::statusor absl::strings absl::time)

add_library(hislam_mapper_service STATIC mapper/mapper_service.cc)
target_link_libraries(hislam_mapper_service PUBLIC hislam_service_support hislam_sessions hislam_wire)
add_executable(hislam_mapper mapper/main.cc)
target_link_libraries(hislam_mapper PRIVATE hislam_mapper_service)

add_library(hislam_backend_service STATIC backend/backend_service.cc)
target_link_libraries(hislam_backend_service PUBLIC hislam_service_support hislam_sessions hislam_wire)
# The target name hislam_backend is the SLAM library's (common/backend); the executable keeps the name.
add_executable(hislam_backend_server backend/main.cc)
set_target_properties(hislam_backend_server PROPERTIES OUTPUT_NAME hislam_backend)
target_link_libraries(hislam_backend_server PRIVATE hislam_backend_service)

add_library(hislam_tracker_service STATIC tracker/tracker_service.cc tracker/mapper_feeder.cc tracker/backend_link.cc)
target_link_libraries(hislam_tracker_service PUBLIC hislam_service_support hislam_sessions hislam_wire)
add_executable(hislam_tracker tracker/main.cc)
target_link_libraries(hislam_tracker PRIVATE hislam_tracker_service)

foreach(target hislam_service_support hislam_mapper_service hislam_mapper hislam_backend_service hislam_backend_server
               hislam_tracker_service hislam_tracker)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wno-unused-parameter)
endforeach()
