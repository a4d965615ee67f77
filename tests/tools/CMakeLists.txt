# End-to-end check of the command-line tools on a small generated sequence (what scripts/demo.sh runs at
# full size): hislam_synth -> hislam_dataset (Replica reader) -> hislam_eval ate / mesh.
add_test(NAME ToolsPipeline.GeneratesReadsAndEvaluatesASequence
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tools_pipeline_test.sh
                 $<TARGET_FILE:hislam_synth_tool> $<TARGET_FILE:hislam_dataset> $<TARGET_FILE:hislam_eval_tool>
                 ${CMAKE_CURRENT_BINARY_DIR}/pipeline)
set_tests_properties(ToolsPipeline.GeneratesReadsAndEvaluatesASequence PROPERTIES TIMEOUT 300)

add_test(NAME ToolsRun.TracksASequenceAndWritesItsOutputs
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_smoke_test.sh
                 $<TARGET_FILE:hislam_synth_tool> $<TARGET_FILE:hislam_run> $<TARGET_FILE:hislam_eval_tool>
                 ${CMAKE_CURRENT_BINARY_DIR}/run_smoke $<TARGET_FILE:hislam_priors_tool>)
set_tests_properties(ToolsRun.TracksASequenceAndWritesItsOutputs PROPERTIES TIMEOUT 300)
