# The SLAM library. Nothing in here includes gRPC or protobuf.
# Layers, each linking only those before it:
#   core -> geometry -> camera -> io -> {datasets, synth, eval, meshing, priors}
#   geometry and camera also build *_tensor shared libraries (libtorch): batched math on torch::Tensor
add_subdirectory(core)
add_subdirectory(geometry)
add_subdirectory(camera)
add_subdirectory(io)
add_subdirectory(datasets)
add_subdirectory(synth)
add_subdirectory(eval)
add_subdirectory(meshing)
add_subdirectory(priors)
add_subdirectory(tracking)
add_subdirectory(mapping)
add_subdirectory(backend)

add_subdirectory(pipeline)
