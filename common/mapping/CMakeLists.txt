# The mapper's neural field (paper Sec. III-C): hash grid, positional encoding, SDF and colour networks, SDF
# volume rendering and the mapping losses, all on libtorch tensors (CPU or CUDA). Shared because its headers
# expose torch types. Sources are globbed: more mapper files (meshing, the map itself) join this library.
file(GLOB HISLAM_MAPPING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
if(HISLAM_MAPPING_SOURCES)
hislam_add_library(NAME hislam_mapping SHARED
  SRCS ${HISLAM_MAPPING_SOURCES}
  DEPS hislam_core hislam_camera hislam_camera_tensor hislam_geometry hislam_meshing hislam_io Eigen3::Eigen absl::status absl::statusor absl::strings absl::str_format ${TORCH_LIBRARIES})
endif()
