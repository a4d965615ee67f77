// The per-(point, level) arithmetic of the hash-grid encoding's CUDA kernels (hash_grid_kernels.cu),
// callable from the kernels and from host code, so that the CPU tests check this exact arithmetic (forward,
// both first derivatives and the double backward of the point gradient) against the tensor code of
// hash_grid.cc, and the GPU test only has the launches left to check.
//
// Derivatives. Corner c = dx + 2 dy + 4 dz of a cell has weight w_c = f_z f_y f_x with f_a = 1 - t_a for
// d_a = 0 and t_a for d_a = 1, t_a = N_l u_a - lower_a (lower is piecewise constant). So
//   d w_c / d u_a = N_l s_a prod_{b != a} f_b,        s_a = -1 for d_a = 0, +1 for d_a = 1,
//   d^2 w_c / d u_a d u_b = N_l^2 s_a s_b f_(the third axis) for a != b, and 0 for a = b.
#pragma once

#include <cmath>
#include <cstdint>

#include "common/mapping/hash_grid_kernels_launch.h"

#ifdef __CUDACC__
#define HISLAM_GRID_HOST_DEVICE __host__ __device__
#else
#define HISLAM_GRID_HOST_DEVICE
#endif

namespace hislam {
namespace hash_grid_kernels {

inline constexpr int64_t kPrimeY = 2654435761LL;
inline constexpr int64_t kPrimeZ = 805459861LL;
inline constexpr int kMaxFeatures = 8;

HISLAM_GRID_HOST_DEVICE inline void AddTo(float* target, float value) {
#ifdef __CUDA_ARCH__
  atomicAdd(target, value);
#else
  *target += value;
#endif
}

// target[0] += a, target[1] += b (target 8-byte aligned): one vector atomic on sm_90 and later, where a
// scatter of two-feature rows would otherwise issue twice the atomics.
HISLAM_GRID_HOST_DEVICE inline void AddPairTo(float* target, float a, float b) {
#if defined(__CUDA_ARCH__) && __CUDA_ARCH__ >= 900
  atomicAdd(reinterpret_cast<float2*>(target), make_float2(a, b));
#else
  AddTo(target, a);
  AddTo(target + 1, b);
#endif
}

// The cell of point n on level l: its 8 corners' rows (within the level's table), weights, and the per-axis
// factors (1 - t, t).
struct Cell {
  int64_t row[8];
  float weight[8];
  float factor[3][2];
  float resolution;  // N_l as float
};

HISLAM_GRID_HOST_DEVICE inline void LocateCell(const Args& a, int64_t n, int l, Cell* cell) {
  const float resolution = static_cast<float>(a.levels.resolution[l]);
  cell->resolution = resolution;
  int64_t lower[3];
  for (int axis = 0; axis < 3; ++axis) {
    const float scaled = a.unit_points[3 * n + axis] * resolution;
    // As the tensor code: only u = 1 exactly takes the last cell (t = 1).
    const float low = scaled == resolution ? resolution - 1.0f : floorf(scaled);
    const float t = scaled - low;
    cell->factor[axis][0] = 1.0f - t;
    cell->factor[axis][1] = t;
    lower[axis] = static_cast<int64_t>(low);
  }
  const int64_t side = a.levels.side[l];
  for (int c = 0; c < 8; ++c) {
    const int dx = c & 1, dy = (c >> 1) & 1, dz = (c >> 2) & 1;
    const int64_t x = lower[0] + dx, y = lower[1] + dy, z = lower[2] + dz;
    const bool on_lattice =
        a.levels.dense[l] && x >= 0 && x < side && y >= 0 && y < side && z >= 0 && z < side;
    cell->row[c] =
        on_lattice ? x + side * (y + side * z)
                   : a.levels.hash_offset[l] + ((x ^ (y * kPrimeY) ^ (z * kPrimeZ)) & a.levels.hash_mask[l]);
    cell->weight[c] = cell->factor[2][dz] * cell->factor[1][dy] * cell->factor[0][dx];
  }
}

// d w_c / d u (3 values).
HISLAM_GRID_HOST_DEVICE inline void WeightGradient(const Cell& cell, int c, float out[3]) {
  const int d[3] = {c & 1, (c >> 1) & 1, (c >> 2) & 1};
  for (int axis = 0; axis < 3; ++axis) {
    const int b = (axis + 1) % 3, e = (axis + 2) % 3;
    const float sign = d[axis] == 1 ? 1.0f : -1.0f;
    out[axis] = cell.resolution * sign * cell.factor[b][d[b]] * cell.factor[e][d[e]];
  }
}

// Second derivatives d^2 w_c / d u_a d u_b (3 x 3, zero diagonal).
HISLAM_GRID_HOST_DEVICE inline void WeightHessian(const Cell& cell, int c, float out[3][3]) {
  const int d[3] = {c & 1, (c >> 1) & 1, (c >> 2) & 1};
  const float r2 = cell.resolution * cell.resolution;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      if (i == j) {
        out[i][j] = 0.0f;
        continue;
      }
      const int third = 3 - i - j;
      const float sign = (d[i] == 1 ? 1.0f : -1.0f) * (d[j] == 1 ? 1.0f : -1.0f);
      out[i][j] = r2 * sign * cell.factor[third][d[third]];
    }
  }
}

HISLAM_GRID_HOST_DEVICE inline const float* TableRow(const Args& a, int l, int64_t row) {
  return a.table + (static_cast<int64_t>(l) * a.rows + row) * a.features;
}

// The work item index = n * L + l: point n on level l, its cell, and its slot (n * L + l) * F of the
// [N, L * F] feature-shaped arrays.
struct WorkItem {
  int64_t n;
  int l;
  int64_t slot;
  Cell cell;
};

HISLAM_GRID_HOST_DEVICE inline void Locate(const Args& a, int64_t index, WorkItem* item) {
  item->n = index / a.levels.count;
  item->l = static_cast<int>(index % a.levels.count);
  item->slot = index * a.features;
  LocateCell(a, item->n, item->l, &item->cell);
}

HISLAM_GRID_HOST_DEVICE inline void EncodeOne(const Args& a, int64_t index) {
  WorkItem item;
  Locate(a, index, &item);
  const int l = item.l;
  const Cell& cell = item.cell;
  float sum[kMaxFeatures] = {};
  for (int c = 0; c < 8; ++c) {
    const float* entry = TableRow(a, l, cell.row[c]);
    for (int f = 0; f < a.features; ++f) sum[f] += cell.weight[c] * entry[f];
  }
  float* out = a.features_out + item.slot;
  for (int f = 0; f < a.features; ++f) out[f] = sum[f];
}

HISLAM_GRID_HOST_DEVICE inline float* GradientRow(const Args& a, int l, int64_t row) {
  return a.grad_table + (static_cast<int64_t>(l) * a.rows + row) * a.features;
}

HISLAM_GRID_HOST_DEVICE inline void TableGradientOne(const Args& a, int64_t index) {
  WorkItem item;
  Locate(a, index, &item);
  const Cell& cell = item.cell;
  const float* g = a.grad_features + item.slot;
  for (int c = 0; c < 8; ++c) {
    float* target = GradientRow(a, item.l, cell.row[c]);
    for (int f = 0; f < a.features; ++f) AddTo(target + f, cell.weight[c] * g[f]);
  }
}

// <g, T_c> per corner: the corner's share of the level's incoming gradient.
HISLAM_GRID_HOST_DEVICE inline float CornerProjection(const Args& a, int l, const Cell& cell, int c,
                                                      const float* g) {
  const float* entry = TableRow(a, l, cell.row[c]);
  float s = 0.0f;
  for (int f = 0; f < a.features; ++f) s += g[f] * entry[f];
  return s;
}

HISLAM_GRID_HOST_DEVICE inline void PointGradientOne(const Args& a, int64_t index) {
  WorkItem item;
  Locate(a, index, &item);
  const Cell& cell = item.cell;
  const float* g = a.grad_features + item.slot;
  float grad[3] = {0.0f, 0.0f, 0.0f};
  for (int c = 0; c < 8; ++c) {
    const float s = CornerProjection(a, item.l, cell, c, g);
    float dw[3];
    WeightGradient(cell, c, dw);
    for (int axis = 0; axis < 3; ++axis) grad[axis] += s * dw[axis];
  }
  for (int axis = 0; axis < 3; ++axis) AddTo(a.grad_points + 3 * item.n + axis, grad[axis]);
}

HISLAM_GRID_HOST_DEVICE inline void PointGradientBackwardOne(const Args& a, int64_t index) {
  WorkItem item;
  Locate(a, index, &item);
  const int l = item.l;
  const Cell& cell = item.cell;
  const float* g = a.grad_features + item.slot;
  const float* v = a.grad_of_grad_points + 3 * item.n;
  float out_features[kMaxFeatures] = {};
  float grad_points[3] = {0.0f, 0.0f, 0.0f};
  for (int c = 0; c < 8; ++c) {
    float dw[3];
    WeightGradient(cell, c, dw);
    const float directional = v[0] * dw[0] + v[1] * dw[1] + v[2] * dw[2];  // d w_c / d u . v
    const float* entry = TableRow(a, l, cell.row[c]);
    if (a.out_grad_features != nullptr) {
      for (int f = 0; f < a.features; ++f) out_features[f] += directional * entry[f];
    }
    if (a.grad_table != nullptr) {
      float* target = GradientRow(a, l, cell.row[c]);
      for (int f = 0; f < a.features; ++f) AddTo(target + f, directional * g[f]);
    }
    if (a.grad_points != nullptr) {
      const float s = CornerProjection(a, l, cell, c, g);
      float hessian[3][3];
      WeightHessian(cell, c, hessian);
      for (int j = 0; j < 3; ++j) {
        grad_points[j] += s * (v[0] * hessian[0][j] + v[1] * hessian[1][j] + v[2] * hessian[2][j]);
      }
    }
  }
  if (a.out_grad_features != nullptr) {
    float* out = a.out_grad_features + item.slot;
    for (int f = 0; f < a.features; ++f) out[f] = out_features[f];
  }
  if (a.grad_points != nullptr) {
    for (int j = 0; j < 3; ++j) AddTo(a.grad_points + 3 * item.n + j, grad_points[j]);
  }
}

HISLAM_GRID_HOST_DEVICE inline void CombinedTableGradientOne(const Args& a, int64_t index) {
  WorkItem item;
  Locate(a, index, &item);
  const Cell& cell = item.cell;
  const float* g = a.grad_features + item.slot;
  const float* tangent = a.tangent_weights != nullptr ? a.tangent_weights + item.slot : nullptr;
  const float* v = tangent != nullptr ? a.grad_of_grad_points + 3 * item.n : nullptr;
  for (int c = 0; c < 8; ++c) {
    float directional = 0.0f;
    if (tangent != nullptr) {
      float dw[3];
      WeightGradient(cell, c, dw);
      directional = v[0] * dw[0] + v[1] * dw[1] + v[2] * dw[2];
    }
    float* target = GradientRow(a, item.l, cell.row[c]);
    if (a.features == 2) {  // the paper's two features per level
      AddPairTo(target, cell.weight[c] * g[0] + (tangent != nullptr ? directional * tangent[0] : 0.0f),
                cell.weight[c] * g[1] + (tangent != nullptr ? directional * tangent[1] : 0.0f));
      continue;
    }
    for (int f = 0; f < a.features; ++f) {
      const float value = cell.weight[c] * g[f] + (tangent != nullptr ? directional * tangent[f] : 0.0f);
      AddTo(target + f, value);
    }
  }
}

// One work item of a pass (the kernel's thread body, the host loop's step).
template <Pass kPass>
HISLAM_GRID_HOST_DEVICE inline void RunOne(const Args& a, int64_t index) {
  if constexpr (kPass == Pass::kEncode) {
    EncodeOne(a, index);
  } else if constexpr (kPass == Pass::kTableGradient) {
    TableGradientOne(a, index);
  } else if constexpr (kPass == Pass::kPointGradient) {
    PointGradientOne(a, index);
  } else if constexpr (kPass == Pass::kPointGradientBackward) {
    PointGradientBackwardOne(a, index);
  } else {
    CombinedTableGradientOne(a, index);
  }
}

}  // namespace hash_grid_kernels
}  // namespace hislam
