// Packing numeric arrays into protobuf `bytes` fields as little-endian values (the wire convention of
// hislam.v1, see frame.proto) and unpacking them with size checks whose errors name the field.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace hislam::wire {

// Appends `count` values as little-endian bytes to *out.
void AppendLittleEndian(const float* values, size_t count, std::string* out);
void AppendLittleEndian(const uint16_t* values, size_t count, std::string* out);
void AppendLittleEndian(const uint32_t* values, size_t count, std::string* out);

inline std::string PackLittleEndian(const std::vector<float>& values) {
  std::string out;
  AppendLittleEndian(values.data(), values.size(), &out);
  return out;
}

// Reads bytes.size() / sizeof(T) values into *out (replacing its contents). An InvalidArgument error naming
// `field` when bytes.size() is not expected_count * sizeof(T).
absl::Status UnpackLittleEndian(const std::string& bytes, size_t expected_count, const std::string& field,
                                std::vector<float>* out);
absl::Status UnpackLittleEndian(const std::string& bytes, size_t expected_count, const std::string& field,
                                std::vector<uint16_t>* out);

// Decodes `count` values starting at byte `offset` (no checks: the caller has checked the size).
void ReadLittleEndian(const std::string& bytes, size_t offset, size_t count, float* out);
void ReadLittleEndian(const std::string& bytes, size_t offset, size_t count, uint32_t* out);

}  // namespace hislam::wire
