# The executable is called hislam_priors; its target needs another name because the library target is
# hislam_priors.
add_executable(hislam_priors_tool main.cc)
set_target_properties(hislam_priors_tool PROPERTIES OUTPUT_NAME hislam_priors)
target_include_directories(hislam_priors_tool PRIVATE ${HISLAM_CLI11_INCLUDE})
target_link_libraries(hislam_priors_tool PRIVATE hislam_priors hislam_datasets)
target_compile_options(hislam_priors_tool PRIVATE -Wall -Wextra -Wno-unused-parameter)
