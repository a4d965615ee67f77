# Command-line programs built on the SLAM library.
foreach(tool synth eval dataset priors run bench)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${tool}/CMakeLists.txt)
    add_subdirectory(${tool})
  endif()
endforeach()
