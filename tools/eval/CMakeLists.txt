# The executable is called hislam_eval; its target needs another name because the library target is
# hislam_eval.
add_executable(hislam_eval_tool main.cc)
set_target_properties(hislam_eval_tool PROPERTIES OUTPUT_NAME hislam_eval)
target_include_directories(hislam_eval_tool PRIVATE ${HISLAM_CLI11_INCLUDE})
target_link_libraries(hislam_eval_tool PRIVATE hislam_eval)
target_compile_options(hislam_eval_tool PRIVATE -Wall -Wextra -Wno-unused-parameter)
