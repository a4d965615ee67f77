// hislam_bench_io: encode/decode speed of the image codecs at 640x480 (the synthetic generator writes 300
// such frames per sequence, and the services decode every uploaded frame). Prints one machine-readable line:
//   bench_io jpeg_encode_ms <v> jpeg_decode_ms <v> png_encode_ms <v> png_decode_ms <v> depth_write_ms <v>
//   depth_read_ms <v> jpeg_bytes <n>
// Each figure is the best of several repeats.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <limits>
#include <string>

#include "common/core/timer.h"
#include "common/io/image_codec.h"

namespace {

double BestMilliseconds(int repeats, const std::function<bool()>& work) {
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < repeats; ++i) {
    hislam::Timer timer;
    if (!work()) return std::numeric_limits<double>::quiet_NaN();
    best = std::min(best, timer.ElapsedMilliseconds());
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace hislam;
  // A textured test image: smooth gradients plus per-pixel detail, like a camera frame.
  RgbImage image(640, 480);
  for (int y = 0; y < image.height; ++y) {
    for (int x = 0; x < image.width; ++x) {
      uint8_t* p = image.at(x, y);
      p[0] = static_cast<uint8_t>((x * 255) / image.width);
      p[1] = static_cast<uint8_t>(((x ^ y) * 7) & 255);
      p[2] = static_cast<uint8_t>((y * 255) / image.height);
    }
  }
  if (argc > 1) {  // optional: a real image to measure instead
    auto real = ReadRgb(argv[1]);
    if (!real.ok()) {
      std::fprintf(stderr, "hislam_bench_io: %s\n", real.status().ToString().c_str());
      return 1;
    }
    image = *std::move(real);
  }
  DepthImage depth(image.width, image.height);
  for (int y = 0; y < depth.height; ++y) {
    for (int x = 0; x < depth.width; ++x) depth.at(x, y) = 1.0f + 0.002f * x + 0.001f * y;
  }
  std::vector<uint8_t> jpeg, png;
  const int repeats = 10;
  const double jpeg_encode = BestMilliseconds(repeats, [&] {
    auto encoded = EncodeRgb(image, ImageFormat::kJpeg, 95);
    if (encoded.ok()) jpeg = *std::move(encoded);
    return encoded.ok();
  });
  const double jpeg_decode = BestMilliseconds(repeats, [&] { return DecodeRgb(jpeg.data(), jpeg.size()).ok(); });
  const double png_encode = BestMilliseconds(repeats, [&] {
    auto encoded = EncodeRgb(image, ImageFormat::kPng);
    if (encoded.ok()) png = *std::move(encoded);
    return encoded.ok();
  });
  const double png_decode = BestMilliseconds(repeats, [&] { return DecodeRgb(png.data(), png.size()).ok(); });
  const std::string depth_path =
      (std::filesystem::temp_directory_path() / "hislam_bench_io_depth.png").string();
  const double depth_write =
      BestMilliseconds(repeats, [&] { return WriteDepthPng(depth_path, depth, 6553.5).ok(); });
  const double depth_read = BestMilliseconds(repeats, [&] { return ReadDepthPng(depth_path, 6553.5).ok(); });
  std::filesystem::remove(depth_path);
  std::printf(
      "bench_io width %d height %d jpeg_encode_ms %.3f jpeg_decode_ms %.3f png_encode_ms %.3f png_decode_ms %.3f "
      "depth_write_ms %.3f depth_read_ms %.3f jpeg_bytes %zu\n",
      image.width, image.height, jpeg_encode, jpeg_decode, png_encode, png_decode, depth_write, depth_read,
      jpeg.size());
  return 0;
}
