#include "common/synth/texture.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "common/synth/random.h"

namespace hislam {
namespace {

float Luminance(const Eigen::Vector3f& c) { return 0.2126f * c.x() + 0.7152f * c.y() + 0.0722f * c.z(); }

// Mean absolute luminance difference between points `shift_m` apart on the plane z = 0.3, over a 1 m patch.
double MeanContrastAtShift(const TextureStyle& style, double shift_m) {
  double sum = 0.0;
  int n = 0;
  for (int j = 0; j < 60; ++j) {
    for (int i = 0; i < 60; ++i) {
      const Eigen::Vector3f p(0.0173f * i, 0.0169f * j, 0.3f);
      const Eigen::Vector3f q = p + Eigen::Vector3f(static_cast<float>(shift_m), 0.0f, 0.0f);
      sum += std::abs(Luminance(EvaluateTexture(style, p)) - Luminance(EvaluateTexture(style, q)));
      ++n;
    }
  }
  return sum / n;
}

TEST(TextureTest, TexturedStylesHaveContrastFromTwoToTwentyCentimetres) {
  Random random(5);
  int checked[5] = {0, 0, 0, 0, 0};
  for (int s = 0; s < 24; ++s) {
    const TextureStyle style = RandomTextureStyle(&random, false, 1.5f / 255.0f);
    ASSERT_NE(style.pattern, TexturePattern::kFlat);
    ++checked[static_cast<int>(style.pattern)];
    for (double shift : {0.02, 0.05, 0.1, 0.2}) {
      // 0.02 = about 5/255 mean luminance change: well above JPEG and noise levels.
      EXPECT_GT(MeanContrastAtShift(style, shift), 0.02)
          << TexturePatternName(style.pattern) << " at shift " << shift << " m";
    }
  }
  for (int p = 1; p < 5; ++p) EXPECT_GT(checked[p], 0) << "pattern " << p << " never drawn";
}

TEST(TextureTest, FlatStyleStaysWithinFaintAmplitude) {
  Random random(9);
  const float amplitude = 1.5f / 255.0f;
  const TextureStyle style = RandomTextureStyle(&random, true, amplitude);
  EXPECT_EQ(style.pattern, TexturePattern::kFlat);
  float max_dev = 0.0f, max_any = 0.0f;
  for (int i = 0; i < 20000; ++i) {
    const Eigen::Vector3f p(0.013f * (i % 150), 0.021f * (i / 150), 0.5f);
    const Eigen::Vector3f c = EvaluateTexture(style, p);
    max_dev = std::max(max_dev, (c - style.colors[0]).cwiseAbs().maxCoeff());
    max_any = std::max(max_any, std::abs(FractalNoise(p, 0.25f, 4, 0.6f, style.seed)));
  }
  EXPECT_LE(max_dev, amplitude + 1e-6f);
  EXPECT_LT(max_dev * 255.0f, 2.0f);
  EXPECT_GT(max_dev, 0.2f * amplitude);  // the faint noise is really there
  EXPECT_LE(max_any, 1.0f);
}

TEST(TextureTest, BakedMapReproducesTexelCentresAndInterpolates) {
  const auto albedo = [](double u, double v) {
    return Eigen::Vector3f(static_cast<float>(0.1 + 0.5 * u), static_cast<float>(0.2 + 0.4 * v), 0.5f);
  };
  const TextureMap map = TextureMap::Bake(100, 50, 0.01, 0.01, false, albedo);
  ASSERT_EQ(map.width(), 100);
  ASSERT_EQ(map.height(), 50);
  EXPECT_GT(map.num_levels(), 3);
  // At a texel centre the bilinear sample equals the (8-bit) texel; between centres it interpolates linearly.
  const Eigen::Vector3f at = map.SampleLevel(0, 0.305f, 0.205f);
  EXPECT_NEAR(at.x(), 0.1 + 0.5 * 0.305, 0.5 / 255.0 + 1e-4);
  EXPECT_NEAR(at.y(), 0.2 + 0.4 * 0.205, 0.5 / 255.0 + 1e-4);
  const Eigen::Vector3f mid = map.SampleLevel(0, 0.31f, 0.21f);
  EXPECT_NEAR(mid.x(), 0.1 + 0.5 * 0.31, 1.0 / 255.0);
  // A coarse level of a linear ramp still has the same mean value at the same place.
  const Eigen::Vector3f coarse = map.SampleLevel(2, 0.5f, 0.25f);
  EXPECT_NEAR(coarse.x(), 0.1 + 0.5 * 0.5, 2.0 / 255.0);
  // Footprints below one texel use level 0, large ones a coarse level: both stay close for a ramp.
  EXPECT_NEAR(map.Sample(0.5f, 0.25f, 0.001f).x(), map.SampleLevel(0, 0.5f, 0.25f).x(), 1e-6);
  EXPECT_NEAR(map.Sample(0.5f, 0.25f, 0.08f).x(), 0.1 + 0.5 * 0.5, 3.0 / 255.0);
}

TEST(TextureTest, WrappedMapIsContinuousAcrossTheSeam) {
  // A periodic function of u with period 0.64 m: the seam must not show.
  const double period = 0.64;
  const auto albedo = [&](double u, double) {
    return Eigen::Vector3f(static_cast<float>(0.5 + 0.4 * std::sin(2.0 * M_PI * u / period)), 0.5f, 0.5f);
  };
  const TextureMap map = TextureMap::Bake(64, 8, period / 64, 0.01, true, albedo);
  EXPECT_TRUE(map.wrap_u());
  for (int level = 0; level < map.num_levels(); ++level) {
    const float just_before = map.SampleLevel(level, static_cast<float>(period) - 1e-4f, 0.04f).x();
    const float just_after = map.SampleLevel(level, 1e-4f, 0.04f).x();
    EXPECT_NEAR(just_before, just_after, 3.0 / 255.0) << "level " << level;
  }
}

}  // namespace
}  // namespace hislam
