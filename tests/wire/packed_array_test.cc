// The little-endian layout of packed arrays is part of the wire format: check the bytes themselves.
#include "proto/wire/packed_array.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace hislam::wire {
namespace {

using ::testing::HasSubstr;

TEST(PackedArrayTest, WritesLittleEndianBytes) {
  std::string bytes;
  const float one = 1.0f;  // IEEE 754: 0x3f800000
  AppendLittleEndian(&one, 1, &bytes);
  const uint16_t half = 0x1234;
  AppendLittleEndian(&half, 1, &bytes);
  const uint32_t word = 0xa1b2c3d4u;
  AppendLittleEndian(&word, 1, &bytes);
  EXPECT_EQ(bytes, std::string("\x00\x00\x80\x3f\x34\x12\xd4\xc3\xb2\xa1", 10));
}

TEST(PackedArrayTest, UnpacksWhatWasPacked) {
  const std::vector<float> values = {0.0f, -1.5f, 3.25e-7f, 1e30f};
  std::vector<float> back;
  ASSERT_TRUE(UnpackLittleEndian(PackLittleEndian(values), values.size(), "field", &back).ok());
  EXPECT_EQ(back, values);

  std::string words;
  const std::vector<uint16_t> shorts = {1, 65535, 300};
  AppendLittleEndian(shorts.data(), shorts.size(), &words);
  std::vector<uint16_t> shorts_back;
  ASSERT_TRUE(UnpackLittleEndian(words, 3, "field", &shorts_back).ok());
  EXPECT_EQ(shorts_back, shorts);

  std::vector<float> offset_read(2);
  ReadLittleEndian(PackLittleEndian(values), 4, 2, offset_read.data());
  EXPECT_EQ(offset_read, std::vector<float>({-1.5f, 3.25e-7f}));
}

TEST(PackedArrayTest, UnpackRejectsWrongSizeNamingTheField) {
  std::vector<float> out;
  const absl::Status status = UnpackLittleEndian(std::string(10, '\0'), 3, "Thing.values", &out);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("Thing.values: 10 bytes, expected 3 values of 4 bytes = 12"));
}

}  // namespace
}  // namespace hislam::wire
