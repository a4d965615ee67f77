// Helpers for the dataset reader tests: a temporary folder and synthetic images with known content.
#pragma once

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "common/core/image.h"
#include "common/io/image_codec.h"

namespace hislam::testing {

// A fresh folder under $TEST_TMPDIR (or /tmp), removed with everything in it on destruction.
class TempDir {
 public:
  explicit TempDir(const std::string& leaf = "") {
    const char* base = std::getenv("TEST_TMPDIR");
    std::string pattern = std::string(base != nullptr ? base : "/tmp") + "/hislam_datasets_XXXXXX";
    char* made = mkdtemp(pattern.data());
    EXPECT_NE(made, nullptr) << "mkdtemp failed for " << pattern;
    root_ = pattern;
    path_ = leaf.empty() ? root_ : root_ + "/" + leaf;
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code error;
    std::filesystem::remove_all(root_, error);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::string& path() const { return path_; }
  std::string operator/(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string root_;
  std::string path_;
};

inline void WriteText(const std::string& path, const std::string& text) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  std::ofstream stream(path, std::ios::binary);
  stream << text;
  ASSERT_TRUE(stream.good()) << path;
}

inline void MakeDirs(const std::string& path) { std::filesystem::create_directories(path); }

// The hislam_io writers, creating the parent folders first.
inline absl::Status WriteRgbAt(const std::string& path, const RgbImage& image) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  return WriteRgb(path, image);
}
inline absl::Status WriteGray16PngAt(const std::string& path, const Gray16Image& image) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  return WriteGray16Png(path, image);
}
inline absl::Status WriteDepthPngAt(const std::string& path, const DepthImage& depth,
                                    double units_per_meter) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  return WriteDepthPng(path, depth, units_per_meter);
}

// A smooth colour ramp (compresses well, so JPEG round trips stay within a few levels), different per `seed`.
inline RgbImage PatternImage(int width, int height, int seed) {
  RgbImage image(width, height);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      uint8_t* p = image.at(x, y);
      p[0] = static_cast<uint8_t>(40 + 150 * x / width);
      p[1] = static_cast<uint8_t>(40 + 150 * y / height);
      p[2] = static_cast<uint8_t>((30 + 20 * seed) % 256);
    }
  }
  return image;
}

inline double MeanAbsoluteDifference(const RgbImage& a, const RgbImage& b) {
  if (a.width != b.width || a.height != b.height) return 1e9;
  double sum = 0.0;
  for (size_t i = 0; i < a.pixels.size(); ++i) sum += std::abs(int(a.pixels[i]) - int(b.pixels[i]));
  return sum / static_cast<double>(a.pixels.size());
}

// Raw 16-bit depth value of pixel (x, y) of frame `seed`; always in [1000, 65535].
inline uint16_t PatternDepthUnits(int x, int y, int seed) {
  return static_cast<uint16_t>(1000 + 37 * x + 101 * y + 997 * seed);
}

}  // namespace hislam::testing
