#include "common/synth/texture.h"

#include <algorithm>
#include <cmath>

#include "common/core/parallel.h"
#include "common/synth/random.h"

namespace hislam {
namespace {

constexpr float kTwoPiF = 6.2831853f;
constexpr float kFractalPersistence = 0.7f;  // octave gain: keeps the centimetre octaves clearly visible

inline float Quintic(float t) { return t * t * t * (t * (t * 6.0f - 15.0f) + 10.0f); }
inline float Lerp(float a, float b, float t) { return a + (b - a) * t; }
inline float SmoothStep(float e0, float e1, float x) {
  const float t = std::clamp((x - e0) / (e1 - e0), 0.0f, 1.0f);
  return t * t * (3.0f - 2.0f * t);
}
inline float LatticeValue(int32_t x, int32_t y, int32_t z, uint32_t seed) {
  return HashToUnit(HashLattice(x, y, z, seed)) * 2.0f - 1.0f;
}

// Trilinearly interpolated lattice noise with a C2 (quintic) fade, in [-1, 1].
float ValueNoise(float x, float y, float z, uint32_t seed) {
  const float fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
  const int32_t ix = static_cast<int32_t>(fx), iy = static_cast<int32_t>(fy), iz = static_cast<int32_t>(fz);
  const float tx = Quintic(x - fx), ty = Quintic(y - fy), tz = Quintic(z - fz);
  const float c000 = LatticeValue(ix, iy, iz, seed), c100 = LatticeValue(ix + 1, iy, iz, seed);
  const float c010 = LatticeValue(ix, iy + 1, iz, seed), c110 = LatticeValue(ix + 1, iy + 1, iz, seed);
  const float c001 = LatticeValue(ix, iy, iz + 1, seed), c101 = LatticeValue(ix + 1, iy, iz + 1, seed);
  const float c011 = LatticeValue(ix, iy + 1, iz + 1, seed),
              c111 = LatticeValue(ix + 1, iy + 1, iz + 1, seed);
  const float x00 = Lerp(c000, c100, tx), x10 = Lerp(c010, c110, tx);
  const float x01 = Lerp(c001, c101, tx), x11 = Lerp(c011, c111, tx);
  return Lerp(Lerp(x00, x10, ty), Lerp(x01, x11, ty), tz);
}

// A fixed rotation applied between octaves so the lattice axes of successive octaves (and of the room's
// axis-aligned planes) never line up, which hides the grid look of value noise.
const Eigen::Matrix3f& OctaveRotation() {
  static const Eigen::Matrix3f rotation =
      Eigen::AngleAxisf(0.93f, Eigen::Vector3f(0.36f, 0.48f, 0.80f).normalized()).toRotationMatrix();
  return rotation;
}

Eigen::Vector3f Palette(const TextureStyle& style, float t) {
  t = std::clamp(t, 0.0f, 1.0f);
  if (t < 0.5f) return style.colors[0] + (style.colors[1] - style.colors[0]) * (2.0f * t);
  return style.colors[1] + (style.colors[2] - style.colors[1]) * (2.0f * t - 1.0f);
}

Eigen::Vector3f Mix(const Eigen::Vector3f& a, const Eigen::Vector3f& b, float t) { return a + (b - a) * t; }

// Scales a colour to a target luminance (Rec. 709 weights), keeping it inside (0, 1).
Eigen::Vector3f WithLuminance(Eigen::Vector3f color, float luminance) {
  const float current = 0.2126f * color.x() + 0.7152f * color.y() + 0.0722f * color.z();
  color *= luminance / std::max(current, 1e-3f);
  return color.cwiseMax(0.02f).cwiseMin(0.98f);
}

Eigen::Vector3f RandomColor(Random* random, float luminance) {
  Eigen::Vector3f c(static_cast<float>(random->Uniform(0.1, 0.9)),
                    static_cast<float>(random->Uniform(0.1, 0.9)),
                    static_cast<float>(random->Uniform(0.1, 0.9)));
  return WithLuminance(c, luminance);
}

// Soft-edged discs from randomly placed balls: each lattice cell of size `cell` may hold one ball (centre
// anywhere in the cell, radius <= cell / 2), so a point only needs the 2 x 2 x 2 cells around its nearest
// lattice corner. The surface cuts the balls into discs of varied radii at random (Poisson-like) positions.
Eigen::Vector3f BlobLayer(const Eigen::Vector3f& p, float cell, uint32_t seed, const TextureStyle& style,
                          Eigen::Vector3f color) {
  const Eigen::Vector3f q = p / cell;
  const Eigen::Vector3f base = q.array().floor();
  int32_t first[3];
  for (int k = 0; k < 3; ++k) first[k] = static_cast<int32_t>(base[k]) - (q[k] - base[k] < 0.5f ? 1 : 0);
  for (int32_t dz = 0; dz < 2; ++dz) {
    for (int32_t dy = 0; dy < 2; ++dy) {
      for (int32_t dx = 0; dx < 2; ++dx) {
        const int32_t cx = first[0] + dx, cy = first[1] + dy, cz = first[2] + dz;
        const uint32_t h = HashLattice(cx, cy, cz, seed);
        if (HashToUnit(h) > 0.7f) continue;  // empty cell
        const Eigen::Vector3f center(
            static_cast<float>(cx) + HashToUnit(HashLattice(cx, cy, cz, seed ^ 0x51ED270Bu)),
            static_cast<float>(cy) + HashToUnit(HashLattice(cx, cy, cz, seed ^ 0x2545F491u)),
            static_cast<float>(cz) + HashToUnit(HashLattice(cx, cy, cz, seed ^ 0x9E3779B9u)));
        const float radius =
            0.2f + 0.3f * HashToUnit(h * 0x27D4EB2Du);  // <= 0.5: the 2 x 2 x 2 search suffices
        const float d = (q - center).norm();
        if (d >= radius) continue;
        const float inside = SmoothStep(radius, 0.85f * radius, d);
        const float which = HashToUnit(h * 0x165667B1u);
        const Eigen::Vector3f blob =
            which < 0.5f ? style.colors[1] : Mix(style.colors[2], style.colors[0], 2.0f * (which - 0.5f));
        color = Mix(color, blob, inside);
      }
    }
  }
  return color;
}

}  // namespace

const char* TexturePatternName(TexturePattern pattern) {
  switch (pattern) {
    case TexturePattern::kFlat:
      return "flat";
    case TexturePattern::kNoise:
      return "noise";
    case TexturePattern::kStripes:
      return "stripes";
    case TexturePattern::kChecker:
      return "checker";
    case TexturePattern::kBlobs:
      return "blobs";
  }
  return "unknown";
}

float FractalNoise(const Eigen::Vector3f& point, float wavelength_m, int octaves, float persistence,
                   uint32_t seed) {
  Eigen::Vector3f p = point / wavelength_m;
  float sum = 0.0f, amplitude = 1.0f, total = 0.0f;
  for (int o = 0; o < octaves; ++o) {
    sum += amplitude * ValueNoise(p.x(), p.y(), p.z(), seed + 0x9E37u * static_cast<uint32_t>(o));
    total += amplitude;
    amplitude *= persistence;
    p = 2.0f * (OctaveRotation() * p) + Eigen::Vector3f(17.31f, 5.17f, 11.73f);
  }
  return total > 0.0f ? sum / total : 0.0f;
}

Eigen::Vector3f EvaluateTexture(const TextureStyle& style, const Eigen::Vector3f& p) {
  Eigen::Vector3f color = Eigen::Vector3f::Zero();
  switch (style.pattern) {
    case TexturePattern::kFlat: {
      // Absolute amplitude: |deviation| <= noise_amplitude because the normalised fractal noise is in [-1,
      // 1].
      const float n = FractalNoise(p, 0.25f, 4, 0.6f, style.seed);
      return (style.colors[0].array() + style.noise_amplitude * n).cwiseMax(0.0f).cwiseMin(1.0f);
    }
    case TexturePattern::kNoise: {
      // The normalised fractal sum has a standard deviation of about 0.19; stretch it over the palette.
      const float n =
          FractalNoise(p, style.noise_wavelength_m, style.octaves, kFractalPersistence, style.seed);
      const float tint = FractalNoise(p, 2.0f * style.noise_wavelength_m, 3, 0.5f, style.seed ^ 0xABCDu);
      color = Palette(style, 0.5f + 2.5f * n);
      color = Mix(color, style.colors[2], std::clamp(tint, 0.0f, 0.5f));
      break;
    }
    case TexturePattern::kStripes: {
      // Planks: soft bands across stripe_direction, each band cut into segments of random length along a
      // second direction, with random brightness per segment and dark joints, so the pattern is not 1-D
      // (which would leave flow along the stripes unconstrained).
      const float warp = FractalNoise(p, 4.0f * style.feature_size_m, 2, 0.5f, style.seed ^ 0x1234u);
      const float s = p.dot(style.stripe_direction) / style.feature_size_m + 0.5f * warp;
      const float band = SmoothStep(0.3f, 0.7f, 0.5f + 0.5f * std::sin(kTwoPiF * s));
      const int32_t stripe = static_cast<int32_t>(std::floor(s));
      const Eigen::Vector3f along =
          style.stripe_direction.cross(Eigen::Vector3f(0.31f, 0.52f, 0.79f)).normalized();
      const uint32_t hs = HashLattice(stripe, 0, 0, style.seed);
      const float length = style.feature_size_m * (3.0f + 5.0f * HashToUnit(hs * 0x27D4EB2Du));
      const float t = p.dot(along) / length + HashToUnit(hs);
      const int32_t segment = static_cast<int32_t>(std::floor(t));
      const float joint =
          SmoothStep(0.0f, 0.04f, t - std::floor(t)) * SmoothStep(1.0f, 0.96f, t - std::floor(t));
      const uint32_t hp = HashLattice(stripe, segment, 1, style.seed);
      color = Mix(style.colors[0], style.colors[1], band);
      color = Mix(color, style.colors[2], 0.3f * HashToUnit(hp * 0x165667B1u));
      color *= (0.75f + 0.5f * HashToUnit(hp)) * (0.55f + 0.45f * joint);
      break;
    }
    case TexturePattern::kChecker: {
      const Eigen::Vector3f q = p / style.feature_size_m;
      const int32_t cx = static_cast<int32_t>(std::floor(q.x()));
      const int32_t cy = static_cast<int32_t>(std::floor(q.y()));
      const int32_t cz = static_cast<int32_t>(std::floor(q.z()));
      const uint32_t h = HashLattice(cx, cy, cz, style.seed);
      // Per-cell variations keep the periodic checker from being ambiguous for matching.
      color = ((cx + cy + cz) & 1) ? style.colors[0] : style.colors[1];
      color = Mix(color, style.colors[2], 0.4f * HashToUnit(h)) * (0.8f + 0.4f * HashToUnit(h * 0x27D4EB2Du));
      break;
    }
    case TexturePattern::kBlobs: {
      const float base = FractalNoise(p, 2.0f * style.feature_size_m, 3, 0.5f, style.seed ^ 0x7777u);
      color = Mix(style.colors[0], style.colors[2], std::clamp(0.5f + 1.5f * base, 0.0f, 1.0f) * 0.5f);
      color = BlobLayer(p, style.feature_size_m, style.seed ^ 0x1111u, style, color);
      color = BlobLayer(p, 0.45f * style.feature_size_m, style.seed ^ 0x2222u, style, color);
      break;
    }
  }
  if (style.pattern != TexturePattern::kNoise) {
    const float n =
        FractalNoise(p, style.noise_wavelength_m, style.octaves, kFractalPersistence, style.seed ^ 0x55u);
    color *= 1.0f + 2.0f * style.noise_amplitude * n;
  }
  return color.cwiseMax(0.02f).cwiseMin(0.98f);
}

TextureStyle RandomTextureStyle(Random* random, bool textureless, float flat_noise_amplitude) {
  TextureStyle style;
  style.seed = static_cast<uint32_t>(random->UniformInt(0, 0x7FFFFFFF));
  if (textureless) {
    style.pattern = TexturePattern::kFlat;
    style.colors[0] = RandomColor(random, static_cast<float>(random->Uniform(0.55, 0.8)));
    style.colors[1] = style.colors[2] = style.colors[0];
    style.noise_amplitude = flat_noise_amplitude;
    return style;
  }
  const int pattern = random->UniformInt(0, 3);
  style.pattern = pattern == 0   ? TexturePattern::kNoise
                  : pattern == 1 ? TexturePattern::kStripes
                  : pattern == 2 ? TexturePattern::kChecker
                                 : TexturePattern::kBlobs;
  // Dark, bright and free colours: the luminance gap gives the pattern its contrast.
  style.colors[0] = RandomColor(random, static_cast<float>(random->Uniform(0.12, 0.3)));
  style.colors[1] = RandomColor(random, static_cast<float>(random->Uniform(0.55, 0.8)));
  style.colors[2] = RandomColor(random, static_cast<float>(random->Uniform(0.3, 0.9)));
  switch (style.pattern) {
    case TexturePattern::kStripes:
      style.feature_size_m = static_cast<float>(random->Uniform(0.06, 0.25));
      break;
    case TexturePattern::kChecker:
      style.feature_size_m = static_cast<float>(random->Uniform(0.05, 0.2));
      break;
    case TexturePattern::kBlobs:
      style.feature_size_m = static_cast<float>(random->Uniform(0.1, 0.3));
      break;
    default:
      style.feature_size_m = 0.1f;
  }
  // Octaves from 15-40 cm down to 5-12 mm: the 2-20 cm band that dense flow at 1/8 resolution relies on.
  style.noise_wavelength_m = static_cast<float>(random->Uniform(0.15, 0.4));
  style.octaves = 6;
  style.noise_amplitude = static_cast<float>(random->Uniform(0.3, 0.45));
  // Every component at least 0.35 before normalising: stripes stay visible on all axis-aligned planes.
  Eigen::Vector3f direction;
  for (int k = 0; k < 3; ++k) {
    const float magnitude = static_cast<float>(random->Uniform(0.35, 1.0));
    direction[k] = random->Bernoulli(0.5) ? magnitude : -magnitude;
  }
  style.stripe_direction = direction.normalized();
  return style;
}

TextureMap TextureMap::Bake(int width, int height, double texel_u_m, double texel_v_m, bool wrap_u,
                            const std::function<Eigen::Vector3f(double, double)>& albedo_at) {
  TextureMap map;
  map.texel_u_ = texel_u_m;
  map.texel_v_ = texel_v_m;
  map.wrap_u_ = wrap_u;
  map.log2_texel_ = static_cast<float>(std::log2(0.5 * (texel_u_m + texel_v_m)));
  Level base;
  base.width = std::max(1, width);
  base.height = std::max(1, height);
  base.inv_texel_u = static_cast<float>(1.0 / texel_u_m);
  base.inv_texel_v = static_cast<float>(1.0 / texel_v_m);
  base.rgba.resize(static_cast<size_t>(base.width) * base.height);
  ParallelFor(
      base.height,
      [&](int64_t begin, int64_t end) {
        for (int64_t j = begin; j < end; ++j) {
          const double v = (static_cast<double>(j) + 0.5) * texel_v_m;
          uint32_t* row = base.rgba.data() + j * base.width;
          for (int i = 0; i < base.width; ++i) {
            const Eigen::Vector3f c = albedo_at((i + 0.5) * texel_u_m, v);
            const auto q = [](float x) {
              return static_cast<uint32_t>(std::lround(std::clamp(x, 0.0f, 1.0f) * 255.0f));
            };
            row[i] = q(c.x()) | (q(c.y()) << 8) | (q(c.z()) << 16);
          }
        }
      },
      4);
  map.levels_.push_back(std::move(base));

  while (static_cast<int>(map.levels_.size()) < kMaxLevels) {
    const Level& fine = map.levels_.back();
    if (fine.width < 2 || fine.height < 2 || (wrap_u && fine.width % 2 != 0)) break;
    Level coarse;
    coarse.width = (fine.width + 1) / 2;
    coarse.height = (fine.height + 1) / 2;
    coarse.inv_texel_u = 0.5f * fine.inv_texel_u;
    coarse.inv_texel_v = 0.5f * fine.inv_texel_v;
    coarse.rgba.resize(static_cast<size_t>(coarse.width) * coarse.height);
    for (int j = 0; j < coarse.height; ++j) {
      const int j0 = 2 * j, j1 = std::min(2 * j + 1, fine.height - 1);
      for (int i = 0; i < coarse.width; ++i) {
        const int i0 = 2 * i, i1 = std::min(2 * i + 1, fine.width - 1);
        const uint32_t t[4] = {fine.rgba[j0 * fine.width + i0], fine.rgba[j0 * fine.width + i1],
                               fine.rgba[j1 * fine.width + i0], fine.rgba[j1 * fine.width + i1]};
        uint32_t out = 0;
        for (int c = 0; c < 3; ++c) {
          uint32_t sum = 2;
          for (uint32_t texel : t) sum += (texel >> (8 * c)) & 0xFFu;
          out |= (sum / 4) << (8 * c);
        }
        coarse.rgba[j * coarse.width + i] = out;
      }
    }
    map.levels_.push_back(std::move(coarse));
  }
  return map;
}

Eigen::Vector3f TextureMap::Texel(int level, int i, int j) const {
  const Level& l = levels_[level];
  const uint32_t t = l.rgba[static_cast<size_t>(j) * l.width + i];
  return Eigen::Vector3f(static_cast<float>(t & 0xFFu), static_cast<float>((t >> 8) & 0xFFu),
                         static_cast<float>((t >> 16) & 0xFFu)) *
         (1.0f / 255.0f);
}

Eigen::Vector3f TextureMap::SampleLevel(int level, float u_m, float v_m) const {
  const Level& l = levels_[level];
  // Texel centres sit at (i + 0.5) texel sizes.
  float x = u_m * l.inv_texel_u - 0.5f;
  float y = v_m * l.inv_texel_v - 0.5f;
  int i0, i1;
  float fx;
  if (wrap_u_) {
    const float fl = std::floor(x);
    fx = x - fl;
    i0 = static_cast<int>(fl) % l.width;
    if (i0 < 0) i0 += l.width;
    i1 = i0 + 1 == l.width ? 0 : i0 + 1;
  } else {
    x = std::clamp(x, 0.0f, static_cast<float>(l.width - 1));
    i0 = static_cast<int>(x);
    fx = x - static_cast<float>(i0);
    i1 = std::min(i0 + 1, l.width - 1);
  }
  y = std::clamp(y, 0.0f, static_cast<float>(l.height - 1));
  const int j0 = static_cast<int>(y);
  const float fy = y - static_cast<float>(j0);
  const int j1 = std::min(j0 + 1, l.height - 1);
  const uint32_t* r0 = l.rgba.data() + static_cast<size_t>(j0) * l.width;
  const uint32_t* r1 = l.rgba.data() + static_cast<size_t>(j1) * l.width;
  const uint32_t t00 = r0[i0], t10 = r0[i1], t01 = r1[i0], t11 = r1[i1];
  const float w00 = (1.0f - fx) * (1.0f - fy), w10 = fx * (1.0f - fy), w01 = (1.0f - fx) * fy, w11 = fx * fy;
  Eigen::Vector3f out;
  for (int c = 0; c < 3; ++c) {
    const int s = 8 * c;
    out[c] = w00 * static_cast<float>((t00 >> s) & 0xFFu) + w10 * static_cast<float>((t10 >> s) & 0xFFu) +
             w01 * static_cast<float>((t01 >> s) & 0xFFu) + w11 * static_cast<float>((t11 >> s) & 0xFFu);
  }
  return out * (1.0f / 255.0f);
}

Eigen::Vector3f TextureMap::Sample(float u_m, float v_m, float footprint_m) const {
  const float lod = footprint_m > 0.0f ? std::log2(footprint_m) - log2_texel_ : 0.0f;
  if (lod <= 0.0f) return SampleLevel(0, u_m, v_m);
  const int last = num_levels() - 1;
  const int level = static_cast<int>(lod);
  if (level >= last) return SampleLevel(last, u_m, v_m);
  const float f = lod - static_cast<float>(level);
  return SampleLevel(level, u_m, v_m) * (1.0f - f) + SampleLevel(level + 1, u_m, v_m) * f;
}

size_t TextureMap::MemoryBytes() const {
  size_t bytes = 0;
  for (const Level& l : levels_) bytes += l.rgba.size() * sizeof(uint32_t);
  return bytes;
}

}  // namespace hislam
