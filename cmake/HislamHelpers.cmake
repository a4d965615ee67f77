# Small wrappers that keep each folder's CMakeLists.txt a list of sources.
#
#   hislam_add_library(NAME hislam_io SRCS a.cc b.cc DEPS hislam_geometry PRIVATE_DEPS PNG::PNG [SHARED])
#   hislam_add_test(NAME io_test SRCS a_test.cc DEPS hislam_io)
#
# Libraries get the repository root as their public include directory, so every header is included as
# "common/<layer>/<file>.h".

function(hislam_add_library)
  cmake_parse_arguments(ARG "SHARED" "NAME" "SRCS;DEPS;PRIVATE_DEPS" ${ARGN})
  if(ARG_SHARED)
    add_library(${ARG_NAME} SHARED ${ARG_SRCS})
  else()
    add_library(${ARG_NAME} STATIC ${ARG_SRCS})
  endif()
  target_include_directories(${ARG_NAME} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${ARG_NAME} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  target_compile_options(${ARG_NAME} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wno-unused-parameter>)
endfunction()

# One test binary per module keeps link time (and CI time) down. Tests are registered one by one with
# gtest_discover_tests so that ctest reports each TEST() separately.
function(hislam_add_test)
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT" "SRCS;DEPS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  add_executable(${ARG_NAME} ${ARG_SRCS})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main GTest::gmock)
  target_include_directories(${ARG_NAME} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${ARG_NAME} PRIVATE
    HISLAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    HISLAM_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
  include(GoogleTest)
  # One OpenMP thread per test process: ctest runs as many tests in parallel as there are cores, and libtorch's
  # spinning OpenMP workers of two concurrent processes slowed the frontend test from 15 s to over 120 s on
  # the 2-core machine.
  gtest_discover_tests(${ARG_NAME} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT ${ARG_TIMEOUT}
                       ENVIRONMENT "OMP_NUM_THREADS=1")
endfunction()
