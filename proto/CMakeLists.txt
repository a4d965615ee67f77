# Wire types: the hislam.v1 protobuf messages and their conversions to and from the core types.
#
# hislam_wire links protobuf and the plain C++ layers only, never torch: the CUDA libtorch ships its own
# google/protobuf headers, and a translation unit that sees both compiles against the wrong ones
# (../shared/notes/gpu-machine.md). Generated headers are included as "hislam/v1/<name>.pb.h".
#
# Code generation happens in this directory only: CMake 3.25's protobuf_generate derives the output path of
# each .proto from the calling directory, so service libraries (gRPC) are defined here too, below.

set(HISLAM_PROTO_ROOT ${CMAKE_CURRENT_SOURCE_DIR})
set(HISLAM_PROTO_GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${HISLAM_PROTO_GEN_DIR})

set(HISLAM_WIRE_PROTOS
  hislam/v1/camera.proto
  hislam/v1/events.proto
  hislam/v1/frame.proto
  hislam/v1/geometry.proto
  hislam/v1/keyframe.proto
  hislam/v1/map.proto)

hislam_add_library(NAME hislam_wire
  SRCS wire/convert.cc wire/mesh_chunks.cc wire/packed_array.cc ${HISLAM_WIRE_PROTOS}
  DEPS hislam_io hislam_camera hislam_geometry absl::status absl::statusor absl::strings ${Protobuf_LIBRARIES})
# FindProtobuf's imported target did not reach the link line with CMake 4.4 on the GPU machine, hence the
# plain variables (for both the library and its include directory).
target_include_directories(hislam_wire PUBLIC ${HISLAM_PROTO_GEN_DIR} ${Protobuf_INCLUDE_DIRS})
protobuf_generate(TARGET hislam_wire LANGUAGE cpp
  IMPORT_DIRS ${HISLAM_PROTO_ROOT}
  PROTOC_OUT_DIR ${HISLAM_PROTO_GEN_DIR})

# hislam_add_grpc_library(NAME <lib> PROTOS hislam/v1/<x>.proto ... [DEPS ...])
# Generates messages (.pb) and gRPC stubs (.grpc.pb) for service definitions under this directory into a
# static library that links hislam_wire (for imported messages) and gRPC::grpc++. Call it in this file.
function(hislam_add_grpc_library)
  cmake_parse_arguments(ARG "" "NAME" "PROTOS;DEPS" ${ARGN})
  add_library(${ARG_NAME} STATIC ${ARG_PROTOS})
  target_link_libraries(${ARG_NAME} PUBLIC hislam_wire gRPC::grpc++ ${ARG_DEPS})
  target_include_directories(${ARG_NAME} PUBLIC ${HISLAM_PROTO_GEN_DIR})
  protobuf_generate(TARGET ${ARG_NAME} LANGUAGE cpp
    IMPORT_DIRS ${HISLAM_PROTO_ROOT}
    PROTOC_OUT_DIR ${HISLAM_PROTO_GEN_DIR})
  protobuf_generate(TARGET ${ARG_NAME} LANGUAGE grpc
    GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
    PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
    IMPORT_DIRS ${HISLAM_PROTO_ROOT}
    PROTOC_OUT_DIR ${HISLAM_PROTO_GEN_DIR})
endfunction()

# The services' API: the public Slam service (slam_service.proto), the internal Mapper service, and the
# standard health-checking protocol for the project's clients.
hislam_add_grpc_library(NAME hislam_grpc_api
  PROTOS hislam/v1/slam_service.proto hislam/v1/mapper_service.proto hislam/v1/backend_service.proto
         grpc/health/v1/health.proto)

# Client channels with the project's message limits, keepalive and optional TLS (services and clients).
hislam_add_library(NAME hislam_grpc_channel
  SRCS wire/channel.cc
  DEPS gRPC::grpc++ absl::status absl::statusor)
