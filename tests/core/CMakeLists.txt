hislam_add_test(NAME core_test SRCS parallel_test.cc status_macros_test.cc DEPS hislam_core)
