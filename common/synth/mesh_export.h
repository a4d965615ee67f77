// The ground-truth triangle mesh of a synthetic Scene.
//
// Planar surfaces are split into grid cells whose triangles have edges no longer than max_edge_m; cylinders
// and spheres are tessellated so that the mesh deviates from the true surface by at most max_surface_error_m,
// with every vertex exactly on the true surface. Vertex colours are the surface albedo (the unlit baked
// texture); faces are counter-clockwise and normals point to the visible side (into the room for walls, floor
// and ceiling; outward for objects).
#pragma once

#include "absl/status/status.h"
#include "common/io/mesh.h"
#include "common/synth/scene.h"

namespace hislam {

struct MeshExportOptions {
  double max_edge_m = 0.1;              // longest triangle edge on planar surfaces (m)
  double max_surface_error_m = 5e-4;    // largest distance between the mesh and a curved surface (m)
  bool include_hidden_bottoms = false;  // also export the bottom faces of objects standing on the floor

  absl::Status Validate() const;
};

TriangleMesh ExportSceneMesh(const Scene& scene, const MeshExportOptions& options = MeshExportOptions());

}  // namespace hislam
