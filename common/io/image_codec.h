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

// Decodes PNG (8/16-bit gray, gray+alpha, RGB, RGBA, palette; 16-bit is scaled to 8 with rounding; alpha is
// dropped, not composited; no gamma conversion) or JPEG (colour or grayscale) into RGB.
// The format is detected from the bytes. A truncated file is an error, not a partially grey image.
absl::StatusOr<RgbImage> DecodeRgb(const uint8_t* data, size_t size, const std::string& name = "<memory>");
absl::StatusOr<RgbImage> ReadRgb(const std::string& path);

// PNG is written 8-bit RGB at zlib level 1 (5-8x faster than level 6, files about 25% larger). JPEG quality
// is in [1, 100]; quality >= 90 keeps full-resolution chroma (4:4:4), lower qualities use 4:2:0.
absl::StatusOr<std::vector<uint8_t>> EncodeRgb(const RgbImage& image, ImageFormat format,
                                               int jpeg_quality = 95);
absl::Status WriteRgb(const std::string& path, const RgbImage& image, int jpeg_quality = 95);  // by extension
// PNG with an explicit zlib level in [0, 9] (0 = stored, 9 = smallest and slowest).
absl::StatusOr<std::vector<uint8_t>> EncodeRgbPng(const RgbImage& image, int compression_level);

// The format from the first bytes (PNG signature or JPEG SOI marker); an error for anything else.
absl::StatusOr<ImageFormat> DetectImageFormat(const uint8_t* data, size_t size,
                                              const std::string& name = "<memory>");
// The format from the file extension (.png, .jpg, .jpeg, any case); an error for anything else.
absl::StatusOr<ImageFormat> ImageFormatFromExtension(const std::string& path);

// 16-bit single-channel PNG (8-bit gray PNGs are widened keeping their values, so 7 reads as 7; an alpha
// channel is dropped; colour PNGs are an error). Values are returned as stored, without gamma handling.
absl::StatusOr<Gray16Image> DecodeGray16Png(const uint8_t* data, size_t size,
                                            const std::string& name = "<memory>");
absl::StatusOr<Gray16Image> ReadGray16Png(const std::string& path);
absl::Status WriteGray16Png(const std::string& path, const Gray16Image& image, int compression_level = 1);
absl::StatusOr<std::vector<uint8_t>> EncodeGray16Png(const Gray16Image& image, int compression_level = 1);

// Depth PNG: stored value = round(depth_m * units_per_meter), 0 = invalid. Replica renders use 6553.5
// units/m, TUM 5000, ScanNet and ICL-NUIM 1000. Depths that overflow 16 bits are written as 0 (invalid), and
// so are zero, negative and non-finite depths. units_per_meter must be finite and > 0.
absl::StatusOr<DepthImage> ReadDepthPng(const std::string& path, double units_per_meter);
absl::Status WriteDepthPng(const std::string& path, const DepthImage& depth, double units_per_meter,
                           int compression_level = 1);
// The conversions behind ReadDepthPng / WriteDepthPng, for in-memory use (wire types, renderers).
absl::StatusOr<Gray16Image> DepthToGray16(const DepthImage& depth, double units_per_meter);
absl::StatusOr<DepthImage> Gray16ToDepth(const Gray16Image& image, double units_per_meter);

// Whole-file helpers used by the codecs and readers.
absl::StatusOr<std::vector<uint8_t>> ReadFileBytes(const std::string& path);
absl::Status WriteFileBytes(const std::string& path, const std::vector<uint8_t>& bytes);

}  // namespace hislam
