// Image encoding and decoding with libpng and libjpeg-turbo (no OpenCV, so this builds on the GPU machine).
// Errors name the file (or "<memory>") and what is wrong; nothing here throws or aborts on bad input.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/core/image.h"

namespace hislam {

enum class ImageFormat { kPng, kJpeg };

// A single-channel 16-bit image (depth PNGs), row-major.
struct Gray16Image {
  int width = 0;
  int height = 0;
  std::vector<uint16_t> pixels;
};

// Decodes PNG (8/16-bit gray, gray+alpha, RGB, RGBA, palette; 16-bit is reduced to 8) or JPEG into RGB.
// The format is detected from the bytes.
absl::StatusOr<RgbImage> DecodeRgb(const uint8_t* data, size_t size, const std::string& name = "<memory>");
absl::StatusOr<RgbImage> ReadRgb(const std::string& path);

absl::StatusOr<std::vector<uint8_t>> EncodeRgb(const RgbImage& image, ImageFormat format, int jpeg_quality = 95);
absl::Status WriteRgb(const std::string& path, const RgbImage& image, int jpeg_quality = 95);  // by extension

// 16-bit single-channel PNG (8-bit gray PNGs are widened).
absl::StatusOr<Gray16Image> DecodeGray16Png(const uint8_t* data, size_t size, const std::string& name = "<memory>");
absl::StatusOr<Gray16Image> ReadGray16Png(const std::string& path);
absl::Status WriteGray16Png(const std::string& path, const Gray16Image& image, int compression_level = 1);

// Depth PNG: stored value = round(depth_m * units_per_meter), 0 = invalid. Replica renders use 6553.5 units/m,
// TUM 5000, ScanNet and ICL-NUIM 1000. Depths that overflow 16 bits are written as 0 (invalid).
absl::StatusOr<DepthImage> ReadDepthPng(const std::string& path, double units_per_meter);
absl::Status WriteDepthPng(const std::string& path, const DepthImage& depth, double units_per_meter,
                           int compression_level = 1);

// Whole-file helpers used by the codecs and readers.
absl::StatusOr<std::vector<uint8_t>> ReadFileBytes(const std::string& path);
absl::Status WriteFileBytes(const std::string& path, const std::vector<uint8_t>& bytes);

}  // namespace hislam
