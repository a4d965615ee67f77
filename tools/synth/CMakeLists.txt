# The executable is called hislam_synth; its target needs another name because the library target is
# hislam_synth.
add_executable(hislam_synth_tool main.cc)
set_target_properties(hislam_synth_tool PROPERTIES OUTPUT_NAME hislam_synth)
target_include_directories(hislam_synth_tool PRIVATE ${HISLAM_CLI11_INCLUDE})
target_link_libraries(hislam_synth_tool PRIVATE hislam_synth)
target_compile_options(hislam_synth_tool PRIVATE -Wall -Wextra -Wno-unused-parameter)
