// Helpers shared by the wire tests: byte round trips and synthetic test data.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <string>

#include "common/core/image.h"
#include "common/geometry/se3.h"

namespace hislam::wire::testing {

// Serializes and parses a message, as crossing a process boundary does.
template <typename Message>
Message ThroughBytes(const Message& message) {
  std::string bytes;
  EXPECT_TRUE(message.SerializeToString(&bytes));
  Message parsed;
  EXPECT_TRUE(parsed.ParseFromString(bytes));
  return parsed;
}

// A smooth colour pattern with some detail: JPEG errors on it stay small, so tolerances are meaningful.
inline RgbImage MakePatternImage(int width, int height) {
  RgbImage image(width, height);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      uint8_t* p = image.at(x, y);
      p[0] = static_cast<uint8_t>(255.0 * x / std::max(1, width - 1));
      p[1] = static_cast<uint8_t>(255.0 * y / std::max(1, height - 1));
      p[2] = static_cast<uint8_t>(127.5 + 127.5 * std::sin(0.15 * x) * std::cos(0.1 * y));
    }
  }
  return image;
}

inline RgbImage MakeNoiseImage(int width, int height, uint32_t seed) {
  std::mt19937 rng(seed);
  RgbImage image(width, height);
  for (uint8_t& value : image.pixels) value = static_cast<uint8_t>(rng() & 0xff);
  return image;
}

inline Se3d RandomPose(std::mt19937* rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Se3d::Tangent xi;
  for (int i = 0; i < 6; ++i) xi[i] = normal(*rng);
  return Se3d::Exp(xi);
}

// Rotations compared by quaternion coefficients up to sign; renormalisation may move the last bit.
inline void ExpectSameRotation(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b,
                               double tolerance = 4e-16) {
  const double sign = a.coeffs().dot(b.coeffs()) < 0.0 ? -1.0 : 1.0;
  EXPECT_LE((a.coeffs() - sign * b.coeffs()).cwiseAbs().maxCoeff(), tolerance);
}

inline void ExpectSamePose(const Se3d& a, const Se3d& b) {
  ExpectSameRotation(a.rotation().quaternion(), b.rotation().quaternion());
  EXPECT_EQ(a.translation(), b.translation());
}

}  // namespace hislam::wire::testing
