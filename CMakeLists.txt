cmake_minimum_required(VERSION 3.18)
project(hislam VERSION 0.1.0 LANGUAGES CXX C)

# ---------------------------------------------------------------------------
# Options
option(HISLAM_WITH_CUDA "Build the CUDA fast paths (needs nvcc and a CUDA libtorch)" OFF)
option(HISLAM_WITH_OPENCV "Use OpenCV for video files and camera capture" ON)
option(HISLAM_BUILD_TESTS "Build the unit tests" ON)
option(HISLAM_WITH_GRPC "Build the gRPC proto / wire library" ON)
option(HISLAM_OPERATOR_PROFILE "Benchmarks can record libtorch's operator profile (Kineto)" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# Use ccache when it is installed: CI rebuilds from a clean clone, and libtorch headers are expensive.
find_program(HISLAM_CCACHE ccache)
if(HISLAM_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${HISLAM_CCACHE})
  set(CMAKE_C_COMPILER_LAUNCHER ${HISLAM_CCACHE})
  set(CMAKE_CUDA_COMPILER_LAUNCHER ${HISLAM_CCACHE})
endif()

if(HISLAM_WITH_CUDA)
  enable_language(CUDA)
  if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
    set(CMAKE_CUDA_ARCHITECTURES 90)  # H100 / H200 (Hopper)
  endif()
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(HislamHelpers)

# ---------------------------------------------------------------------------
# Dependencies
find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(absl REQUIRED)
find_package(Torch REQUIRED)
find_package(PNG REQUIRED)
find_package(nanoflann QUIET)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 QUIET)
find_path(HISLAM_CLI11_INCLUDE CLI/CLI.hpp REQUIRED)
find_path(HISLAM_NANOFLANN_INCLUDE nanoflann.hpp REQUIRED)
find_path(HISLAM_TURBOJPEG_INCLUDE turbojpeg.h REQUIRED)
find_library(HISLAM_TURBOJPEG_LIBRARY NAMES turbojpeg REQUIRED)
find_package(OpenMP)

if(HISLAM_WITH_OPENCV)
  find_package(OpenCV QUIET COMPONENTS core imgproc videoio)
  if(NOT OpenCV_FOUND)
    message(STATUS "OpenCV not found: video files and cameras are disabled")
    set(HISLAM_WITH_OPENCV OFF)
  endif()
endif()

if(HISLAM_WITH_GRPC)
  find_package(Protobuf REQUIRED)
  find_package(gRPC CONFIG REQUIRED)
endif()

if(HISLAM_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
endif()

# ---------------------------------------------------------------------------
# Layers: common/ (SLAM library, no gRPC) <- proto/ (wire types, no torch) <- services/ <- clients/
add_subdirectory(common)
if(HISLAM_WITH_GRPC)
  add_subdirectory(proto)
endif()
add_subdirectory(services)
add_subdirectory(clients)
add_subdirectory(tools)
if(HISLAM_BUILD_TESTS)
  add_subdirectory(tests)
endif()
