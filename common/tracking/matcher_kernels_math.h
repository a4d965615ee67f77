// The per-(edge, point) arithmetic of the correlation matcher's CUDA kernels (matcher_kernels.cu), callable
// from the kernels and from host code: the host loop (matcher_kernels.cc) lets the CPU tests check exactly
// this arithmetic against the tensor code (CorrelationMatcherTest.FusedArithmeticMatchesTheTensorCodeOnCpu),
// and the GPU test only has the launches left to check.
#pragma once

#include <cmath>
#include <cstdint>

#include "common/tracking/matcher_kernels_launch.h"

#ifdef __CUDACC__
#define HISLAM_MATCHER_HOST_DEVICE __host__ __device__
#else
#define HISLAM_MATCHER_HOST_DEVICE
#endif

namespace hislam {
namespace matcher_kernels {

// Bilinear sample of one channel with grid_sample's align_corners convention (integer coordinates at pixel
// centres) and border padding (coordinates clamped into the image).
HISLAM_MATCHER_HOST_DEVICE inline float SampleBorder(const float* image, int height, int width, float x,
                                                     float y) {
  x = fminf(fmaxf(x, 0.0f), static_cast<float>(width - 1));
  y = fminf(fmaxf(y, 0.0f), static_cast<float>(height - 1));
  const float x0f = floorf(x), y0f = floorf(y);
  const int x0 = static_cast<int>(x0f), y0 = static_cast<int>(y0f);
  const int x1 = x0 + 1 < width ? x0 + 1 : width - 1, y1 = y0 + 1 < height ? y0 + 1 : height - 1;
  const float wx = x - x0f, wy = y - y0f;
  const float top = image[y0 * width + x0] * (1.0f - wx) + image[y0 * width + x1] * wx;
  const float bottom = image[y1 * width + x0] * (1.0f - wx) + image[y1 * width + x1] * wx;
  return top * (1.0f - wy) + bottom * wy;
}

HISLAM_MATCHER_HOST_DEVICE inline float Parabola(float low, float centre, float high, int position,
                                                 int side) {
  const float denominator = low - 2.0f * centre + high;
  const bool ok = denominator < -1e-9f && position > 0 && position < side - 1;
  const float offset = ok ? 0.5f * (low - high) / denominator : 0.0f;
  return fminf(fmaxf(offset, -0.5f), 0.5f);
}

// One (edge, point) of a search level: i = edge * N + point.
HISLAM_MATCHER_HOST_DEVICE inline void SearchLevelOne(const SearchLevelArgs& a, int64_t i) {
  constexpr int kMaxSide = 2 * kMaxSearchRadius + 1, kMaxWide = kMaxSide + 1;
  const int r = a.radius, side = 2 * r + 1, wide = side + 1, m = side * side;
  const int hl = a.level_height, wl = a.level_width;
  const float s = static_cast<float>(1 << a.level);
  const float cx = a.centre[2 * i], cy = a.centre[2 * i + 1];
  const float sx = a.start[2 * i], sy = a.start[2 * i + 1];
  // ToLevel: level coordinates of the centre.
  const float lx = (cx - 0.5f * (s - 1.0f)) / s, ly = (cy - 0.5f * (s - 1.0f)) / s;
  const float bxf = floorf(lx), byf = floorf(ly);
  const float fx = lx - bxf, fy = ly - byf;
  const int bx = static_cast<int>(bxf), by = static_cast<int>(byf);
  const float* row = a.volume + i * static_cast<int64_t>(hl) * wl;
  float c[kMaxWide][kMaxWide];
  for (int yy = 0; yy < wide; ++yy) {
    const int y = by - r + yy;
    for (int xx = 0; xx < wide; ++xx) {
      const int x = bx - r + xx;
      const bool inside = y >= 0 && y < hl && x >= 0 && x < wl;
      c[yy][xx] = inside ? row[y * wl + x] : 0.0f;
    }
  }
  float corr[kMaxSide * kMaxSide];
  int best = 0;
  for (int dy = 0; dy < side; ++dy) {
    for (int dx = 0; dx < side; ++dx) {
      const float left = c[dy][dx] * (1.0f - fy) + c[dy + 1][dx] * fy;
      const float right = c[dy][dx + 1] * (1.0f - fy) + c[dy + 1][dx + 1] * fy;
      const float ex = cx + s * static_cast<float>(dx - r) - sx;
      const float ey = cy + s * static_cast<float>(dy - r) - sy;
      const int k = dy * side + dx;
      corr[k] = (left * (1.0f - fx) + right * fx) - a.prior_coefficient * (ex * ex + ey * ey);
      if (corr[k] > corr[best]) best = k;  // first maximum, as torch's argmax
    }
  }
  const int ax = best % side, ay = best / side;
  const float c0 = corr[best];
  auto neighbour = [&](int shift) {
    const int k = best + shift;
    return corr[k < 0 ? 0 : (k > m - 1 ? m - 1 : k)];
  };
  const float sub_x = Parabola(neighbour(-1), c0, neighbour(1), ax, side);
  const float sub_y = Parabola(neighbour(-side), c0, neighbour(side), ay, side);
  const float step_x = static_cast<float>(ax - r) + sub_x, step_y = static_cast<float>(ay - r) + sub_y;
  a.next_centre[2 * i] = cx + s * step_x;
  a.next_centre[2 * i + 1] = cy + s * step_y;
  if (a.distinct != nullptr) {
    // Second-best peak: outside the 3x3 neighbourhood of the best.
    float second = -2.0f;
    for (int k = 0; k < m; ++k) {
      const int off_x = k % side - ax, off_y = k / side - ay;
      const bool near = off_x >= -1 && off_x <= 1 && off_y >= -1 && off_y <= 1;
      if (!near) second = fmaxf(second, corr[k]);
    }
    a.distinct[i] = c0 - second;
  }
}

// One (edge, point) of the refinement, patches of at most kMaxSamples samples: i = edge * N + point.
template <int kMaxSamples>
HISLAM_MATCHER_HOST_DEVICE inline void RefineOne(const RefineArgs& a, int64_t i) {
  const int64_t e = i / a.points;
  const int ps = a.patch_size, samples = ps * ps;
  const float patch_centre = 0.5f * static_cast<float>(ps - 1);
  float t0[kMaxSamples], gx[kMaxSamples], gy[kMaxSamples], i0[kMaxSamples];
  float px = a.initial[2 * i], py = a.initial[2 * i + 1];
  const float tx_full = a.templ_points[2 * i], ty_full = a.templ_points[2 * i + 1];
  for (int stage = a.stages - 1; stage >= 0; --stage) {
    const int h = a.stage_height[stage], w = a.stage_width[stage];
    const int64_t plane = static_cast<int64_t>(h) * w;
    const float* templ = a.templ[stage] + e * 3 * plane;
    const float* target = a.target[stage] + e * 3 * plane;
    const float s = static_cast<float>(1 << stage), half = 0.5f * (s - 1.0f);
    const float tx = (tx_full - half) / s, ty = (ty_full - half) / s;
    float mean = 0.0f;
    for (int p = 0; p < samples; ++p) {
      const float x = tx + (static_cast<float>(p % ps) - patch_centre);
      const float y = ty + (static_cast<float>(p / ps) - patch_centre);
      t0[p] = SampleBorder(templ, h, w, x, y);
      gx[p] = SampleBorder(templ + plane, h, w, x, y);
      gy[p] = SampleBorder(templ + 2 * plane, h, w, x, y);
      mean += t0[p];
    }
    mean /= static_cast<float>(samples);
    float sa = 0.0f, sb = 0.0f, sc = 0.0f, t_energy = 0.0f;
    for (int p = 0; p < samples; ++p) {
      t0[p] -= mean;
      sa += gx[p] * gx[p];
      sb += gx[p] * gy[p];
      sc += gy[p] * gy[p];
      t_energy += t0[p] * t0[p];
    }
    const float lambda = 1e-3f * (sa + sc) + 1e-6f;
    const float det = (sa + lambda) * (sc + lambda) - sb * sb;
    float qx = (px - half) / s, qy = (py - half) / s;
    float i_energy = 0.0f;
    for (int it = 0; it <= a.iterations; ++it) {
      float image_mean = 0.0f;
      for (int p = 0; p < samples; ++p) {
        i0[p] = SampleBorder(target, h, w, qx + (static_cast<float>(p % ps) - patch_centre),
                             qy + (static_cast<float>(p / ps) - patch_centre));
        image_mean += i0[p];
      }
      image_mean /= static_cast<float>(samples);
      i_energy = 0.0f;
      for (int p = 0; p < samples; ++p) {
        i0[p] -= image_mean;
        i_energy += i0[p] * i0[p];
      }
      if (it == a.iterations) break;
      // Gain compensation so exposure changes do not bias the step.
      const float gain = fminf(fmaxf(sqrtf(t_energy / (i_energy + 1e-6f)), 0.5f), 2.0f);
      float jx = 0.0f, jy = 0.0f;
      for (int p = 0; p < samples; ++p) {
        const float residual = gain * i0[p] - t0[p];
        jx += gx[p] * residual;
        jy += gy[p] * residual;
      }
      float step_x = ((sc + lambda) * jx - sb * jy) / det;
      float step_y = ((sa + lambda) * jy - sb * jx) / det;
      const float norm = sqrtf(step_x * step_x + step_y * step_y);
      const float limit = fminf(a.max_step / (norm + 1e-12f), 1.0f);
      qx -= step_x * limit;
      qy -= step_y * limit;
    }
    px = qx * s + half;
    py = qy * s + half;
    if (stage == 0) {
      float cross = 0.0f;
      for (int p = 0; p < samples; ++p) cross += t0[p] * i0[p];
      a.ncc[i] = cross / sqrtf(t_energy * i_energy + 1e-6f);
      a.texture[2 * i] = sqrtf(sa / static_cast<float>(samples));
      a.texture[2 * i + 1] = sqrtf(sc / static_cast<float>(samples));
    }
  }
  a.position[2 * i] = px;
  a.position[2 * i + 1] = py;
}

}  // namespace matcher_kernels
}  // namespace hislam
