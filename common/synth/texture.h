// Procedural solid textures and the baked, mip-mapped texture maps the ray caster samples.
//
// A TextureStyle is a function of the 3D surface point (a "solid" texture), so the faces of one box, or the
// seam of a cylinder, meet without visible discontinuities. Every textured pattern layers value-noise octaves
// from tens of centimetres down to about a centimetre on top of a mid-frequency pattern (stripes, checker,
// blobs), because dense optical flow at 1/8 resolution needs contrast at 2-20 cm. The texture-less style is a
// constant colour plus a faint noise of amplitude < 2/255.
//
// Evaluating several octaves per ray would be slow, so each surface's style is baked once into a TextureMap
// (texel ~5 mm) addressed by surface coordinates in metres; rendering samples it trilinearly over mip levels,
// which also removes the aliasing of fine texture at a distance.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace hislam {

class Random;

enum class TexturePattern { kFlat, kNoise, kStripes, kChecker, kBlobs };
const char* TexturePatternName(TexturePattern pattern);

struct TextureStyle {
  TexturePattern pattern = TexturePattern::kNoise;
  // Palette, linear albedo in [0, 1]. kFlat uses colors[0] only.
  std::array<Eigen::Vector3f, 3> colors = {Eigen::Vector3f(0.3f, 0.3f, 0.3f),
                                           Eigen::Vector3f(0.6f, 0.6f, 0.6f),
                                           Eigen::Vector3f(0.8f, 0.8f, 0.8f)};
  float feature_size_m = 0.1f;      // stripe period, checker cell size or blob cell size (metres)
  float noise_wavelength_m = 0.4f;  // wavelength of the coarsest noise octave (metres)
  int octaves = 6;                  // each octave halves the wavelength
  float noise_amplitude = 0.35f;  // relative brightness modulation by the noise (kFlat: absolute, 0..1 scale)
  Eigen::Vector3f stripe_direction = Eigen::Vector3f(1.0f, 0.0f, 0.0f);  // unit, kStripes only
  uint32_t seed = 0;
};

// Albedo of the style at a 3D point (metres), each channel in [0, 1].
Eigen::Vector3f EvaluateTexture(const TextureStyle& style, const Eigen::Vector3f& point);

// Fractal sum of 3D value noise in [-1, 1]: `octaves` octaves starting at wavelength `wavelength_m`, each
// half the previous wavelength with amplitude multiplied by `persistence`.
float FractalNoise(const Eigen::Vector3f& point, float wavelength_m, int octaves, float persistence,
                   uint32_t seed);

// A random textured style (pattern, palette, scales) for a surface; `textureless` gives kFlat with the faint
// noise amplitude `flat_noise_amplitude` (0..1 scale, e.g. 1.5 / 255).
TextureStyle RandomTextureStyle(Random* random, bool textureless, float flat_noise_amplitude);

// A surface texture with mip levels. Level 0 texel (i, j) covers u in [i, i+1) * texel_u and v in [j, j+1) *
// texel_v (metres); level k texels are 2^k times larger. Colours are stored as 8-bit RGBA.
class TextureMap {
 public:
  static constexpr int kMaxLevels = 6;

  TextureMap() = default;

  // Bakes width x height texels, texel (i, j) = albedo_at((i + 0.5) texel_u, (j + 0.5) texel_v), in parallel
  // over rows. With wrap_u the texture is periodic in u (cylinders, spheres); mip levels are built while the
  // size halves exactly in u.
  static TextureMap Bake(int width, int height, double texel_u_m, double texel_v_m, bool wrap_u,
                         const std::function<Eigen::Vector3f(double u_m, double v_m)>& albedo_at);

  // Trilinear sample at surface coordinates (metres) for a pixel footprint of `footprint_m` metres on the
  // surface.
  Eigen::Vector3f Sample(float u_m, float v_m, float footprint_m) const;
  // Bilinear sample of one level.
  Eigen::Vector3f SampleLevel(int level, float u_m, float v_m) const;
  // One texel of one level, [0, 1] per channel.
  Eigen::Vector3f Texel(int level, int i, int j) const;

  bool empty() const { return levels_.empty(); }
  int width(int level = 0) const { return levels_[level].width; }
  int height(int level = 0) const { return levels_[level].height; }
  int num_levels() const { return static_cast<int>(levels_.size()); }
  double texel_u_m() const { return texel_u_; }
  double texel_v_m() const { return texel_v_; }
  bool wrap_u() const { return wrap_u_; }
  size_t MemoryBytes() const;

 private:
  struct Level {
    int width = 0;
    int height = 0;
    float inv_texel_u = 0.0f;  // texels per metre at this level
    float inv_texel_v = 0.0f;
    std::vector<uint32_t> rgba;  // r | g << 8 | b << 16
  };
  double texel_u_ = 0.0;
  double texel_v_ = 0.0;
  float log2_texel_ = 0.0f;  // log2 of the mean level-0 texel size, for the level choice
  bool wrap_u_ = false;
  std::vector<Level> levels_;
};

}  // namespace hislam
