#include "tests/test_util/scratch_dir.h"
#include "common/io/image_codec.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <limits>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/match.h"

namespace hislam {
namespace {

std::string TempPath(const std::string& name) {
  const std::string dir = hislam::testing::ScratchDir("hislam_io_image_test").string();
  std::filesystem::create_directories(dir);
  return dir + "/" + name;
}

// A smooth colour pattern with a little noise: photo-like, so JPEG errors are representative.
RgbImage MakeTestImage(int width, int height, uint32_t seed) {
  RgbImage image(width, height);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> noise(-3, 3);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const double u = static_cast<double>(x) / width, v = static_cast<double>(y) / height;
      const double values[3] = {255.0 * u, 255.0 * v, 127.5 + 100.0 * std::sin(6.0 * u + 4.0 * v)};
      for (int c = 0; c < 3; ++c) {
        image.at(x, y)[c] = static_cast<uint8_t>(std::clamp(values[c] + noise(rng), 0.0, 255.0));
      }
    }
  }
  return image;
}

RgbImage MakeRandomImage(int width, int height, uint32_t seed) {
  RgbImage image(width, height);
  std::mt19937 rng(seed);
  for (uint8_t& p : image.pixels) p = static_cast<uint8_t>(rng());
  return image;
}

double MeanAbsDifference(const RgbImage& a, const RgbImage& b) {
  double sum = 0;
  for (size_t i = 0; i < a.pixels.size(); ++i) sum += std::abs(int(a.pixels[i]) - int(b.pixels[i]));
  return sum / a.pixels.size();
}

// ---------------------------------------------------------------------------------------------------------
// A minimal PNG writer independent of libpng (stored deflate blocks, own CRC-32 and Adler-32), so that the
// decoder is checked against files that our own encoder did not produce: gray, gray+alpha, RGBA, palette,
// 16-bit, in the byte order the PNG specification prescribes.

uint32_t Crc32(const uint8_t* data, size_t size, uint32_t crc = 0) {
  crc = ~crc;
  for (size_t i = 0; i < size; ++i) {
    crc ^= data[i];
    for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
  }
  return ~crc;
}

void AppendBigEndian32(std::vector<uint8_t>* out, uint32_t value) {
  for (int shift = 24; shift >= 0; shift -= 8) out->push_back(static_cast<uint8_t>(value >> shift));
}

void AppendChunk(std::vector<uint8_t>* png, const char type[4], const std::vector<uint8_t>& data) {
  AppendBigEndian32(png, static_cast<uint32_t>(data.size()));
  std::vector<uint8_t> typed(type, type + 4);
  typed.insert(typed.end(), data.begin(), data.end());
  png->insert(png->end(), typed.begin(), typed.end());
  AppendBigEndian32(png, Crc32(typed.data(), typed.size()));
}

// `rows` holds the raw scanlines (without filter bytes) exactly as stored in the file.
std::vector<uint8_t> HandMadePng(int width, int height, int bit_depth, int color_type,
                                 const std::vector<uint8_t>& rows, const std::vector<uint8_t>& palette = {}) {
  std::vector<uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::vector<uint8_t> ihdr;
  AppendBigEndian32(&ihdr, width);
  AppendBigEndian32(&ihdr, height);
  ihdr.insert(ihdr.end(), {static_cast<uint8_t>(bit_depth), static_cast<uint8_t>(color_type), 0, 0, 0});
  AppendChunk(&png, "IHDR", ihdr);
  if (!palette.empty()) AppendChunk(&png, "PLTE", palette);
  const size_t row_bytes = rows.size() / height;
  std::vector<uint8_t> raw;
  for (int y = 0; y < height; ++y) {
    raw.push_back(0);  // filter: none
    raw.insert(raw.end(), rows.begin() + y * row_bytes, rows.begin() + (y + 1) * row_bytes);
  }
  std::vector<uint8_t> zlib = {0x78, 0x01};
  for (size_t offset = 0; offset < raw.size() || offset == 0;) {
    const size_t n = std::min<size_t>(65535, raw.size() - offset);
    const bool last = offset + n == raw.size();
    zlib.push_back(last ? 1 : 0);
    zlib.insert(zlib.end(), {static_cast<uint8_t>(n), static_cast<uint8_t>(n >> 8), static_cast<uint8_t>(~n),
                             static_cast<uint8_t>(~n >> 8)});
    zlib.insert(zlib.end(), raw.begin() + offset, raw.begin() + offset + n);
    offset += n;
    if (last) break;
  }
  uint32_t a = 1, b = 0;
  for (uint8_t byte : raw) {
    a = (a + byte) % 65521;
    b = (b + a) % 65521;
  }
  AppendBigEndian32(&zlib, (b << 16) | a);
  AppendChunk(&png, "IDAT", zlib);
  AppendChunk(&png, "IEND", {});
  return png;
}

TEST(ImageCodecTest, HandMadePngHelperIsReadable) {
  // Sanity check of the test helper itself: an 8-bit RGB file decodes to its bytes.
  const std::vector<uint8_t> rows = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};
  const std::vector<uint8_t> png = HandMadePng(2, 2, 8, 2, rows);
  absl::StatusOr<RgbImage> image = DecodeRgb(png.data(), png.size());
  ASSERT_TRUE(image.ok()) << image.status();
  EXPECT_EQ(image->pixels, rows);
}

TEST(ImageCodecTest, ReadsGrayPngAsRgb) {
  const std::vector<uint8_t> gray = {0, 50, 100, 255, 7, 8};
  const std::vector<uint8_t> png = HandMadePng(3, 2, 8, 0, gray);
  absl::StatusOr<RgbImage> image = DecodeRgb(png.data(), png.size());
  ASSERT_TRUE(image.ok()) << image.status();
  ASSERT_EQ(image->width, 3);
  ASSERT_EQ(image->height, 2);
  for (size_t i = 0; i < gray.size(); ++i) {
    for (int c = 0; c < 3; ++c) EXPECT_EQ(image->pixels[3 * i + c], gray[i]);
  }
}

TEST(ImageCodecTest, ReadsGrayAlphaAndRgbaPngDroppingAlpha) {
  const std::vector<uint8_t> gray_alpha = {10, 0, 20, 128, 30, 255, 40, 7};
  std::vector<uint8_t> png = HandMadePng(2, 2, 8, 4, gray_alpha);
  absl::StatusOr<RgbImage> image = DecodeRgb(png.data(), png.size());
  ASSERT_TRUE(image.ok()) << image.status();
  EXPECT_EQ(image->pixels, (std::vector<uint8_t>{10, 10, 10, 20, 20, 20, 30, 30, 30, 40, 40, 40}));

  const std::vector<uint8_t> rgba = {1, 2, 3, 0, 4, 5, 6, 255, 7, 8, 9, 100};
  png = HandMadePng(3, 1, 8, 6, rgba);
  image = DecodeRgb(png.data(), png.size());
  ASSERT_TRUE(image.ok()) << image.status();
  EXPECT_EQ(image->pixels, (std::vector<uint8_t>{1, 2, 3, 4, 5, 6, 7, 8, 9}));
}

TEST(ImageCodecTest, ReadsPalettePngAsRgb) {
  const std::vector<uint8_t> palette = {255, 0, 0, 0, 255, 0, 0, 0, 255, 12, 34, 56};
  const std::vector<uint8_t> indices = {3, 0, 1, 2};
  const std::vector<uint8_t> png = HandMadePng(2, 2, 8, 3, indices, palette);
  absl::StatusOr<RgbImage> image = DecodeRgb(png.data(), png.size());
  ASSERT_TRUE(image.ok()) << image.status();
  EXPECT_EQ(image->pixels, (std::vector<uint8_t>{12, 34, 56, 255, 0, 0, 0, 255, 0, 0, 0, 255}));
}

TEST(ImageCodecTest, ScalesSixteenBitRgbPngToEightBits) {
  // Big-endian samples 0xffff, 0x0000, 0x8080 (= 128 * 257) and 0x0101 (= 1 * 257) etc.
  const std::vector<uint8_t> rows = {0xff, 0xff, 0x00, 0x00, 0x80, 0x80, 0x01, 0x01, 0x7f, 0x7f, 0x00, 0x00};
  const std::vector<uint8_t> png = HandMadePng(2, 1, 16, 2, rows);
  absl::StatusOr<RgbImage> image = DecodeRgb(png.data(), png.size());
  ASSERT_TRUE(image.ok()) << image.status();
  EXPECT_EQ(image->pixels, (std::vector<uint8_t>{255, 0, 128, 1, 127, 0}));
}

TEST(ImageCodecTest, ReadsSixteenBitGrayInSpecificationByteOrder) {
  const std::vector<uint8_t> rows = {0x12, 0x34, 0xff, 0xfe, 0x00, 0x01, 0x00, 0x00};
  const std::vector<uint8_t> png = HandMadePng(2, 2, 16, 0, rows);
  absl::StatusOr<Gray16Image> image = DecodeGray16Png(png.data(), png.size());
  ASSERT_TRUE(image.ok()) << image.status();
  EXPECT_EQ(image->pixels, (std::vector<uint16_t>{0x1234, 0xfffe, 0x0001, 0x0000}));
}

TEST(ImageCodecTest, WidensEightBitGrayKeepingValues) {
  const std::vector<uint8_t> rows = {0, 7, 200, 255};
  const std::vector<uint8_t> png = HandMadePng(4, 1, 8, 0, rows);
  absl::StatusOr<Gray16Image> image = DecodeGray16Png(png.data(), png.size());
  ASSERT_TRUE(image.ok()) << image.status();
  EXPECT_EQ(image->pixels, (std::vector<uint16_t>{0, 7, 200, 255}));
}

TEST(ImageCodecTest, RejectsColourPngAsGray16) {
  const std::vector<uint8_t> png = HandMadePng(1, 1, 8, 2, {1, 2, 3});
  absl::StatusOr<Gray16Image> image = DecodeGray16Png(png.data(), png.size(), "color.png");
  ASSERT_FALSE(image.ok());
  EXPECT_TRUE(absl::StrContains(image.status().message(), "color.png")) << image.status();
  EXPECT_TRUE(absl::StrContains(image.status().message(), "single-channel")) << image.status();
}

// ---------------------------------------------------------------------------------------------------------
// Round trips.

TEST(ImageCodecTest, PngRoundTripIsExactAtEveryLevel) {
  const RgbImage image = MakeRandomImage(37, 23, 1);
  for (int level = 0; level <= 9; ++level) {
    absl::StatusOr<std::vector<uint8_t>> bytes = EncodeRgbPng(image, level);
    ASSERT_TRUE(bytes.ok()) << bytes.status();
    absl::StatusOr<RgbImage> decoded = DecodeRgb(bytes->data(), bytes->size());
    ASSERT_TRUE(decoded.ok()) << decoded.status();
    EXPECT_EQ(decoded->width, 37);
    EXPECT_EQ(decoded->height, 23);
    EXPECT_EQ(decoded->pixels, image.pixels) << "level " << level;
  }
}

TEST(ImageCodecTest, PngFileRoundTripIsExact) {
  const RgbImage image = MakeTestImage(64, 48, 2);
  const std::string path = TempPath("round_trip.png");
  ASSERT_TRUE(WriteRgb(path, image).ok());
  absl::StatusOr<RgbImage> read = ReadRgb(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->pixels, image.pixels);
}

TEST(ImageCodecTest, JpegRoundTripIsWithinTolerance) {
  const RgbImage image = MakeTestImage(160, 120, 3);
  for (const char* name : {"round_trip.jpg", "round_trip.JPEG"}) {
    const std::string path = TempPath(name);
    ASSERT_TRUE(WriteRgb(path, image, 95).ok());
    absl::StatusOr<RgbImage> read = ReadRgb(path);
    ASSERT_TRUE(read.ok()) << read.status();
    ASSERT_EQ(read->width, 160);
    ASSERT_EQ(read->height, 120);
    EXPECT_LT(MeanAbsDifference(*read, image), 2.5) << name;
  }
  // Lower quality (4:2:0 chroma) is worse, but still close on a smooth image.
  absl::StatusOr<std::vector<uint8_t>> bytes = EncodeRgb(image, ImageFormat::kJpeg, 60);
  ASSERT_TRUE(bytes.ok());
  absl::StatusOr<RgbImage> decoded = DecodeRgb(bytes->data(), bytes->size());
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  const double error = MeanAbsDifference(*decoded, image);
  EXPECT_LT(error, 5.0);
  EXPECT_GT(error, 0.0);  // it is lossy: an exact result would mean the test compares the wrong thing
}

TEST(ImageCodecTest, RejectsBadEncodeArguments) {
  const RgbImage image = MakeTestImage(8, 8, 4);
  EXPECT_FALSE(EncodeRgb(image, ImageFormat::kJpeg, 0).ok());
  EXPECT_FALSE(EncodeRgb(image, ImageFormat::kJpeg, 101).ok());
  EXPECT_FALSE(EncodeRgbPng(image, 10).ok());
  EXPECT_FALSE(EncodeRgb(RgbImage(), ImageFormat::kPng).ok());
  RgbImage wrong_size = image;
  wrong_size.pixels.pop_back();
  EXPECT_FALSE(EncodeRgb(wrong_size, ImageFormat::kJpeg).ok());
  absl::Status status = WriteRgb(TempPath("image.bmp"), image);
  ASSERT_FALSE(status.ok());
  EXPECT_TRUE(absl::StrContains(status.message(), "image.bmp")) << status;
  EXPECT_FALSE(WriteRgb(TempPath("no_extension"), image).ok());
  status = WriteRgb(TempPath("no_such_dir") + "/x.png", image);
  ASSERT_FALSE(status.ok());
  EXPECT_TRUE(absl::StrContains(status.message(), "no_such_dir/x.png")) << status;
}

TEST(ImageCodecTest, Gray16RoundTripIsExact) {
  Gray16Image image;
  image.width = 41;
  image.height = 29;
  std::mt19937 rng(5);
  for (int i = 0; i < image.width * image.height; ++i) image.pixels.push_back(static_cast<uint16_t>(rng()));
  image.pixels[0] = 0;
  image.pixels[1] = 65535;
  for (int level : {0, 1, 6, 9}) {
    const std::string path = TempPath("gray16.png");
    ASSERT_TRUE(WriteGray16Png(path, image, level).ok());
    absl::StatusOr<Gray16Image> read = ReadGray16Png(path);
    ASSERT_TRUE(read.ok()) << read.status();
    EXPECT_EQ(read->width, image.width);
    EXPECT_EQ(read->height, image.height);
    EXPECT_EQ(read->pixels, image.pixels) << "level " << level;
  }
}

TEST(ImageCodecTest, DepthPngRoundTripsEachScale) {
  for (double units_per_meter : {1000.0, 5000.0, 6553.5}) {
    DepthImage depth(50, 40);
    std::mt19937 rng(6);
    std::uniform_real_distribution<float> meters(0.1f, 65535.0f / units_per_meter);
    for (float& d : depth.meters) d = meters(rng);
    const std::string path = TempPath("depth.png");
    ASSERT_TRUE(WriteDepthPng(path, depth, units_per_meter).ok());
    absl::StatusOr<DepthImage> read = ReadDepthPng(path, units_per_meter);
    ASSERT_TRUE(read.ok()) << read.status();
    ASSERT_EQ(read->width, 50);
    ASSERT_EQ(read->height, 40);
    for (size_t i = 0; i < depth.meters.size(); ++i) {
      // Quantisation to the nearest unit: half a unit at most (plus float rounding).
      ASSERT_NEAR(read->meters[i], depth.meters[i], 0.5 / units_per_meter + 1e-6) << units_per_meter;
      ASSERT_GT(read->meters[i], 0.0f);
    }
    // A depth that is an exact number of units comes back as the same float.
    absl::StatusOr<Gray16Image> units = DepthToGray16(*read, units_per_meter);
    ASSERT_TRUE(units.ok());
    absl::StatusOr<DepthImage> again = Gray16ToDepth(*units, units_per_meter);
    ASSERT_TRUE(again.ok());
    EXPECT_EQ(again->meters, read->meters);
  }
}

TEST(ImageCodecTest, DepthQuantisationRoundsAndMarksInvalid) {
  DepthImage depth(10, 1);
  depth.meters = {
      1.0014f,  // 1001.4 -> 1001
      1.0016f,  // 1001.6 -> 1002
      0.0004f,  // rounds to 0 units: invalid
      0.0f,    -2.0f, std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
      65.535f,  // the largest value that fits
      65.6f,    // overflows 16 bits
      0.0006f};
  absl::StatusOr<Gray16Image> units = DepthToGray16(depth, 1000.0);
  ASSERT_TRUE(units.ok()) << units.status();
  EXPECT_EQ(units->pixels, (std::vector<uint16_t>{1001, 1002, 0, 0, 0, 0, 0, 65535, 0, 1}));
  absl::StatusOr<DepthImage> meters = Gray16ToDepth(*units, 1000.0);
  ASSERT_TRUE(meters.ok());
  EXPECT_FLOAT_EQ(meters->meters[0], 1.001f);
  EXPECT_EQ(meters->meters[2], 0.0f);
  EXPECT_FLOAT_EQ(meters->meters[7], 65.535f);
}

TEST(ImageCodecTest, RejectsBadUnitsPerMeter) {
  const DepthImage depth(4, 4);
  for (double bad :
       {0.0, -1000.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    EXPECT_FALSE(WriteDepthPng(TempPath("bad_scale.png"), depth, bad).ok());
    EXPECT_FALSE(DepthToGray16(depth, bad).ok());
  }
  ASSERT_TRUE(WriteDepthPng(TempPath("good_scale.png"), depth, 1000.0).ok());
  absl::StatusOr<DepthImage> read = ReadDepthPng(TempPath("good_scale.png"), 0.0);
  ASSERT_FALSE(read.ok());
  EXPECT_TRUE(absl::StrContains(read.status().message(), "good_scale.png")) << read.status();
}

// ---------------------------------------------------------------------------------------------------------
// Bad input: errors that name the file, never a crash.

TEST(ImageCodecTest, MissingFileIsNotFound) {
  const std::string path = TempPath("does_not_exist.png");
  absl::StatusOr<RgbImage> image = ReadRgb(path);
  ASSERT_FALSE(image.ok());
  EXPECT_EQ(image.status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(absl::StrContains(image.status().message(), path)) << image.status();
}

TEST(ImageCodecTest, EmptyAndRandomFilesAreErrors) {
  const std::string empty = TempPath("empty.png");
  ASSERT_TRUE(WriteFileBytes(empty, {}).ok());
  absl::StatusOr<RgbImage> image = ReadRgb(empty);
  ASSERT_FALSE(image.ok());
  EXPECT_TRUE(absl::StrContains(image.status().message(), empty)) << image.status();
  EXPECT_TRUE(absl::StrContains(image.status().message(), "empty")) << image.status();
  EXPECT_FALSE(ReadGray16Png(empty).ok());

  std::mt19937 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<uint8_t> noise(1 + rng() % 5000);
    for (uint8_t& b : noise) b = static_cast<uint8_t>(rng());
    const std::string path = TempPath("random.jpg");
    ASSERT_TRUE(WriteFileBytes(path, noise).ok());
    image = ReadRgb(path);
    ASSERT_FALSE(image.ok());
    EXPECT_TRUE(absl::StrContains(image.status().message(), path)) << image.status();
    // The same noise behind a valid signature reaches the decoders themselves.
    for (const std::vector<uint8_t>& magic :
         {std::vector<uint8_t>{0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'},
          std::vector<uint8_t>{0xff, 0xd8, 0xff}}) {
      std::vector<uint8_t> disguised = magic;
      disguised.insert(disguised.end(), noise.begin(), noise.end());
      EXPECT_FALSE(DecodeRgb(disguised.data(), disguised.size(), "disguised").ok());
      EXPECT_FALSE(DecodeGray16Png(disguised.data(), disguised.size(), "disguised").ok());
    }
  }
}

TEST(ImageCodecTest, TruncatedPngIsAnErrorAtEveryLength) {
  const RgbImage image = MakeTestImage(32, 24, 8);
  absl::StatusOr<std::vector<uint8_t>> png = EncodeRgb(image, ImageFormat::kPng);
  ASSERT_TRUE(png.ok());
  for (size_t length = 0; length < png->size(); ++length) {
    absl::StatusOr<RgbImage> decoded = DecodeRgb(png->data(), length, "cut.png");
    ASSERT_FALSE(decoded.ok()) << "length " << length << " of " << png->size();
    EXPECT_TRUE(absl::StrContains(decoded.status().message(), "cut.png"));
  }
  Gray16Image gray;
  gray.width = 20;
  gray.height = 10;
  gray.pixels.assign(200, 1234);
  absl::StatusOr<std::vector<uint8_t>> png16 = EncodeGray16Png(gray);
  ASSERT_TRUE(png16.ok());
  for (size_t length = 0; length < png16->size(); ++length) {
    ASSERT_FALSE(DecodeGray16Png(png16->data(), length).ok()) << "length " << length;
  }
}

TEST(ImageCodecTest, TruncatedJpegIsAnError) {
  const RgbImage image = MakeTestImage(64, 48, 9);
  absl::StatusOr<std::vector<uint8_t>> jpeg = EncodeRgb(image, ImageFormat::kJpeg, 90);
  ASSERT_TRUE(jpeg.ok());
  const std::string path = TempPath("cut.jpg");
  for (size_t length : {size_t{1}, size_t{3}, size_t{20}, jpeg->size() / 3, jpeg->size() / 2,
                        jpeg->size() - 10, jpeg->size() - 2}) {
    ASSERT_TRUE(WriteFileBytes(path, std::vector<uint8_t>(jpeg->begin(), jpeg->begin() + length)).ok());
    absl::StatusOr<RgbImage> decoded = ReadRgb(path);
    ASSERT_FALSE(decoded.ok()) << "length " << length << " of " << jpeg->size();
    EXPECT_TRUE(absl::StrContains(decoded.status().message(), path)) << decoded.status();
  }
}

TEST(ImageCodecTest, CorruptedBytesNeverCrash) {
  const RgbImage image = MakeTestImage(48, 32, 10);
  std::mt19937 rng(11);
  for (ImageFormat format : {ImageFormat::kPng, ImageFormat::kJpeg}) {
    absl::StatusOr<std::vector<uint8_t>> encoded = EncodeRgb(image, format, 85);
    ASSERT_TRUE(encoded.ok());
    int png_errors = 0;
    for (int trial = 0; trial < 200; ++trial) {
      std::vector<uint8_t> bytes = *encoded;
      const size_t position = 8 + rng() % (bytes.size() - 8);  // keep the signature
      bytes[position] ^= static_cast<uint8_t>(1 + rng() % 255);
      absl::StatusOr<RgbImage> decoded = DecodeRgb(bytes.data(), bytes.size());
      if (decoded.ok()) {
        EXPECT_EQ(decoded->pixels.size(), static_cast<size_t>(decoded->width) * decoded->height * 3);
      } else {
        ++png_errors;
      }
    }
    // Every PNG chunk is CRC-protected, so a flipped byte is always detected; JPEG has no checksum.
    if (format == ImageFormat::kPng) {
      EXPECT_EQ(png_errors, 200);
    }
  }
}

// ---------------------------------------------------------------------------------------------------------
// Real files and speed.

TEST(ImageCodecTest, ReadsRealDatasetImages) {
  const std::string data = HISLAM_SHARED_DATA_DIR;
  const std::string tum = data + "/tum_fr3_long_office_17/rgb/1341847980.722988.png";
  const std::string icl_rgb = data + "/icl_aug_livingroom1_clean_211/image/00000.jpg";
  const std::string icl_depth = data + "/icl_aug_livingroom1_clean_211/depth/00000.png";
  if (!std::filesystem::exists(tum) || !std::filesystem::exists(icl_rgb) ||
      !std::filesystem::exists(icl_depth)) {
    GTEST_SKIP() << "shared data not found under " << data;
  }
  for (const std::string& path : {tum, icl_rgb}) {
    absl::StatusOr<RgbImage> image = ReadRgb(path);
    ASSERT_TRUE(image.ok()) << image.status();
    EXPECT_EQ(image->width, 640);
    EXPECT_EQ(image->height, 480);
    const double mean =
        std::accumulate(image->pixels.begin(), image->pixels.end(), 0.0) / image->pixels.size();
    EXPECT_GT(mean, 20.0) << path;  // a real picture, not a black or blank buffer
    EXPECT_LT(mean, 235.0) << path;
  }
  absl::StatusOr<DepthImage> depth = ReadDepthPng(icl_depth, 1000.0);
  ASSERT_TRUE(depth.ok()) << depth.status();
  std::vector<float> valid;
  for (float d : depth->meters) {
    if (d > 0) valid.push_back(d);
  }
  EXPECT_GT(valid.size(), depth->meters.size() * 9 / 10);
  std::nth_element(valid.begin(), valid.begin() + valid.size() / 2, valid.end());
  EXPECT_GT(valid[valid.size() / 2], 0.5f);  // a living room seen from inside: metres, not millimetres
  EXPECT_LT(valid[valid.size() / 2], 5.0f);
}

}  // namespace
}  // namespace hislam
