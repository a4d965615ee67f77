#include "common/meshing/marching_cubes.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <iterator>
#include <limits>
#include <map>
#include <numeric>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/core/check.h"
#include "common/core/parallel.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

// ---------------------------------------------------------------------------------------------------------
// Cube topology and the case table, both generated here (nothing is tabulated by hand).
//
// Corner c of a cell sits at offset (c & 1, (c >> 1) & 1, (c >> 2) & 1). Edge e = 4 * axis + k joins corner
// edge_corner[e][0] (the k-th corner whose `axis` bit is 0) with edge_corner[e][1] = that | (1 << axis).
// Face f = 2 * axis + side is the cell face whose corners have `axis` bit == side.

// A cell has at most 12 crossed edges; a loop of L crossings gives L - 2 triangles, or L around a centre
// vertex, so no case needs more than 12 triangles.
constexpr int kMaxCaseTriangles = 16;
// Edge slot of a case's centre vertex (a vertex inside the cell, see BuildCase).
constexpr int kCentreSlot = 12;

struct CubeTopology {
  std::array<std::array<int, 2>, 12> edge_corner;
  std::array<int, 12> edge_axis;
  std::array<std::array<int, 8>, 8> edge_between;  // -1 where the corners do not share an edge
  // Corners of each face in counter-clockwise order seen from outside the cell (outward normal towards the
  // viewer).
  std::array<std::array<int, 4>, 6> face_cycle;
  // Corners of each face at (u, v) = (0, 0), (1, 0), (0, 1), (1, 1), u < v the two other axes in increasing
  // order: an order that does not depend on the side, so the two cells sharing a face see the same values in
  // the same order (and take the same decision).
  std::array<std::array<int, 4>, 6> face_canonical;
  std::array<uint8_t, 12> edge_faces;  // bit f: the edge lies on face f
};

int CornerAt(int axis_a, int bit_a, int axis_b, int bit_b, int axis_c, int bit_c) {
  return (bit_a << axis_a) | (bit_b << axis_b) | (bit_c << axis_c);
}

CubeTopology BuildTopology() {
  CubeTopology topology;
  for (auto& row : topology.edge_between) row.fill(-1);
  topology.edge_faces.fill(0);
  for (int axis = 0; axis < 3; ++axis) {
    int k = 0;
    for (int corner = 0; corner < 8; ++corner) {
      if ((corner >> axis) & 1) continue;
      const int e = 4 * axis + k++;
      const int other = corner | (1 << axis);
      topology.edge_corner[e] = {corner, other};
      topology.edge_axis[e] = axis;
      topology.edge_between[corner][other] = e;
      topology.edge_between[other][corner] = e;
    }
  }
  for (int axis = 0; axis < 3; ++axis) {
    // (u, v, axis) cyclic is right-handed: e_u x e_v = e_axis, so (0,0) (1,0) (1,1) (0,1) in (u, v) is
    // counter-clockwise seen from +axis.
    const int u = (axis + 1) % 3;
    const int v = (axis + 2) % 3;
    const int lo = std::min(u, v);
    const int hi = std::max(u, v);
    for (int side = 0; side < 2; ++side) {
      const int f = 2 * axis + side;
      std::array<int, 4> cycle = {CornerAt(axis, side, u, 0, v, 0), CornerAt(axis, side, u, 1, v, 0),
                                  CornerAt(axis, side, u, 1, v, 1), CornerAt(axis, side, u, 0, v, 1)};
      // The outward normal of the side-0 face is -axis: reverse to stay counter-clockwise from outside.
      if (side == 0) std::reverse(cycle.begin(), cycle.end());
      topology.face_cycle[f] = cycle;
      for (int i = 0; i < 4; ++i) {
        topology.edge_faces[topology.edge_between[cycle[i]][cycle[(i + 1) % 4]]] |= 1 << f;
      }
      topology.face_canonical[f] = {CornerAt(axis, side, lo, 0, hi, 0), CornerAt(axis, side, lo, 1, hi, 0),
                                    CornerAt(axis, side, lo, 0, hi, 1), CornerAt(axis, side, lo, 1, hi, 1)};
    }
  }
  return topology;
}

struct CubeCase {
  uint8_t num_triangles = 0;
  std::array<uint8_t, 3 * kMaxCaseTriangles> edges{};  // edge slots 0..11, or kCentreSlot
  uint8_t num_centre_edges = 0;                        // the loop around the centre vertex, if any
  std::array<uint8_t, 12> centre_edges{};
};

// Triangulates a loop of crossing points (cell edges, in boundary order) without chords that lie on a cell
// face. Such a chord joins two crossings of one face that no segment joins; the cell across that face can
// produce the same chord, and the edge would then have four triangles. Any chord through the cell interior
// is private to the cell. Among the triangulations without face chords (dynamic programming over the
// polygon), the one with the shortest chords (between edge midpoints) is taken. Returns false when every
// triangulation needs a face chord (some loops of 8, 9 and 12 crossings).
bool TriangulateLoop(const CubeTopology& topology, const std::vector<int>& loop, CubeCase* out) {
  const int n = static_cast<int>(loop.size());
  const auto midpoint = [&](int e) {
    const int a = topology.edge_corner[e][0], b = topology.edge_corner[e][1];
    return Eigen::Vector3d(((a & 1) + (b & 1)) * 0.5, (((a >> 1) & 1) + ((b >> 1) & 1)) * 0.5,
                           (((a >> 2) & 1) + ((b >> 2) & 1)) * 0.5);
  };
  constexpr double kFaceChord = 1e6;
  const auto chord_cost = [&](int i, int j) {
    if (j - i == 1 || (i == 0 && j == n - 1)) return 0.0;  // a loop segment
    const double length = (midpoint(loop[i]) - midpoint(loop[j])).norm();
    return (topology.edge_faces[loop[i]] & topology.edge_faces[loop[j]]) ? kFaceChord + length : length;
  };
  // cost[i][j]: best triangulation of the sub-polygon loop[i..j] closed by the chord (i, j).
  std::vector<std::vector<double>> cost(n, std::vector<double>(n, 0.0));
  std::vector<std::vector<int>> split(n, std::vector<int>(n, -1));
  for (int length = 2; length < n; ++length) {
    for (int i = 0; i + length < n; ++i) {
      const int j = i + length;
      cost[i][j] = std::numeric_limits<double>::infinity();
      for (int k = i + 1; k < j; ++k) {
        const double c = cost[i][k] + cost[k][j] + chord_cost(i, k) + chord_cost(k, j);
        if (c < cost[i][j]) {
          cost[i][j] = c;
          split[i][j] = k;
        }
      }
    }
  }
  if (cost[0][n - 1] >= kFaceChord) return false;
  // Triangles (i, k, j) with i < k < j keep the loop's orientation.
  std::vector<std::pair<int, int>> stack = {{0, n - 1}};
  while (!stack.empty()) {
    const auto [i, j] = stack.back();
    stack.pop_back();
    if (j - i < 2) continue;
    const int k = split[i][j];
    HISLAM_CHECK(out->num_triangles < kMaxCaseTriangles);
    uint8_t* triangle = &out->edges[3 * out->num_triangles++];
    triangle[0] = static_cast<uint8_t>(loop[i]);
    triangle[1] = static_cast<uint8_t>(loop[k]);
    triangle[2] = static_cast<uint8_t>(loop[j]);
    stack.push_back({k, j});
    stack.push_back({i, k});
  }
  return true;
}

// The triangles of one cell for corner sign mask `inside_mask` (bit c set: corner c is inside, SDF < iso)
// and, for faces with four crossings, `connect_bits` (bit f set: the inside corners of face f are connected
// across the face, because the bilinear interpolant is negative at its saddle point).
//
// Construction: on every face, the crossing points are joined into directed segments that keep the inside
// region on their right seen from outside the cell. Walking a face's boundary counter-clockwise, a crossed
// edge either enters the inside region or leaves it; a segment runs from an entering edge to a leaving one
// (with two crossings the pairing is unique; with four it is chosen by connect_bits). Every crossed edge
// belongs to two faces and is entered on one and left on the other, so the segments chain into closed
// loops on the cell surface. A loop bounds a surface patch whose normal, by the right-hand rule, points to
// the outside region. It is triangulated without chords on the cell faces (TriangulateLoop) or, where that
// is impossible, as a fan around a centre vertex at the mean of its crossings (at most one such loop per
// cell: it has >= 8 of the 12 edges).
CubeCase BuildCase(const CubeTopology& topology, int inside_mask, int connect_bits) {
  const auto inside = [&](int corner) { return (inside_mask >> corner) & 1; };
  std::array<int, 12> next;
  next.fill(-1);
  std::array<int, 12> incoming{};
  for (int f = 0; f < 6; ++f) {
    const auto& cycle = topology.face_cycle[f];
    std::array<int, 4> edge{};
    std::array<bool, 4> enters{};
    int count = 0;
    for (int i = 0; i < 4; ++i) {
      const int a = cycle[i];
      const int b = cycle[(i + 1) % 4];
      if (inside(a) == inside(b)) continue;
      edge[count] = topology.edge_between[a][b];
      enters[count] = !inside(a) && inside(b);
      ++count;
    }
    const auto link = [&](int from, int to) {
      HISLAM_CHECK(next[from] == -1);
      next[from] = to;
      ++incoming[to];
    };
    if (count == 2) {
      if (enters[0]) {
        link(edge[0], edge[1]);
      } else {
        link(edge[1], edge[0]);
      }
    } else if (count == 4) {
      // All four face edges are crossed, alternating enter / leave. Separating the inside corners cuts each
      // of them off (entering edge -> the next edge counter-clockwise); connecting them cuts off the outside
      // corners instead (entering edge -> the previous edge).
      const bool connect = (connect_bits >> f) & 1;
      for (int i = 0; i < 4; ++i) {
        if (enters[i]) link(edge[i], edge[connect ? (i + 3) % 4 : (i + 1) % 4]);
      }
    } else {
      HISLAM_CHECK(count == 0);
    }
  }
  CubeCase result;
  std::array<bool, 12> visited{};
  for (int start = 0; start < 12; ++start) {
    if (next[start] < 0 || visited[start]) continue;
    std::vector<int> loop;
    for (int e = start; !visited[e]; e = next[e]) {
      HISLAM_CHECK(next[e] >= 0 && incoming[e] == 1);
      visited[e] = true;
      loop.push_back(e);
    }
    HISLAM_CHECK(loop.size() >= 3);
    if (TriangulateLoop(topology, loop, &result)) continue;
    HISLAM_CHECK(result.num_centre_edges == 0);
    result.num_centre_edges = static_cast<uint8_t>(loop.size());
    for (size_t j = 0; j < loop.size(); ++j) {
      result.centre_edges[j] = static_cast<uint8_t>(loop[j]);
      HISLAM_CHECK(result.num_triangles < kMaxCaseTriangles);
      uint8_t* triangle = &result.edges[3 * result.num_triangles++];
      triangle[0] = static_cast<uint8_t>(loop[j]);
      triangle[1] = static_cast<uint8_t>(loop[(j + 1) % loop.size()]);
      triangle[2] = kCentreSlot;
    }
  }
  return result;
}

struct CaseTables {
  CubeTopology topology;
  std::vector<CubeCase> cases;         // [inside_mask * 64 + connect_bits]
  std::array<uint8_t, 256> ambiguous;  // bit f: face f has four crossings for this mask
};

const CaseTables& Tables() {
  static const CaseTables* const tables = [] {
    auto* t = new CaseTables;
    t->topology = BuildTopology();
    t->cases.resize(256 * 64);
    for (int mask = 0; mask < 256; ++mask) {
      uint8_t ambiguous = 0;
      for (int f = 0; f < 6; ++f) {
        const auto& c = t->topology.face_canonical[f];
        const int b00 = (mask >> c[0]) & 1, b10 = (mask >> c[1]) & 1;
        const int b01 = (mask >> c[2]) & 1, b11 = (mask >> c[3]) & 1;
        if (b00 == b11 && b10 == b01 && b00 != b10) ambiguous |= 1 << f;
      }
      t->ambiguous[mask] = ambiguous;
      for (int bits = 0; bits < 64; ++bits) {
        // Bits of unambiguous faces do not matter; fill those entries from the canonical one.
        t->cases[mask * 64 + bits] = (bits & ~ambiguous) ? t->cases[mask * 64 + (bits & ambiguous)]
                                                         : BuildCase(t->topology, mask, bits);
      }
    }
    return t;
  }();
  return *tables;
}

// ---------------------------------------------------------------------------------------------------------
// Extraction.

Eigen::Vector3f SamplePosition(const Eigen::Vector3f& origin, float voxel_size, int64_t x, int64_t y,
                               int64_t z) {
  return Eigen::Vector3f(origin.x() + voxel_size * static_cast<float>(x),
                         origin.y() + voxel_size * static_cast<float>(y),
                         origin.z() + voxel_size * static_cast<float>(z));
}

// The crossing on the grid edge from sample (x, y, z) along `axis`, where the values minus iso are d0, d1
// (opposite signs). Dense and chunked extraction both call this with global sample indices.
Eigen::Vector3f InterpolateEdge(const Eigen::Vector3f& origin, float voxel_size, int64_t x, int64_t y,
                                int64_t z, int axis, float d0, float d1) {
  const Eigen::Vector3f p0 = SamplePosition(origin, voxel_size, x, y, z);
  const Eigen::Vector3f p1 =
      SamplePosition(origin, voxel_size, x + (axis == 0), y + (axis == 1), z + (axis == 2));
  const float t = d0 / (d0 - d1);
  return p0 + t * (p1 - p0);
}

// A grid of samples in memory, in SdfGrid's layout.
struct GridView {
  const float* values = nullptr;
  int nx = 0, ny = 0, nz = 0;

  int64_t NumSamples() const { return static_cast<int64_t>(nx) * ny * static_cast<int64_t>(nz); }
};

// Vertex keys of a grid: 3 * (index of the edge's lower sample) + axis for a crossing on a grid edge, and
// 3 * NumSamples() + (cell index x + (nx - 1) * (y + (ny - 1) * z)) for a cell's centre vertex. Sorting by
// key gives the documented vertex order.
class CellScanner {
 public:
  CellScanner(const GridView& grid, float iso_level)
      : grid_(grid), iso_level_(iso_level), tables_(Tables()), centre_base_(3 * grid.NumSamples()) {
    const int64_t sy = grid.nx;
    const int64_t sz = static_cast<int64_t>(grid.nx) * grid.ny;
    for (int c = 0; c < 8; ++c) corner_offset_[c] = (c & 1) + ((c >> 1) & 1) * sy + ((c >> 2) & 1) * sz;
    const CubeTopology& topology = tables_.topology;
    for (int e = 0; e < 12; ++e) {
      key_offset_[e] = 3 * corner_offset_[topology.edge_corner[e][0]] + topology.edge_axis[e];
    }
  }

  const GridView& grid() const { return grid_; }
  int64_t centre_base() const { return centre_base_; }
  int64_t CellIndex(int64_t x, int64_t y, int64_t z) const {
    return x + static_cast<int64_t>(grid_.nx - 1) * (y + static_cast<int64_t>(grid_.ny - 1) * z);
  }

  // The case of the cell whose lowest corner is sample `base`, with *d = corner values minus iso; nullptr
  // when the cell has a non-finite corner or no sign change.
  const CubeCase* Case(int64_t base, std::array<float, 8>* d) const {
    int mask = 0;
    bool finite = true;
    for (int c = 0; c < 8; ++c) {
      (*d)[c] = grid_.values[base + corner_offset_[c]] - iso_level_;
      finite = finite && std::isfinite((*d)[c]);
      mask |= ((*d)[c] < 0.0f) << c;
    }
    if (!finite || mask == 0 || mask == 255) return nullptr;
    int connect_bits = 0;
    if (const uint8_t ambiguous = tables_.ambiguous[mask]) {
      for (int f = 0; f < 6; ++f) {
        if (!((ambiguous >> f) & 1)) continue;
        // Asymptotic decider: the bilinear interpolant on the face has the saddle value
        // (d00 d11 - d10 d01) / (d00 + d11 - d10 - d01); the denominator is non-zero on ambiguous faces.
        const auto& c = tables_.topology.face_canonical[f];
        const double d00 = (*d)[c[0]], d10 = (*d)[c[1]], d01 = (*d)[c[2]], d11 = (*d)[c[3]];
        const double saddle = (d00 * d11 - d10 * d01) / (d00 + d11 - d10 - d01);
        if (saddle < 0.0) connect_bits |= 1 << f;
      }
    }
    return &tables_.cases[mask * 64 + connect_bits];
  }

  // Triangles of the cells in layer z as vertex keys, in cell order; with `cells`, each triangle's cell.
  void ExtractLayer(int z, std::vector<int64_t>* keys, std::vector<int64_t>* cells) const {
    // Most cells are far from the surface. A first pass per row of cells classifies each column of four
    // samples (y, z), (y + 1, z), (y, z + 1), (y + 1, z + 1) once, so that a cell is rejected from two
    // column codes without reading its eight values again. Bit j of a code (j = dy + 2 dz) is set when that
    // sample is inside; bit 4 when any of them is not finite.
    const int nx = grid_.nx;
    std::vector<uint8_t> column(nx);
    std::array<float, 8> d;
    for (int y = 0; y + 1 < grid_.ny; ++y) {
      const int64_t row = static_cast<int64_t>(nx) * (y + static_cast<int64_t>(grid_.ny) * z);
      for (int x = 0; x < nx; ++x) {
        uint8_t code = 0;
        for (int j = 0; j < 4; ++j) {
          const float value = grid_.values[row + x + corner_offset_[2 * j]] - iso_level_;
          code |= (value < 0.0f) << j;
          if (!std::isfinite(value)) code |= 16;
        }
        column[x] = code;
      }
      for (int x = 0; x + 1 < nx; ++x) {
        const int pair = column[x] | column[x + 1];
        if (pair & 16) continue;  // unobserved corner
        if ((column[x] == 0 && column[x + 1] == 0) || (column[x] == 15 && column[x + 1] == 15)) continue;
        const int64_t base = row + x;
        const CubeCase* cube_case = Case(base, &d);
        if (cube_case == nullptr) continue;
        const int64_t cell = CellIndex(x, y, z);
        for (int i = 0; i < 3 * cube_case->num_triangles; ++i) {
          const int slot = cube_case->edges[i];
          keys->push_back(slot == kCentreSlot ? centre_base_ + cell : 3 * base + key_offset_[slot]);
        }
        if (cells != nullptr) cells->insert(cells->end(), cube_case->num_triangles, cell);
      }
    }
  }

  // Position of vertex `key`, for a grid whose sample (0, 0, 0) is the global sample `start` of the global
  // grid (origin, voxel_size). Uses global indices so that every chunk computes the same positions.
  Eigen::Vector3f VertexPosition(int64_t key, const Eigen::Vector3i& start, const Eigen::Vector3f& origin,
                                 float voxel_size) const {
    const int64_t nx = grid_.nx;
    const int64_t nxy = nx * grid_.ny;
    const auto crossing = [&](int64_t sample, int axis, float d0, float d1) {
      return InterpolateEdge(origin, voxel_size, start.x() + sample % nx,
                             start.y() + (sample / nx) % grid_.ny, start.z() + sample / nxy, axis, d0, d1);
    };
    if (key < centre_base_) {
      const int64_t sample = key / 3;
      const int axis = static_cast<int>(key % 3);
      const int64_t neighbour = sample + (axis == 0 ? 1 : axis == 1 ? nx : nxy);
      return crossing(sample, axis, grid_.values[sample] - iso_level_, grid_.values[neighbour] - iso_level_);
    }
    // A centre vertex: the mean of the crossings of its loop.
    const int64_t cell = key - centre_base_;
    const int64_t cx = cell % (nx - 1);
    const int64_t cy = (cell / (nx - 1)) % (grid_.ny - 1);
    const int64_t cz = cell / ((nx - 1) * (grid_.ny - 1));
    const int64_t base = cx + nx * cy + nxy * cz;
    std::array<float, 8> d;
    const CubeCase* cube_case = Case(base, &d);
    HISLAM_CHECK(cube_case != nullptr && cube_case->num_centre_edges > 0);
    const CubeTopology& topology = tables_.topology;
    Eigen::Vector3f sum = Eigen::Vector3f::Zero();
    for (int i = 0; i < cube_case->num_centre_edges; ++i) {
      const int e = cube_case->centre_edges[i];
      const int c0 = topology.edge_corner[e][0];
      const int c1 = topology.edge_corner[e][1];
      sum += crossing(base + corner_offset_[c0], topology.edge_axis[e], d[c0], d[c1]);
    }
    return sum / static_cast<float>(cube_case->num_centre_edges);
  }

 private:
  GridView grid_;
  float iso_level_;
  const CaseTables& tables_;
  int64_t centre_base_;
  std::array<int64_t, 8> corner_offset_;
  std::array<int64_t, 12> key_offset_;
};

// Sorted unique union of lists that are each sorted and unique and overlap only where a list's head meets
// the previous list's tail (true for the edge keys of consecutive layers), in about linear time.
std::vector<int64_t> MergeSortedUnique(const std::vector<std::vector<int64_t>>& lists) {
  size_t total = 0;
  for (const auto& list : lists) total += list.size();
  std::vector<int64_t> result;
  result.reserve(total);
  std::vector<int64_t> tail;
  for (const auto& list : lists) {
    if (list.empty()) continue;
    const auto split = std::lower_bound(result.begin(), result.end(), list.front());
    tail.assign(split, result.end());
    result.erase(split, result.end());
    std::set_union(tail.begin(), tail.end(), list.begin(), list.end(), std::back_inserter(result));
  }
  return result;
}

// Triangles of all cells of a grid: per-layer vertex keys (and cells), and the sorted unique keys.
struct GridTriangles {
  std::vector<std::vector<int64_t>> layer_keys;
  std::vector<std::vector<int64_t>> layer_cells;
  std::vector<int64_t> unique_keys;
};

GridTriangles ExtractGridTriangles(const CellScanner& scanner, bool with_cells) {
  GridTriangles out;
  const GridView& grid = scanner.grid();
  const int layers = std::max(0, grid.nz - 1);
  if (grid.nx < 2 || grid.ny < 2 || layers == 0) return out;
  out.layer_keys.resize(layers);
  if (with_cells) out.layer_cells.resize(layers);
  // Edge keys of neighbouring layers overlap (the shared sample layer), centre keys never do.
  std::vector<std::vector<int64_t>> layer_edges(layers);
  std::vector<std::vector<int64_t>> layer_centres(layers);
  ParallelFor(layers, [&](int64_t begin, int64_t end) {
    for (int64_t z = begin; z < end; ++z) {
      scanner.ExtractLayer(static_cast<int>(z), &out.layer_keys[z],
                           with_cells ? &out.layer_cells[z] : nullptr);
      std::vector<int64_t>& unique = layer_edges[z];
      unique = out.layer_keys[z];
      std::sort(unique.begin(), unique.end());
      unique.erase(std::unique(unique.begin(), unique.end()), unique.end());
      const auto centres = std::lower_bound(unique.begin(), unique.end(), scanner.centre_base());
      layer_centres[z].assign(centres, unique.end());
      unique.erase(centres, unique.end());
    }
  });
  out.unique_keys = MergeSortedUnique(layer_edges);
  for (const auto& centres : layer_centres)
    out.unique_keys.insert(out.unique_keys.end(), centres.begin(), centres.end());
  return out;
}

absl::Status CheckVertexCount(size_t count) {
  if (count > static_cast<size_t>(std::numeric_limits<int32_t>::max())) {
    return absl::ResourceExhaustedError(
        absl::StrCat("marching cubes: ", count, " vertices do not fit 32-bit face indices"));
  }
  return absl::OkStatus();
}

// Faces from triangle edge keys (in the order given) and the sorted vertex keys.
void KeysToFaces(const std::vector<int64_t>& sorted_vertex_keys, const std::vector<int64_t>& triangle_keys,
                 Eigen::Vector3i* faces) {
  ParallelFor(
      static_cast<int64_t>(triangle_keys.size() / 3),
      [&](int64_t begin, int64_t end) {
        for (int64_t t = begin; t < end; ++t) {
          for (int k = 0; k < 3; ++k) {
            const auto it = std::lower_bound(sorted_vertex_keys.begin(), sorted_vertex_keys.end(),
                                             triangle_keys[3 * t + k]);
            faces[t][k] = static_cast<int>(it - sorted_vertex_keys.begin());
          }
        }
      },
      4096);
}

absl::Status RunSdf(const SdfFunction& sdf, const std::vector<Eigen::Vector3f>& points,
                    int64_t max_points_per_query, std::vector<float>* values) {
  values->resize(points.size());
  std::vector<Eigen::Vector3f> batch;
  std::vector<float> batch_values;
  for (size_t begin = 0; begin < points.size(); begin += max_points_per_query) {
    const size_t end = std::min(points.size(), begin + static_cast<size_t>(max_points_per_query));
    const bool whole = begin == 0 && end == points.size();
    if (!whole) batch.assign(points.begin() + begin, points.begin() + end);
    batch_values.clear();
    RETURN_IF_ERROR(sdf(whole ? points : batch, &batch_values));
    if (batch_values.size() != end - begin) {
      return absl::InvalidArgumentError(absl::StrCat("marching cubes: the SDF function returned ",
                                                     batch_values.size(), " values for ", end - begin,
                                                     " points"));
    }
    std::copy(batch_values.begin(), batch_values.end(), values->begin() + begin);
  }
  return absl::OkStatus();
}

absl::Status RunColor(const ColorFunction& color, const std::vector<Eigen::Vector3f>& points,
                      int64_t max_points_per_query, std::vector<Color3u8>* colors) {
  colors->resize(points.size());
  std::vector<Eigen::Vector3f> batch;
  std::vector<Eigen::Vector3f> rgb;
  for (size_t begin = 0; begin < points.size(); begin += max_points_per_query) {
    const size_t end = std::min(points.size(), begin + static_cast<size_t>(max_points_per_query));
    batch.assign(points.begin() + begin, points.begin() + end);
    rgb.clear();
    RETURN_IF_ERROR(color(batch, &rgb));
    if (rgb.size() != end - begin) {
      return absl::InvalidArgumentError(absl::StrCat("marching cubes: the colour function returned ",
                                                     rgb.size(), " colours for ", end - begin, " points"));
    }
    for (size_t i = 0; i < rgb.size(); ++i) {
      Color3u8& out = (*colors)[begin + i];
      for (int c = 0; c < 3; ++c) {
        const float value = std::isfinite(rgb[i][c]) ? std::clamp(rgb[i][c], 0.0f, 1.0f) : 0.0f;
        out[c] = static_cast<uint8_t>(std::lround(255.0f * value));
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace

Eigen::Vector3f SdfGrid::Position(int x, int y, int z) const {
  return SamplePosition(origin, voxel_size, x, y, z);
}

absl::Status SdfGrid::Validate() const {
  if ((dims.array() < 0).any()) {
    return absl::InvalidArgumentError(
        absl::StrCat("SdfGrid.dims must be >= 0, got ", dims.x(), "x", dims.y(), "x", dims.z()));
  }
  if (static_cast<int64_t>(values.size()) != NumSamples()) {
    return absl::InvalidArgumentError(absl::StrCat("SdfGrid.values has ", values.size(), " entries, dims ",
                                                   dims.x(), "x", dims.y(), "x", dims.z(), " need ",
                                                   NumSamples()));
  }
  if (!origin.allFinite()) return absl::InvalidArgumentError("SdfGrid.origin must be finite");
  if (!std::isfinite(voxel_size) || voxel_size <= 0.0f) {
    return absl::InvalidArgumentError(
        absl::StrCat("SdfGrid.voxel_size must be finite and > 0, got ", voxel_size));
  }
  return absl::OkStatus();
}

absl::Status MarchingCubesOptions::Validate() const {
  if (!std::isfinite(iso_level)) {
    return absl::InvalidArgumentError(
        absl::StrCat("MarchingCubesOptions.iso_level must be finite, got ", iso_level));
  }
  return absl::OkStatus();
}

absl::Status ChunkedMeshingOptions::Validate() const {
  if (!std::isfinite(voxel_size) || voxel_size <= 0.0f) {
    return absl::InvalidArgumentError(
        absl::StrCat("ChunkedMeshingOptions.voxel_size must be finite and > 0, got ", voxel_size));
  }
  if (chunk_voxels < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("ChunkedMeshingOptions.chunk_voxels must be >= 1, got ", chunk_voxels));
  }
  if (!std::isfinite(iso_level)) {
    return absl::InvalidArgumentError(
        absl::StrCat("ChunkedMeshingOptions.iso_level must be finite, got ", iso_level));
  }
  if (max_points_per_query < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("ChunkedMeshingOptions.max_points_per_query must be >= 1, got ", max_points_per_query));
  }
  return absl::OkStatus();
}

absl::StatusOr<TriangleMesh> ExtractMesh(const SdfGrid& grid, const MarchingCubesOptions& options) {
  RETURN_IF_ERROR(grid.Validate());
  RETURN_IF_ERROR(options.Validate());
  const GridView view{grid.values.data(), grid.dims.x(), grid.dims.y(), grid.dims.z()};
  const CellScanner scanner(view, options.iso_level);
  const GridTriangles triangles = ExtractGridTriangles(scanner, /*with_cells=*/false);
  RETURN_IF_ERROR(CheckVertexCount(triangles.unique_keys.size()));

  TriangleMesh mesh;
  const std::vector<int64_t>& keys = triangles.unique_keys;
  mesh.vertices.resize(keys.size());
  ParallelFor(
      static_cast<int64_t>(keys.size()),
      [&](int64_t begin, int64_t end) {
        for (int64_t i = begin; i < end; ++i) {
          mesh.vertices[i] =
              scanner.VertexPosition(keys[i], Eigen::Vector3i::Zero(), grid.origin, grid.voxel_size);
        }
      },
      4096);

  size_t num_triangles = 0;
  for (const auto& layer : triangles.layer_keys) num_triangles += layer.size() / 3;
  mesh.faces.resize(num_triangles);
  size_t offset = 0;
  for (const auto& layer : triangles.layer_keys) {
    KeysToFaces(keys, layer, mesh.faces.data() + offset);
    offset += layer.size() / 3;
  }
  return mesh;
}

absl::StatusOr<SdfGrid> MakeGridForBounds(const Eigen::AlignedBox3f& bounds, float voxel_size) {
  if (!std::isfinite(voxel_size) || voxel_size <= 0.0f) {
    return absl::InvalidArgumentError(
        absl::StrCat("meshing: voxel_size must be finite and > 0, got ", voxel_size));
  }
  if (!bounds.min().allFinite() || !bounds.max().allFinite() || bounds.isEmpty()) {
    return absl::InvalidArgumentError("meshing: bounds must be finite and non-empty (min <= max)");
  }
  SdfGrid grid;
  grid.origin = bounds.min();
  grid.voxel_size = voxel_size;
  constexpr double kMaxSamplesPerAxis = 1 << 21;
  for (int axis = 0; axis < 3; ++axis) {
    // The small slack keeps an extent that is a whole number of voxels from gaining an extra sample.
    const double cells =
        std::ceil(static_cast<double>(bounds.max()[axis] - bounds.min()[axis]) / voxel_size - 1e-4);
    if (cells + 1 > kMaxSamplesPerAxis) {
      return absl::InvalidArgumentError(absl::StrCat("meshing: ", cells + 1, " samples along axis ", axis,
                                                     " exceed the limit of ", kMaxSamplesPerAxis));
    }
    grid.dims[axis] = static_cast<int>(std::max(0.0, cells)) + 1;
  }
  // Vertex keys (3 per sample plus one per cell) must fit int64.
  constexpr int64_t kMaxSamples = int64_t{1} << 40;
  if (grid.NumSamples() > kMaxSamples) {
    return absl::InvalidArgumentError(
        absl::StrCat("meshing: ", grid.NumSamples(), " grid samples exceed the limit of ", kMaxSamples));
  }
  return grid;
}

absl::StatusOr<SdfGrid> SampleSdfGrid(const Eigen::AlignedBox3f& bounds, float voxel_size,
                                      const SdfFunction& sdf, int64_t max_points_per_query) {
  if (max_points_per_query < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("meshing: max_points_per_query must be >= 1, got ", max_points_per_query));
  }
  ASSIGN_OR_RETURN(SdfGrid grid, MakeGridForBounds(bounds, voxel_size));
  std::vector<Eigen::Vector3f> points;
  points.reserve(grid.NumSamples());
  for (int z = 0; z < grid.dims.z(); ++z) {
    for (int y = 0; y < grid.dims.y(); ++y) {
      for (int x = 0; x < grid.dims.x(); ++x) points.push_back(grid.Position(x, y, z));
    }
  }
  RETURN_IF_ERROR(RunSdf(sdf, points, max_points_per_query, &grid.values));
  return grid;
}

absl::StatusOr<TriangleMesh> ExtractMeshChunked(const Eigen::AlignedBox3f& bounds, const SdfFunction& sdf,
                                                const ChunkedMeshingOptions& options,
                                                const ColorFunction& color) {
  RETURN_IF_ERROR(options.Validate());
  if (!sdf) return absl::InvalidArgumentError("meshing: the SDF function is empty");
  ASSIGN_OR_RETURN(const SdfGrid global, MakeGridForBounds(bounds, options.voxel_size));
  const Eigen::Vector3i cells = (global.dims.array() - 1).max(0);
  if ((cells.array() == 0).any()) return TriangleMesh();
  const int chunk = options.chunk_voxels;
  const Eigen::Vector3i num_chunks = (cells.array() + chunk - 1) / chunk;
  const int64_t gnx = global.dims.x();
  const int64_t gny = global.dims.y();
  const int64_t global_centre_base = 3 * global.NumSamples();

  // The upper faces of finished chunks, waiting for the neighbour that starts there: key 3 * chunk + axis.
  // Handing them on (instead of evaluating the shared layer twice) keeps neighbours in exact agreement even
  // if the field's values depended on the batch.
  std::map<int64_t, std::vector<float>> pending_faces;
  const auto chunk_id = [&](int i, int j, int k) {
    return i + static_cast<int64_t>(num_chunks.x()) * (j + static_cast<int64_t>(num_chunks.y()) * k);
  };

  std::vector<std::pair<int64_t, Eigen::Vector3f>> vertex_records;  // global vertex key, position
  std::vector<int64_t> triangle_keys;                               // global vertex keys, 3 per triangle
  std::vector<int64_t> triangle_cells;                              // global cell index per triangle
  std::vector<float> values;
  std::vector<uint8_t> known;
  std::vector<Eigen::Vector3f> points;
  std::vector<int64_t> point_index;
  std::vector<float> point_values;

  for (int k = 0; k < num_chunks.z(); ++k) {
    for (int j = 0; j < num_chunks.y(); ++j) {
      for (int i = 0; i < num_chunks.x(); ++i) {
        const Eigen::Vector3i start(i * chunk, j * chunk, k * chunk);
        const Eigen::Vector3i samples = (cells - start).cwiseMin(chunk).array() + 1;
        const int nx = samples.x(), ny = samples.y(), nz = samples.z();
        const auto local = [&](int x, int y, int z) {
          return x + static_cast<int64_t>(nx) * (y + static_cast<int64_t>(ny) * z);
        };
        values.assign(static_cast<size_t>(nx) * ny * nz, 0.0f);
        known.assign(values.size(), 0);

        // Lower faces from the neighbours below, each laid out with its lower free axis fastest.
        const std::array<int64_t, 3> below = {i > 0 ? chunk_id(i - 1, j, k) : -1,
                                              j > 0 ? chunk_id(i, j - 1, k) : -1,
                                              k > 0 ? chunk_id(i, j, k - 1) : -1};
        for (int axis = 0; axis < 3; ++axis) {
          if (below[axis] < 0) continue;
          auto it = pending_faces.find(3 * below[axis] + axis);
          HISLAM_CHECK(it != pending_faces.end());
          const std::vector<float>& face = it->second;
          size_t n = 0;
          for (int b = 0; b < samples[axis == 2 ? 1 : 2]; ++b) {
            for (int a = 0; a < samples[axis == 0 ? 1 : 0]; ++a) {
              const int64_t index = axis == 0 ? local(0, a, b) : axis == 1 ? local(a, 0, b) : local(a, b, 0);
              values[index] = face[n++];
              known[index] = 1;
            }
          }
          HISLAM_CHECK(n == face.size());
          pending_faces.erase(it);
        }

        points.clear();
        point_index.clear();
        for (int z = 0; z < nz; ++z) {
          for (int y = 0; y < ny; ++y) {
            for (int x = 0; x < nx; ++x) {
              const int64_t index = local(x, y, z);
              if (known[index]) continue;
              point_index.push_back(index);
              points.push_back(SamplePosition(global.origin, global.voxel_size, start.x() + x, start.y() + y,
                                              start.z() + z));
            }
          }
        }
        RETURN_IF_ERROR(RunSdf(sdf, points, options.max_points_per_query, &point_values));
        for (size_t p = 0; p < point_index.size(); ++p) values[point_index[p]] = point_values[p];

        // Upper faces for the neighbours above.
        const std::array<bool, 3> has_above = {i + 1 < num_chunks.x(), j + 1 < num_chunks.y(),
                                               k + 1 < num_chunks.z()};
        for (int axis = 0; axis < 3; ++axis) {
          if (!has_above[axis]) continue;
          std::vector<float>& face = pending_faces[3 * chunk_id(i, j, k) + axis];
          for (int b = 0; b < samples[axis == 2 ? 1 : 2]; ++b) {
            for (int a = 0; a < samples[axis == 0 ? 1 : 0]; ++a) {
              face.push_back(values[axis == 0   ? local(nx - 1, a, b)
                                    : axis == 1 ? local(a, ny - 1, b)
                                                : local(a, b, nz - 1)]);
            }
          }
        }

        const GridView view{values.data(), nx, ny, nz};
        const CellScanner scanner(view, options.iso_level);
        const GridTriangles chunk_triangles = ExtractGridTriangles(scanner, /*with_cells=*/true);
        // Local cell index -> global cell index.
        const auto global_cell = [&](int64_t cell) {
          const int64_t cx = start.x() + cell % (nx - 1);
          const int64_t cy = start.y() + (cell / (nx - 1)) % (ny - 1);
          const int64_t cz = start.z() + cell / (static_cast<int64_t>(nx - 1) * (ny - 1));
          return cx + cells.x() * (cy + static_cast<int64_t>(cells.y()) * cz);
        };
        // Local vertex key -> global vertex key.
        const auto global_key = [&](int64_t key) {
          if (key >= scanner.centre_base())
            return global_centre_base + global_cell(key - scanner.centre_base());
          const int64_t sample = key / 3;
          const int64_t gx = start.x() + sample % nx;
          const int64_t gy = start.y() + (sample / nx) % ny;
          const int64_t gz = start.z() + sample / (static_cast<int64_t>(nx) * ny);
          return 3 * (gx + gnx * (gy + gny * gz)) + key % 3;
        };
        for (const int64_t key : chunk_triangles.unique_keys) {
          vertex_records.emplace_back(global_key(key),
                                      scanner.VertexPosition(key, start, global.origin, global.voxel_size));
        }
        for (size_t layer = 0; layer < chunk_triangles.layer_keys.size(); ++layer) {
          for (const int64_t key : chunk_triangles.layer_keys[layer])
            triangle_keys.push_back(global_key(key));
          for (const int64_t cell : chunk_triangles.layer_cells[layer])
            triangle_cells.push_back(global_cell(cell));
        }
      }
    }
  }

  // Vertices in global key order (an edge shared by chunks has the same position in each: same values,
  // same formula), faces in global cell order: exactly ExtractMesh's output on the whole grid.
  std::sort(vertex_records.begin(), vertex_records.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  vertex_records.erase(std::unique(vertex_records.begin(), vertex_records.end(),
                                   [](const auto& a, const auto& b) { return a.first == b.first; }),
                       vertex_records.end());
  RETURN_IF_ERROR(CheckVertexCount(vertex_records.size()));
  std::vector<int64_t> vertex_keys(vertex_records.size());
  TriangleMesh mesh;
  mesh.vertices.resize(vertex_records.size());
  for (size_t v = 0; v < vertex_records.size(); ++v) {
    vertex_keys[v] = vertex_records[v].first;
    mesh.vertices[v] = vertex_records[v].second;
  }
  vertex_records = {};

  std::vector<int64_t> order(triangle_cells.size());
  std::iota(order.begin(), order.end(), int64_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](int64_t a, int64_t b) { return triangle_cells[a] < triangle_cells[b]; });
  std::vector<int64_t> ordered_keys(triangle_keys.size());
  for (size_t t = 0; t < order.size(); ++t) {
    for (int c = 0; c < 3; ++c) ordered_keys[3 * t + c] = triangle_keys[3 * order[t] + c];
  }
  triangle_keys = {};
  mesh.faces.resize(order.size());
  KeysToFaces(vertex_keys, ordered_keys, mesh.faces.data());

  if (color) RETURN_IF_ERROR(RunColor(color, mesh.vertices, options.max_points_per_query, &mesh.colors));
  return mesh;
}

void ComputeVertexNormals(TriangleMesh* mesh) {
  std::vector<Eigen::Vector3f> normals(mesh->vertices.size(), Eigen::Vector3f::Zero());
  for (const Eigen::Vector3i& face : mesh->faces) {
    const Eigen::Vector3f& a = mesh->vertices[face[0]];
    // |cross| is twice the area: the sum weights faces by area.
    const Eigen::Vector3f n = (mesh->vertices[face[1]] - a).cross(mesh->vertices[face[2]] - a);
    for (int k = 0; k < 3; ++k) normals[face[k]] += n;
  }
  for (Eigen::Vector3f& n : normals) {
    const float norm = n.norm();
    n = norm > 0.0f ? Eigen::Vector3f(n / norm) : Eigen::Vector3f::Zero();
  }
  mesh->normals = std::move(normals);
}

}  // namespace hislam
