hislam_add_test(NAME synth_test
  SRCS random_test.cc texture_test.cc scene_test.cc camera_path_test.cc raycaster_test.cc mesh_export_test.cc
       synth_options_test.cc writer_test.cc
  DEPS hislam_synth hislam_io)
