#include "proto/wire/packed_array.h"

#include <cstring>
#include <type_traits>

#include "absl/strings/str_cat.h"

namespace hislam::wire {
namespace {

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
constexpr bool kHostIsLittleEndian = true;
#elif defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
constexpr bool kHostIsLittleEndian = false;
#else
#error "Unknown byte order: define the little-endian packing for this compiler"
#endif

template <typename T>
using UnsignedOfSize = std::conditional_t<sizeof(T) == 2, uint16_t, uint32_t>;

template <typename T>
T ByteSwap(T value) {
  static_assert(sizeof(T) == 2 || sizeof(T) == 4, "16- and 32-bit values only");
  UnsignedOfSize<T> bits;
  std::memcpy(&bits, &value, sizeof(T));
  if constexpr (sizeof(T) == 2) {
    bits = static_cast<uint16_t>((bits >> 8) | (bits << 8));
  } else {
    bits = __builtin_bswap32(bits);
  }
  std::memcpy(&value, &bits, sizeof(T));
  return value;
}

template <typename T>
void AppendImpl(const T* values, size_t count, std::string* out) {
  const size_t start = out->size();
  out->resize(start + count * sizeof(T));
  char* dst = out->data() + start;
  if (kHostIsLittleEndian) {
    if (count > 0) std::memcpy(dst, values, count * sizeof(T));
  } else {
    for (size_t i = 0; i < count; ++i) {
      const T swapped = ByteSwap(values[i]);
      std::memcpy(dst + i * sizeof(T), &swapped, sizeof(T));
    }
  }
}

template <typename T>
void ReadImpl(const std::string& bytes, size_t offset, size_t count, T* out) {
  if (count == 0) return;
  std::memcpy(out, bytes.data() + offset, count * sizeof(T));
  if (!kHostIsLittleEndian) {
    for (size_t i = 0; i < count; ++i) out[i] = ByteSwap(out[i]);
  }
}

template <typename T>
absl::Status UnpackImpl(const std::string& bytes, size_t expected_count, const std::string& field,
                        std::vector<T>* out) {
  if (bytes.size() != expected_count * sizeof(T)) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": ", bytes.size(), " bytes, expected ",
                                                   expected_count, " values of ", sizeof(T),
                                                   " bytes = ", expected_count * sizeof(T)));
  }
  out->resize(expected_count);
  ReadImpl(bytes, 0, expected_count, out->data());
  return absl::OkStatus();
}

}  // namespace

void AppendLittleEndian(const float* values, size_t count, std::string* out) {
  AppendImpl(values, count, out);
}
void AppendLittleEndian(const uint16_t* values, size_t count, std::string* out) {
  AppendImpl(values, count, out);
}
void AppendLittleEndian(const uint32_t* values, size_t count, std::string* out) {
  AppendImpl(values, count, out);
}

absl::Status UnpackLittleEndian(const std::string& bytes, size_t expected_count, const std::string& field,
                                std::vector<float>* out) {
  return UnpackImpl(bytes, expected_count, field, out);
}
absl::Status UnpackLittleEndian(const std::string& bytes, size_t expected_count, const std::string& field,
                                std::vector<uint16_t>* out) {
  return UnpackImpl(bytes, expected_count, field, out);
}

void ReadLittleEndian(const std::string& bytes, size_t offset, size_t count, float* out) {
  ReadImpl(bytes, offset, count, out);
}
void ReadLittleEndian(const std::string& bytes, size_t offset, size_t count, uint32_t* out) {
  ReadImpl(bytes, offset, count, out);
}

}  // namespace hislam::wire
