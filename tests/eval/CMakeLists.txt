hislam_add_test(NAME eval_test
  SRCS trajectory_association_test.cc trajectory_metrics_test.cc mesh_metrics_test.cc depth_metrics_test.cc view_coverage_test.cc
       loop_metrics_test.cc
       eval_cli_test.cc
  DEPS hislam_eval hislam_io)
# The CLI smoke test runs the real executable.
target_compile_definitions(eval_test PRIVATE HISLAM_EVAL_EXECUTABLE="$<TARGET_FILE:hislam_eval_tool>")
add_dependencies(eval_test hislam_eval_tool)

# Cross-check of hislam_eval against the independent numpy/scipy reference (tests/eval/evo_reference.py), run
# when Debian's python3-numpy and python3-scipy are installed (scripts/install_deps.sh installs them).
find_program(HISLAM_SYSTEM_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(HISLAM_SYSTEM_PYTHON3)
  execute_process(COMMAND ${HISLAM_SYSTEM_PYTHON3} -c "import numpy, scipy.spatial"
                  RESULT_VARIABLE HISLAM_PY_NUMPY_RESULT OUTPUT_QUIET ERROR_QUIET)
  if(HISLAM_PY_NUMPY_RESULT EQUAL 0)
    add_test(NAME EvalCrossCheck.MatchesIndependentReference
             COMMAND ${HISLAM_SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/cross_check_eval.py
                     $<TARGET_FILE:hislam_eval_tool> --mesh)
    set_tests_properties(EvalCrossCheck.MatchesIndependentReference PROPERTIES TIMEOUT 600)
  else()
    message(STATUS "python3-numpy/scipy missing: the evaluation cross-check test is not registered")
  endif()
endif()
