# Benchmarks: programs that print machine-readable timings (never timed unit tests).
add_executable(hislam_bench_io bench_io.cc)
target_link_libraries(hislam_bench_io PRIVATE hislam_io hislam_core)
add_executable(hislam_bench_meshing bench_meshing.cc)
target_link_libraries(hislam_bench_meshing PRIVATE hislam_meshing hislam_core)

# Neural field forward + backward at the paper's mapping batch (2048 rays x 43 samples), CPU or CUDA.
if(TARGET hislam_mapping)
  add_executable(hislam_bench_field bench_field.cc)
  target_include_directories(hislam_bench_field PRIVATE ${HISLAM_CLI11_INCLUDE})
  target_link_libraries(hislam_bench_field PRIVATE hislam_mapping hislam_core)
  target_compile_options(hislam_bench_field PRIVATE -Wall -Wextra -Wno-unused-parameter)
  if(TARGET hislam_sessions)  # the operator profiler (--profile-iterations)
    target_link_libraries(hislam_bench_field PRIVATE hislam_sessions)
    target_compile_definitions(hislam_bench_field PRIVATE HISLAM_BENCH_PROFILE)
  endif()
endif()

# Tracking frontend: features, matching per edge and the whole frontend on a generated sequence.
add_executable(hislam_bench_tracker bench_tracker.cc)
target_include_directories(hislam_bench_tracker PRIVATE ${HISLAM_CLI11_INCLUDE})
target_link_libraries(hislam_bench_tracker PRIVATE hislam_tracking hislam_synth hislam_eval hislam_core)
target_compile_options(hislam_bench_tracker PRIVATE -Wall -Wextra -Wno-unused-parameter)

# Neural map: the online schedule on ground-truth poses and depths, mesh extraction and its accuracy.
if(TARGET hislam_mapping)
  add_executable(hislam_bench_mapper bench_mapper.cc)
  target_include_directories(hislam_bench_mapper PRIVATE ${HISLAM_CLI11_INCLUDE})
  target_link_libraries(hislam_bench_mapper PRIVATE hislam_mapping hislam_synth hislam_eval hislam_io hislam_core)
  target_compile_options(hislam_bench_mapper PRIVATE -Wall -Wextra -Wno-unused-parameter)
endif()

# Loop-closure backend: Sim(3) pose-graph optimisation on drifted loops of 100-1000 keyframes.
add_executable(hislam_bench_pose_graph bench_pose_graph.cc)
target_link_libraries(hislam_bench_pose_graph PRIVATE hislam_backend hislam_core)
target_compile_options(hislam_bench_pose_graph PRIVATE -Wall -Wextra -Wno-unused-parameter)

# Loop-closure PGBA (dense loop terms + relative-pose factors) on drifted loops, CPU or CUDA.
add_executable(hislam_bench_pgba bench_pgba.cc)
target_include_directories(hislam_bench_pgba PRIVATE ${HISLAM_CLI11_INCLUDE})
target_link_libraries(hislam_bench_pgba PRIVATE hislam_backend_tensor hislam_core)
target_compile_options(hislam_bench_pgba PRIVATE -Wall -Wextra -Wno-unused-parameter)

# The whole system on one machine: tracker + backend thread + mapper thread on a generated room (issue 8's
# end-to-end figures). In CUDA builds it also samples the device's memory through the CUDA runtime.
if(TARGET hislam_sessions)
  add_executable(hislam_bench_pipeline bench_pipeline.cc)
  target_include_directories(hislam_bench_pipeline PRIVATE ${HISLAM_CLI11_INCLUDE})
  target_link_libraries(hislam_bench_pipeline PRIVATE hislam_sessions hislam_synth hislam_eval hislam_core)
  target_compile_definitions(hislam_bench_pipeline PRIVATE HISLAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_compile_options(hislam_bench_pipeline PRIVATE -Wall -Wextra -Wno-unused-parameter)
  if(HISLAM_WITH_CUDA)
    find_package(CUDAToolkit QUIET)
    if(TARGET CUDA::cudart)
      target_link_libraries(hislam_bench_pipeline PRIVATE CUDA::cudart)
      target_compile_definitions(hislam_bench_pipeline PRIVATE HISLAM_HAVE_CUDART)
    endif()
  endif()
endif()
