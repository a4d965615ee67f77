hislam_add_test(NAME core_test SRCS allocator_test.cc parallel_test.cc status_macros_test.cc DEPS hislam_core)
if(HISLAM_WITH_CUDA)
  # The test checks which default ApplyCudaAllocatorDefaults applies, which depends on the build.
  target_compile_definitions(core_test PRIVATE HISLAM_WITH_CUDA)
endif()
