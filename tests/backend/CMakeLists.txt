hislam_add_test(NAME backend_test
  SRCS sim3_pose_graph_test.cc loop_detection_test.cc relative_pose_factor_test.cc loop_verification_test.cc
       global_update_test.cc pgba_test.cc loop_closure_test.cc
  DEPS hislam_backend hislam_backend_tensor hislam_synth)
