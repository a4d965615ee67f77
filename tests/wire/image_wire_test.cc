// Round trips and validation of images, depth maps and frames on the wire.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <cstdlib>
#include <limits>
#include <string>

#include "common/io/image_codec.h"
#include "proto/wire/convert.h"
#include "tests/wire/wire_test_util.h"

namespace hislam::wire {
namespace {

using ::hislam::wire::testing::ExpectSamePose;
using ::hislam::wire::testing::MakeNoiseImage;
using ::hislam::wire::testing::MakePatternImage;
using ::hislam::wire::testing::ThroughBytes;
using ::testing::HasSubstr;

const std::string kIclDir = std::string(HISLAM_SHARED_DATA_DIR) + "/icl_aug_livingroom1_clean_211";

ImageEncodeOptions Format(v1::ImageFormat format, int quality = 95) {
  ImageEncodeOptions options;
  options.format = format;
  options.jpeg_quality = quality;
  return options;
}

DepthImage MakeDepth(int width, int height) {
  DepthImage depth(width, height);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) depth.at(x, y) = 0.5f + 0.01f * x + 0.003f * y;
  }
  depth.at(0, 0) = 0.0f;  // invalid pixel
  return depth;
}

TEST(ImageWireTest, RawAndPngRoundTripExactly) {
  const RgbImage image = MakeNoiseImage(37, 23, 5);
  for (const v1::ImageFormat format : {v1::IMAGE_FORMAT_RAW_RGB8, v1::IMAGE_FORMAT_PNG}) {
    const absl::StatusOr<v1::EncodedImage> message = ToProto(image, Format(format));
    ASSERT_TRUE(message.ok()) << message.status();
    EXPECT_EQ(message->format(), format);
    const absl::StatusOr<RgbImage> back = FromProto(ThroughBytes(*message));
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(back->width, 37);
    EXPECT_EQ(back->height, 23);
    EXPECT_EQ(back->pixels, image.pixels) << v1::ImageFormat_Name(format);
  }
}

TEST(ImageWireTest, JpegRoundTripsWithinTolerance) {
  const RgbImage image = MakePatternImage(128, 96);
  const absl::StatusOr<v1::EncodedImage> message = ToProto(image, Format(v1::IMAGE_FORMAT_JPEG, 95));
  ASSERT_TRUE(message.ok()) << message.status();
  EXPECT_LT(message->data().size(), image.pixels.size() / 4);  // it does compress
  const absl::StatusOr<RgbImage> back = FromProto(ThroughBytes(*message));
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->pixels.size(), image.pixels.size());
  double sum = 0.0;
  int max_error = 0;
  for (size_t i = 0; i < image.pixels.size(); ++i) {
    const int error = std::abs(int(back->pixels[i]) - int(image.pixels[i]));
    sum += error;
    max_error = std::max(max_error, error);
  }
  EXPECT_LT(sum / image.pixels.size(), 1.5);
  EXPECT_LE(max_error, 16);
}

TEST(ImageWireTest, DecodesADatasetJpegFileSentAsIs) {
  const std::string path = kIclDir + "/image/00000.jpg";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "shared test data not found at " << path;
  const absl::StatusOr<std::vector<uint8_t>> bytes = ReadFileBytes(path);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  const absl::StatusOr<RgbImage> expected = ReadRgb(path);
  ASSERT_TRUE(expected.ok()) << expected.status();
  v1::EncodedImage message;
  message.set_format(v1::IMAGE_FORMAT_JPEG);
  message.set_width(640);
  message.set_height(480);
  message.set_data(bytes->data(), bytes->size());
  const absl::StatusOr<RgbImage> back = FromProto(message);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->pixels, expected->pixels);
}

TEST(ImageWireTest, RejectsRawImageWithWrongByteCount) {
  v1::EncodedImage message = ToProto(MakeNoiseImage(8, 4, 1)).value();
  message.mutable_data()->pop_back();
  const absl::StatusOr<RgbImage> back = FromProto(message);
  ASSERT_FALSE(back.ok());
  EXPECT_EQ(back.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(back.status().message(), HasSubstr("EncodedImage.data: 95 bytes, expected 96"));
}

TEST(ImageWireTest, RejectsFormatThatDoesNotMatchTheBytes) {
  v1::EncodedImage message = ToProto(MakeNoiseImage(8, 4, 1), Format(v1::IMAGE_FORMAT_PNG)).value();
  message.set_format(v1::IMAGE_FORMAT_JPEG);
  EXPECT_THAT(FromProto(message).status().message(),
              HasSubstr("format says IMAGE_FORMAT_JPEG but the bytes are PNG"));
}

TEST(ImageWireTest, RejectsDeclaredSizeThatDiffersFromTheEncodedSize) {
  v1::EncodedImage message = ToProto(MakeNoiseImage(8, 4, 1), Format(v1::IMAGE_FORMAT_PNG)).value();
  message.set_width(9);
  EXPECT_THAT(FromProto(message).status().message(),
              HasSubstr("declared size 9x4 but the encoded image is 8x4"));
}

TEST(ImageWireTest, RejectsTruncatedJpeg) {
  v1::EncodedImage message = ToProto(MakePatternImage(64, 64), Format(v1::IMAGE_FORMAT_JPEG)).value();
  message.mutable_data()->resize(message.data().size() / 2);
  const absl::StatusOr<RgbImage> back = FromProto(message);
  ASSERT_FALSE(back.ok());
  EXPECT_THAT(back.status().message(), HasSubstr("EncodedImage.data"));
}

TEST(ImageWireTest, RejectsUnknownFormatAndBadSize) {
  v1::EncodedImage message = ToProto(MakeNoiseImage(8, 4, 1)).value();
  message.set_format(v1::IMAGE_FORMAT_UNSPECIFIED);
  EXPECT_THAT(FromProto(message).status().message(),
              HasSubstr("EncodedImage.format: IMAGE_FORMAT_UNSPECIFIED is not an image format"));
  message.set_format(static_cast<v1::ImageFormat>(42));  // from a newer peer
  EXPECT_THAT(FromProto(message).status().message(), HasSubstr("unknown value 42"));
  message.set_format(v1::IMAGE_FORMAT_RAW_RGB8);
  message.set_height(-4);
  EXPECT_FALSE(FromProto(message).ok());
}

TEST(ImageWireTest, ToProtoRejectsInconsistentImageAndBadOptions) {
  RgbImage image = MakeNoiseImage(8, 4, 1);
  image.pixels.resize(10);
  EXPECT_THAT(ToProto(image).status().message(), HasSubstr("RgbImage"));
  EXPECT_FALSE(ToProto(RgbImage()).ok());
  EXPECT_THAT(ToProto(MakeNoiseImage(8, 4, 1), Format(v1::IMAGE_FORMAT_JPEG, 0)).status().message(),
              HasSubstr("jpeg_quality"));
  EXPECT_FALSE(ToProto(MakeNoiseImage(8, 4, 1), Format(v1::IMAGE_FORMAT_UNSPECIFIED)).ok());
}

TEST(DepthWireTest, Float32RoundTripsExactly) {
  const DepthImage depth = MakeDepth(33, 17);
  const absl::StatusOr<v1::EncodedDepth> message = ToProto(depth);
  ASSERT_TRUE(message.ok()) << message.status();
  EXPECT_EQ(message->data().size(), 33u * 17u * 4u);
  const absl::StatusOr<DepthImage> back = FromProto(ThroughBytes(*message));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->width, 33);
  EXPECT_EQ(back->height, 17);
  EXPECT_EQ(back->meters, depth.meters);
}

TEST(DepthWireTest, QuantisedFormatsRoundTripToTheUnit) {
  DepthImage depth = MakeDepth(33, 17);
  depth.at(1, 0) = 20.0f;  // overflows 16 bits at 5000 units/m: becomes invalid, as in depth PNG files
  for (const v1::DepthFormat format : {v1::DEPTH_FORMAT_UINT16, v1::DEPTH_FORMAT_PNG16}) {
    DepthEncodeOptions options;
    options.format = format;
    options.units_per_meter = 5000.0;
    const absl::StatusOr<v1::EncodedDepth> message = ToProto(depth, options);
    ASSERT_TRUE(message.ok()) << message.status();
    const absl::StatusOr<DepthImage> back = FromProto(ThroughBytes(*message));
    ASSERT_TRUE(back.ok()) << back.status();
    ASSERT_EQ(back->meters.size(), depth.meters.size());
    EXPECT_EQ(back->at(0, 0), 0.0f);
    EXPECT_EQ(back->at(1, 0), 0.0f);
    for (size_t i = 2; i < depth.meters.size(); ++i) {
      EXPECT_NEAR(back->meters[i], depth.meters[i], 0.5 / 5000.0 + 1e-6)
          << i << " " << v1::DepthFormat_Name(format);
    }
  }
}

TEST(DepthWireTest, DecodesADatasetDepthPngSentAsIs) {
  const std::string path = kIclDir + "/depth/00000.png";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "shared test data not found at " << path;
  const absl::StatusOr<std::vector<uint8_t>> bytes = ReadFileBytes(path);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  const absl::StatusOr<DepthImage> expected = ReadDepthPng(path, 1000.0);
  ASSERT_TRUE(expected.ok()) << expected.status();
  v1::EncodedDepth message;
  message.set_format(v1::DEPTH_FORMAT_PNG16);
  message.set_width(640);
  message.set_height(480);
  message.set_units_per_meter(1000.0);
  message.set_data(bytes->data(), bytes->size());
  const absl::StatusOr<DepthImage> back = FromProto(message);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->meters, expected->meters);
}

TEST(DepthWireTest, RejectsNonFiniteAndNegativeDepth) {
  for (const float bad :
       {std::numeric_limits<float>::quiet_NaN(), -0.5f, std::numeric_limits<float>::infinity()}) {
    DepthImage depth = MakeDepth(8, 4);
    depth.at(5, 2) = bad;
    const absl::StatusOr<v1::EncodedDepth> message = ToProto(depth);
    ASSERT_TRUE(message.ok()) << message.status();
    const absl::StatusOr<DepthImage> back = FromProto(*message);
    ASSERT_FALSE(back.ok()) << bad;
    EXPECT_THAT(back.status().message(), HasSubstr("EncodedDepth.data: value"));
    EXPECT_THAT(back.status().message(), HasSubstr("at pixel (5, 2)"));
  }
}

TEST(DepthWireTest, RejectsWrongSizeAndMissingUnits) {
  v1::EncodedDepth message = ToProto(MakeDepth(8, 4)).value();
  message.mutable_data()->append("abcd");
  EXPECT_THAT(FromProto(message).status().message(),
              HasSubstr("EncodedDepth.data: 132 bytes, expected 32 values"));

  DepthEncodeOptions options;
  options.format = v1::DEPTH_FORMAT_UINT16;
  v1::EncodedDepth quantised = ToProto(MakeDepth(8, 4), options).value();
  quantised.clear_units_per_meter();
  EXPECT_THAT(FromProto(quantised).status().message(), HasSubstr("EncodedDepth.units_per_meter"));

  v1::EncodedDepth unspecified = ToProto(MakeDepth(8, 4)).value();
  unspecified.set_format(v1::DEPTH_FORMAT_UNSPECIFIED);
  EXPECT_THAT(FromProto(unspecified).status().message(), HasSubstr("is not a depth format"));

  options.units_per_meter = -1.0;
  EXPECT_THAT(ToProto(MakeDepth(8, 4), options).status().message(), HasSubstr("units_per_meter"));
}

Frame MakeFrame(bool with_depth, bool with_pose) {
  Frame frame;
  frame.index = 12;
  frame.timestamp_ns = 1'341'847'980'722'988'000;
  frame.rgb = MakeNoiseImage(40, 30, 9);
  if (with_depth) frame.depth = MakeDepth(20, 15);  // its own size, as ScanNet's depth is
  if (with_pose) {
    std::mt19937 rng(11);
    frame.world_from_camera = testing::RandomPose(&rng);
  }
  frame.source = "/data/rgb/000012.png";
  return frame;
}

TEST(FrameWireTest, RoundTripsWithAndWithoutOptionalParts) {
  for (const bool with_depth : {false, true}) {
    for (const bool with_pose : {false, true}) {
      const Frame frame = MakeFrame(with_depth, with_pose);
      const absl::StatusOr<v1::Frame> message = ToProto(frame);
      ASSERT_TRUE(message.ok()) << message.status();
      const absl::StatusOr<Frame> back = FromProto(ThroughBytes(*message));
      ASSERT_TRUE(back.ok()) << back.status();
      EXPECT_EQ(back->index, frame.index);
      EXPECT_EQ(back->timestamp_ns, frame.timestamp_ns);
      EXPECT_EQ(back->rgb.pixels, frame.rgb.pixels);
      EXPECT_EQ(back->source, "<wire>");  // local paths do not cross the wire
      ASSERT_EQ(back->depth.has_value(), with_depth);
      if (with_depth) {
        EXPECT_EQ(back->depth->width, 20);
        EXPECT_EQ(back->depth->meters, frame.depth->meters);
      }
      ASSERT_EQ(back->world_from_camera.has_value(), with_pose);
      if (with_pose) ExpectSamePose(*back->world_from_camera, *frame.world_from_camera);
    }
  }
}

TEST(FrameWireTest, EncodesWithTheRequestedFormats) {
  FrameEncodeOptions options;
  options.image.format = v1::IMAGE_FORMAT_JPEG;
  options.depth.format = v1::DEPTH_FORMAT_PNG16;
  const absl::StatusOr<v1::Frame> message = ToProto(MakeFrame(true, false), options);
  ASSERT_TRUE(message.ok()) << message.status();
  EXPECT_EQ(message->image().format(), v1::IMAGE_FORMAT_JPEG);
  EXPECT_EQ(message->depth().format(), v1::DEPTH_FORMAT_PNG16);
  EXPECT_TRUE(FromProto(*message).ok());
}

TEST(FrameWireTest, RejectsMissingImageAndBadDepthNamingTheFrame) {
  v1::Frame message = ToProto(MakeFrame(true, false)).value();
  message.clear_image();
  EXPECT_THAT(FromProto(message).status().message(), HasSubstr("Frame(index=12).image: missing"));

  message = ToProto(MakeFrame(true, false)).value();
  message.mutable_depth()->set_width(21);
  EXPECT_THAT(FromProto(message).status().message(), HasSubstr("Frame(index=12).depth.data"));

  message = ToProto(MakeFrame(false, true)).value();
  message.mutable_ground_truth_world_from_camera()->mutable_rotation()->set_w(5.0);
  EXPECT_THAT(FromProto(message).status().message(),
              HasSubstr("Frame(index=12).ground_truth_world_from_camera.rotation"));
}

}  // namespace
}  // namespace hislam::wire
