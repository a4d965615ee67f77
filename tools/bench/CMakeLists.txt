# Benchmarks: programs that print machine-readable timings (never timed unit tests).
add_executable(hislam_bench_io bench_io.cc)
target_link_libraries(hislam_bench_io PRIVATE hislam_io hislam_core)
