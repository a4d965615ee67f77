# The mapper's neural field (paper Sec. III-C): hash grid, positional encoding, SDF and colour networks, SDF
# volume rendering and the mapping losses, all on libtorch tensors (CPU or CUDA). Shared because its headers
# expose torch types. Sources are globbed: more mapper files (meshing, the map itself) join this library.
# CUDA builds add fused kernels for the hash-grid encoding (hash_grid_kernels.cu), the rest of the field
# query (field_kernels.cu) and the rendering with the losses (rendering_loss_kernels.cu), pure CUDA like the
# tracking kernels; the tensor code is their CPU path and reference.
file(GLOB HISLAM_MAPPING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
if(HISLAM_WITH_CUDA)
  add_library(hislam_mapping_kernels STATIC hash_grid_kernels.cu field_kernels.cu rendering_loss_kernels.cu)
  find_package(CUDAToolkit REQUIRED)
  set_target_properties(hislam_mapping_kernels PROPERTIES POSITION_INDEPENDENT_CODE ON CUDA_RUNTIME_LIBRARY Shared)
  target_link_libraries(hislam_mapping_kernels PUBLIC CUDA::cudart)
  target_include_directories(hislam_mapping_kernels PRIVATE ${PROJECT_SOURCE_DIR})
endif()
if(HISLAM_MAPPING_SOURCES)
hislam_add_library(NAME hislam_mapping SHARED
  SRCS ${HISLAM_MAPPING_SOURCES}
  DEPS hislam_core hislam_camera hislam_camera_tensor hislam_geometry hislam_meshing hislam_io Eigen3::Eigen absl::status absl::statusor absl::strings absl::str_format ${TORCH_LIBRARIES})
if(HISLAM_WITH_CUDA)
  target_compile_definitions(hislam_mapping PRIVATE HISLAM_WITH_CUDA)
  target_link_libraries(hislam_mapping PRIVATE hislam_mapping_kernels)
endif()
endif()
