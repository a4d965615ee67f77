// Exact nearest-neighbour queries on a fixed 3D point set (nanoflann KD-tree, point-to-point Euclidean
// distance, the role scipy's cKDTree plays in the NICE-SLAM evaluation scripts). nanoflann stays out of this
// header.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <vector>

namespace hislam {

class PointKdTree {
 public:
  // Copies the points. An empty set is allowed (every query then returns +infinity).
  explicit PointKdTree(std::vector<Eigen::Vector3d> points);
  ~PointKdTree();
  PointKdTree(const PointKdTree&) = delete;
  PointKdTree& operator=(const PointKdTree&) = delete;

  size_t size() const;
  // Euclidean distance from `query` to its nearest point (thread-safe).
  double NearestDistance(const Eigen::Vector3d& query) const;
  // Distances for all queries, computed in parallel over ParallelFor.
  std::vector<double> NearestDistances(const std::vector<Eigen::Vector3d>& queries) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hislam
