# One test binary per module; each folder lists its own tests.
foreach(module core geometry camera io datasets synth eval meshing priors tracking mapping backend pipeline wire tools services deploy)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
