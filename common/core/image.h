// Plain image containers shared by readers, writers, the synthetic renderer and the wire conversions.
// Row-major, no padding.
#pragma once

#include <cstdint>
#include <vector>

namespace hislam {

// 8-bit RGB, interleaved: pixel (x, y) channel c is pixels[(y * width + x) * 3 + c].
struct RgbImage {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> pixels;

  RgbImage() = default;
  RgbImage(int w, int h) : width(w), height(h), pixels(static_cast<size_t>(w) * h * 3, 0) {}
  bool empty() const { return width <= 0 || height <= 0; }
  uint8_t* at(int x, int y) { return pixels.data() + (static_cast<size_t>(y) * width + x) * 3; }
  const uint8_t* at(int x, int y) const { return pixels.data() + (static_cast<size_t>(y) * width + x) * 3; }
};

// Metric depth in metres along the optical axis (z), 0 marks an invalid pixel.
struct DepthImage {
  int width = 0;
  int height = 0;
  std::vector<float> meters;

  DepthImage() = default;
  DepthImage(int w, int h) : width(w), height(h), meters(static_cast<size_t>(w) * h, 0.0f) {}
  bool empty() const { return width <= 0 || height <= 0; }
  float& at(int x, int y) { return meters[static_cast<size_t>(y) * width + x]; }
  float at(int x, int y) const { return meters[static_cast<size_t>(y) * width + x]; }
};

}  // namespace hislam
