# hislam_run: the offline single-process runner (dataset in, trajectories and keyframe depths out).
add_executable(hislam_run main.cc)
target_include_directories(hislam_run PRIVATE ${HISLAM_CLI11_INCLUDE})
target_link_libraries(hislam_run PRIVATE hislam_pipeline hislam_backend_tensor hislam_tracking hislam_mapping hislam_prior_model hislam_priors hislam_eval hislam_datasets hislam_camera hislam_io hislam_core
                                         yaml-cpp)
target_compile_options(hislam_run PRIVATE -Wall -Wextra -Wno-unused-parameter)
