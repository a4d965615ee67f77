#include "common/eval/point_kdtree.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <nanoflann.hpp>
#include <utility>

#include "common/core/parallel.h"

namespace hislam {
namespace {

// nanoflann's dataset adaptor interface over a vector of points.
struct PointSetAdaptor {
  const std::vector<Eigen::Vector3d>* points = nullptr;
  size_t kdtree_get_point_count() const { return points->size(); }
  double kdtree_get_pt(size_t index, size_t dim) const { return (*points)[index][static_cast<int>(dim)]; }
  template <class BoundingBox>
  bool kdtree_get_bbox(BoundingBox&) const {
    return false;  // let nanoflann compute it
  }
};

using KdTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, PointSetAdaptor>,
                                                   PointSetAdaptor, 3, uint32_t>;

}  // namespace

struct PointKdTree::Impl {
  std::vector<Eigen::Vector3d> points;
  PointSetAdaptor adaptor;
  std::unique_ptr<KdTree> tree;
};

PointKdTree::PointKdTree(std::vector<Eigen::Vector3d> points) : impl_(std::make_unique<Impl>()) {
  impl_->points = std::move(points);
  impl_->adaptor.points = &impl_->points;
  if (!impl_->points.empty()) {
    // Leaf size 10 is nanoflann's default; larger leaves barely change 1-NN query time on these sizes.
    impl_->tree = std::make_unique<KdTree>(3, impl_->adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  }
}

PointKdTree::~PointKdTree() = default;

size_t PointKdTree::size() const { return impl_->points.size(); }

double PointKdTree::NearestDistance(const Eigen::Vector3d& query) const {
  if (!impl_->tree) return std::numeric_limits<double>::infinity();
  uint32_t index = 0;
  double squared_distance = std::numeric_limits<double>::infinity();
  nanoflann::KNNResultSet<double, uint32_t> result(1);
  result.init(&index, &squared_distance);
  impl_->tree->findNeighbors(result, query.data(), nanoflann::SearchParams());
  return std::sqrt(squared_distance);
}

namespace {

// Spreads the low 10 bits of v so that there are two zero bits between each (for 30-bit Morton codes).
uint32_t SpreadBits(uint32_t v) {
  v &= 0x3ff;
  v = (v | (v << 16)) & 0x30000ff;
  v = (v | (v << 8)) & 0x300f00f;
  v = (v | (v << 4)) & 0x30c30c3;
  v = (v | (v << 2)) & 0x9249249;
  return v;
}

// Query order along a Morton (Z-order) curve over the queries' bounding box: consecutive queries then visit
// the same tree nodes, which keeps them in cache. Random-order queries (surface samples come in random order)
// were measured about 2x slower on 200k-point sets.
std::vector<size_t> SpatialOrder(const std::vector<Eigen::Vector3d>& queries) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const Eigen::Vector3d& q : queries) {
    if (!q.allFinite()) continue;
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
  }
  const Eigen::Vector3d extent = (hi - lo).cwiseMax(Eigen::Vector3d::Constant(1e-300));
  std::vector<std::pair<uint32_t, size_t>> keyed(queries.size());
  for (size_t i = 0; i < queries.size(); ++i) {
    uint32_t code = 0;
    if (queries[i].allFinite()) {
      const Eigen::Vector3d unit = (queries[i] - lo).cwiseQuotient(extent);
      const auto cell = [&](int axis) {
        return static_cast<uint32_t>(std::min(1023.0, unit[axis] * 1024.0));
      };
      code = SpreadBits(cell(0)) | (SpreadBits(cell(1)) << 1) | (SpreadBits(cell(2)) << 2);
    }
    keyed[i] = {code, i};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<size_t> order(queries.size());
  for (size_t i = 0; i < queries.size(); ++i) order[i] = keyed[i].second;
  return order;
}

}  // namespace

std::vector<double> PointKdTree::NearestDistances(const std::vector<Eigen::Vector3d>& queries) const {
  std::vector<double> distances(queries.size());
  const std::vector<size_t> order = SpatialOrder(queries);
  ParallelFor(
      static_cast<int64_t>(queries.size()),
      [&](int64_t begin, int64_t end) {
        for (int64_t k = begin; k < end; ++k) distances[order[k]] = NearestDistance(queries[order[k]]);
      },
      /*min_chunk=*/1024);
  return distances;
}

}  // namespace hislam
