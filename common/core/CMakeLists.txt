hislam_add_library(NAME hislam_core
  SRCS allocator.cc parallel.cc
  DEPS absl::status absl::statusor absl::strings absl::str_format Threads::Threads)
