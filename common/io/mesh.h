// Triangle meshes and point clouds as written to / read from PLY.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace hislam {

using Color3u8 = Eigen::Matrix<uint8_t, 3, 1>;

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Color3u8> colors;          // empty or one per vertex
  std::vector<Eigen::Vector3f> normals;  // empty or one per vertex
  std::vector<Eigen::Vector3i> faces;    // vertex indices, counter-clockwise seen from outside
  bool HasColors() const { return !colors.empty() && colors.size() == vertices.size(); }
  bool HasNormals() const { return !normals.empty() && normals.size() == vertices.size(); }
};

// A point cloud is a mesh without faces.
using PointCloud = TriangleMesh;

}  // namespace hislam
