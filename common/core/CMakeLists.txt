hislam_add_library(NAME hislam_core
  SRCS allocator.cc parallel.cc
  DEPS absl::status absl::statusor absl::strings absl::str_format Threads::Threads)
if(HISLAM_WITH_CUDA)
  target_compile_definitions(hislam_core PRIVATE HISLAM_WITH_CUDA)
endif()
