// Edge statistics of triangle meshes for the meshing tests.
#pragma once

#include <cstdint>
#include <map>
#include <utility>

#include "common/io/mesh.h"

namespace hislam::testing {

struct EdgeReport {
  int64_t edges = 0;               // undirected edges
  int64_t boundary_edges = 0;      // used by one face
  int64_t non_manifold_edges = 0;  // used by more than two faces
  // Interior edges whose two faces traverse it in the same direction (inconsistent orientation), or
  // directed edges used twice.
  int64_t misoriented_edges = 0;
  int64_t degenerate_faces = 0;  // faces repeating a vertex index

  bool ClosedAndOriented() const {
    return boundary_edges == 0 && non_manifold_edges == 0 && misoriented_edges == 0 && degenerate_faces == 0;
  }
  // V - E + F for a closed mesh.
  int64_t EulerCharacteristic(const TriangleMesh& mesh) const {
    return static_cast<int64_t>(mesh.vertices.size()) - edges + static_cast<int64_t>(mesh.faces.size());
  }
};

inline EdgeReport AnalyzeEdges(const TriangleMesh& mesh) {
  // Undirected edge (min, max) -> (uses as min->max, uses as max->min).
  std::map<std::pair<int, int>, std::pair<int, int>> uses;
  EdgeReport report;
  for (const Eigen::Vector3i& face : mesh.faces) {
    if (face[0] == face[1] || face[1] == face[2] || face[0] == face[2]) ++report.degenerate_faces;
    for (int k = 0; k < 3; ++k) {
      const int a = face[k];
      const int b = face[(k + 1) % 3];
      auto& use = uses[{std::min(a, b), std::max(a, b)}];
      (a < b ? use.first : use.second)++;
    }
  }
  report.edges = static_cast<int64_t>(uses.size());
  for (const auto& [edge, use] : uses) {
    const int total = use.first + use.second;
    if (total == 1) ++report.boundary_edges;
    if (total > 2) ++report.non_manifold_edges;
    if (use.first > 1 || use.second > 1) ++report.misoriented_edges;
  }
  return report;
}

}  // namespace hislam::testing
