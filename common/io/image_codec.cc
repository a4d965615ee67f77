#include "common/io/image_codec.h"

#include <png.h>
#include <turbojpeg.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

// Decoded images larger than this are refused before allocating, so that a corrupt header cannot ask for an
// absurd buffer (an 8K RGB image is about 0.1 GiB).
constexpr uint64_t kMaxDecodedBytes = uint64_t{1} << 31;
constexpr uint32_t kMaxPngDimension = 1u << 20;
constexpr int kMaxJpegDimension = 65535;  // the JPEG format limit

constexpr uint8_t kPngSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};

bool IsLittleEndianHost() {
  const uint16_t probe = 1;
  uint8_t first;
  std::memcpy(&first, &probe, 1);
  return first == 1;
}

absl::Status ErrnoStatus(int error_number, const std::string& message) {
  const std::string text = absl::StrCat(message, ": ", std::strerror(error_number));
  switch (error_number) {
    case ENOENT:
    case ENOTDIR:
      return absl::NotFoundError(text);
    case EACCES:
    case EPERM:
    case EROFS:
      return absl::PermissionDeniedError(text);
    default:
      return absl::InternalError(text);
  }
}

// ---------------------------------------------------------------------------------------------------------
// libpng. Its errors longjmp out of the library, and longjmp must not skip C++ destructors, so each
// setjmp-ing function below only holds trivially destructible locals; the buffers it fills belong to the
// caller and are reached through pointers in a plain job struct.

struct PngErrorState {
  char message[256] = {0};
};

void PngErrorCallback(png_structp png, png_const_charp message) {
  auto* state = static_cast<PngErrorState*>(png_get_error_ptr(png));
  std::snprintf(state->message, sizeof(state->message), "%s", message);
  png_longjmp(png, 1);
}

// Warnings (unknown chunks, odd sRGB profiles) are not failures; stay quiet instead of writing to stderr.
void PngWarningCallback(png_structp, png_const_charp) {}

struct PngMemoryReader {
  const uint8_t* data;
  size_t size;
  size_t offset;
};

void PngReadCallback(png_structp png, png_bytep out, png_size_t length) {
  auto* reader = static_cast<PngMemoryReader*>(png_get_io_ptr(png));
  if (length > reader->size - reader->offset) png_error(png, "unexpected end of data (truncated file?)");
  std::memcpy(out, reader->data + reader->offset, length);
  reader->offset += length;
}

enum class PngTarget { kRgb8, kGray };

struct PngReadJob {
  const uint8_t* data = nullptr;
  size_t size = 0;
  PngTarget target = PngTarget::kRgb8;
  // Outputs: 8-bit samples go to `bytes`, 16-bit samples (kGray only) to `words`.
  std::vector<uint8_t>* bytes = nullptr;
  std::vector<uint16_t>* words = nullptr;
  int width = 0;
  int height = 0;
  int bit_depth = 0;
  PngErrorState error;
};

// Returns false with job->error set on failure.
bool RunPngRead(PngReadJob* job) {
  png_structp png =
      png_create_read_struct(PNG_LIBPNG_VER_STRING, &job->error, PngErrorCallback, PngWarningCallback);
  if (png == nullptr) {
    std::snprintf(job->error.message, sizeof(job->error.message), "cannot create the libpng reader");
    return false;
  }
  png_infop info = png_create_info_struct(png);
  if (info == nullptr) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    std::snprintf(job->error.message, sizeof(job->error.message), "cannot create the libpng info struct");
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    return false;
  }
  PngMemoryReader reader{job->data, job->size, 0};
  png_set_read_fn(png, &reader, PngReadCallback);
  png_set_user_limits(png, kMaxPngDimension, kMaxPngDimension);
  png_read_info(png, info);

  png_uint_32 width = 0, height = 0;
  int bit_depth = 0, color_type = 0;
  png_get_IHDR(png, info, &width, &height, &bit_depth, &color_type, nullptr, nullptr, nullptr);
  if (job->target == PngTarget::kRgb8) {
    png_set_expand(png);  // palette -> RGB, gray < 8 bits -> 8 bits, tRNS -> alpha (dropped below)
    if (bit_depth == 16) png_set_scale_16(png);
    png_set_strip_alpha(png);
    if ((color_type & PNG_COLOR_MASK_COLOR) == 0) png_set_gray_to_rgb(png);
  } else {
    if ((color_type & PNG_COLOR_MASK_COLOR) != 0) png_error(png, "expected a single-channel (gray) PNG");
    if (bit_depth < 8) png_set_expand_gray_1_2_4_to_8(png);
    png_set_strip_alpha(png);
    if (bit_depth == 16 && IsLittleEndianHost()) png_set_swap(png);  // PNG stores 16-bit big-endian
  }
  const int passes = png_set_interlace_handling(png);
  png_read_update_info(png, info);

  const int out_depth = png_get_bit_depth(png, info);
  const int out_channels = png_get_channels(png, info);
  const size_t row_bytes = png_get_rowbytes(png, info);
  const int expected_channels = job->target == PngTarget::kRgb8 ? 3 : 1;
  const int expected_depth = job->target == PngTarget::kRgb8 ? 8 : (bit_depth == 16 ? 16 : 8);
  if (out_channels != expected_channels || out_depth != expected_depth ||
      row_bytes != static_cast<size_t>(width) * expected_channels * (expected_depth / 8)) {
    png_error(png, "unsupported PNG layout");
  }
  if (static_cast<uint64_t>(row_bytes) * height > kMaxDecodedBytes) png_error(png, "image too large");

  job->width = static_cast<int>(width);
  job->height = static_cast<int>(height);
  job->bit_depth = out_depth;
  uint8_t* rows = nullptr;
  if (out_depth == 16) {
    job->words->resize(static_cast<size_t>(width) * height);
    rows = reinterpret_cast<uint8_t*>(job->words->data());
  } else {
    job->bytes->resize(row_bytes * height);
    rows = job->bytes->data();
  }
  for (int pass = 0; pass < passes; ++pass) {
    for (png_uint_32 y = 0; y < height; ++y) png_read_row(png, rows + row_bytes * y, nullptr);
  }
  png_read_end(png, nullptr);  // checks the remaining chunks (and so catches a file cut after the pixels)
  png_destroy_read_struct(&png, &info, nullptr);
  return true;
}

struct PngWriteJob {
  const uint8_t* pixels = nullptr;  // rows of width * channels samples, native byte order for 16 bits
  int width = 0;
  int height = 0;
  int channels = 0;
  int bit_depth = 0;
  int compression_level = 1;
  std::vector<uint8_t>* out = nullptr;
  PngErrorState error;
};

void PngWriteCallback(png_structp png, png_bytep data, png_size_t length) {
  auto* out = static_cast<std::vector<uint8_t>*>(png_get_io_ptr(png));
  out->insert(out->end(), data, data + length);
}

void PngFlushCallback(png_structp) {}

bool RunPngWrite(PngWriteJob* job) {
  png_structp png =
      png_create_write_struct(PNG_LIBPNG_VER_STRING, &job->error, PngErrorCallback, PngWarningCallback);
  if (png == nullptr) {
    std::snprintf(job->error.message, sizeof(job->error.message), "cannot create the libpng writer");
    return false;
  }
  png_infop info = png_create_info_struct(png);
  if (info == nullptr) {
    png_destroy_write_struct(&png, nullptr);
    std::snprintf(job->error.message, sizeof(job->error.message), "cannot create the libpng info struct");
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  png_set_write_fn(png, job->out, PngWriteCallback, PngFlushCallback);
  png_set_IHDR(png, info, job->width, job->height, job->bit_depth,
               job->channels == 3 ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, job->compression_level);
  // At fast levels a single cheap filter beats libpng's per-row adaptive choice (which tries all five);
  // the up filter suits smooth depth maps and photographs alike.
  if (job->compression_level <= 3) png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_UP);
  png_write_info(png, info);
  if (job->bit_depth == 16 && IsLittleEndianHost()) png_set_swap(png);
  const size_t row_bytes = static_cast<size_t>(job->width) * job->channels * (job->bit_depth / 8);
  for (int y = 0; y < job->height; ++y) {
    // libpng does not modify the row when no transformation needs a copy; its API is just not const.
    png_write_row(png, const_cast<png_bytep>(job->pixels + row_bytes * y));
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return true;
}

absl::StatusOr<std::vector<uint8_t>> EncodePng(const uint8_t* pixels, int width, int height, int channels,
                                               int bit_depth, int compression_level) {
  if (compression_level < 0 || compression_level > 9) {
    return absl::InvalidArgumentError(
        absl::StrCat("PNG compression level must be in [0, 9], got ", compression_level));
  }
  std::vector<uint8_t> out;
  out.reserve(static_cast<size_t>(width) * height * channels * (bit_depth / 8) / 2 + 1024);
  PngWriteJob job;
  job.pixels = pixels;
  job.width = width;
  job.height = height;
  job.channels = channels;
  job.bit_depth = bit_depth;
  job.compression_level = compression_level;
  job.out = &out;
  if (!RunPngWrite(&job)) {
    return absl::InternalError(absl::StrCat("PNG encoding failed: ", job.error.message));
  }
  return out;
}

absl::Status CheckImageSize(int width, int height, size_t samples, size_t channels, const char* what) {
  if (width <= 0 || height <= 0) {
    return absl::InvalidArgumentError(absl::StrFormat("%s has no pixels (%dx%d)", what, width, height));
  }
  if (samples != static_cast<size_t>(width) * height * channels) {
    return absl::InvalidArgumentError(absl::StrFormat("%s of %dx%d has %d samples, expected %d", what, width,
                                                      height, samples,
                                                      static_cast<size_t>(width) * height * channels));
  }
  return absl::OkStatus();
}

// ---------------------------------------------------------------------------------------------------------
// libjpeg-turbo. A handle per thread saves re-creating the codec for every frame; it is recreated after a
// failure so that no state from a broken stream carries over.

struct TjDeleter {
  void operator()(void* handle) const {
    if (handle != nullptr) tjDestroy(handle);
  }
};
using TjHandle = std::unique_ptr<void, TjDeleter>;

tjhandle ThreadDecompressor(bool reset) {
  thread_local TjHandle handle;
  if (reset) handle.reset();
  if (!handle) handle.reset(tjInitDecompress());
  return handle.get();
}

tjhandle ThreadCompressor(bool reset) {
  thread_local TjHandle handle;
  if (reset) handle.reset();
  if (!handle) handle.reset(tjInitCompress());
  return handle.get();
}

absl::StatusOr<RgbImage> DecodeJpeg(const uint8_t* data, size_t size, const std::string& name) {
  if (size > std::numeric_limits<unsigned long>::max()) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": JPEG too large"));
  }
  tjhandle tj = ThreadDecompressor(false);
  if (tj == nullptr) return absl::InternalError(absl::StrCat(name, ": cannot create the JPEG decoder"));
  int width = 0, height = 0, subsampling = 0, colorspace = 0;
  if (tjDecompressHeader3(tj, data, static_cast<unsigned long>(size), &width, &height, &subsampling,
                          &colorspace) != 0) {
    const std::string message = tjGetErrorStr2(tj);
    ThreadDecompressor(true);
    return absl::InvalidArgumentError(absl::StrCat(name, ": corrupt JPEG header: ", message));
  }
  if (width <= 0 || height <= 0 || width > kMaxJpegDimension || height > kMaxJpegDimension ||
      static_cast<uint64_t>(width) * height * 3 > kMaxDecodedBytes) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: unsupported JPEG size %dx%d", name, width, height));
  }
  RgbImage image(width, height);
  if (tjDecompress2(tj, data, static_cast<unsigned long>(size), image.pixels.data(), width, width * 3, height,
                    TJPF_RGB, 0) != 0) {
    const std::string message = tjGetErrorStr2(tj);
    const bool fatal = tjGetErrorCode(tj) == TJERR_FATAL;
    ThreadDecompressor(true);
    // libjpeg reports a cut-off stream only as a warning and pads the image with grey; that is a broken
    // file for us. Other warnings (e.g. stray bytes before a marker, common in camera JPEGs) leave a usable
    // image, as in other decoders.
    if (fatal || message.find("Premature end") != std::string::npos) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": corrupt JPEG data: ", message));
    }
  }
  return image;
}

absl::StatusOr<std::vector<uint8_t>> EncodeJpeg(const RgbImage& image, int quality) {
  if (quality < 1 || quality > 100) {
    return absl::InvalidArgumentError(absl::StrCat("JPEG quality must be in [1, 100], got ", quality));
  }
  if (image.width > kMaxJpegDimension || image.height > kMaxJpegDimension) {
    return absl::InvalidArgumentError(
        absl::StrFormat("image of %dx%d is too large for JPEG", image.width, image.height));
  }
  tjhandle tj = ThreadCompressor(false);
  if (tj == nullptr) return absl::InternalError("cannot create the JPEG encoder");
  const int subsampling = quality >= 90 ? TJSAMP_444 : TJSAMP_420;
  // Compress straight into a buffer of the worst-case size, so turbojpeg never reallocates.
  std::vector<uint8_t> out(tjBufSize(image.width, image.height, subsampling));
  unsigned char* buffer = out.data();
  unsigned long jpeg_size = out.size();
  if (tjCompress2(tj, image.pixels.data(), image.width, image.width * 3, image.height, TJPF_RGB, &buffer,
                  &jpeg_size, subsampling, quality, TJFLAG_NOREALLOC) != 0) {
    const std::string message = tjGetErrorStr2(tj);
    ThreadCompressor(true);
    return absl::InternalError(absl::StrCat("JPEG encoding failed: ", message));
  }
  out.resize(jpeg_size);
  return out;
}

std::string Lowercase(std::string text) {
  for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return text;
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------

absl::StatusOr<ImageFormat> DetectImageFormat(const uint8_t* data, size_t size, const std::string& name) {
  if (size == 0) return absl::InvalidArgumentError(absl::StrCat(name, ": empty file"));
  if (size >= sizeof(kPngSignature) && std::memcmp(data, kPngSignature, sizeof(kPngSignature)) == 0) {
    return ImageFormat::kPng;
  }
  if (size >= 3 && data[0] == 0xff && data[1] == 0xd8 && data[2] == 0xff) return ImageFormat::kJpeg;
  std::string head;
  for (size_t i = 0; i < std::min<size_t>(size, 8); ++i) absl::StrAppendFormat(&head, " %02x", data[i]);
  return absl::InvalidArgumentError(absl::StrCat(name, ": not a PNG or JPEG file (first bytes:", head, ")"));
}

absl::StatusOr<ImageFormat> ImageFormatFromExtension(const std::string& path) {
  const size_t dot = path.find_last_of('.');
  const size_t slash = path.find_last_of('/');
  const std::string extension = (dot == std::string::npos || (slash != std::string::npos && dot < slash))
                                    ? ""
                                    : Lowercase(path.substr(dot));
  if (extension == ".png") return ImageFormat::kPng;
  if (extension == ".jpg" || extension == ".jpeg") return ImageFormat::kJpeg;
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": unknown image extension '", extension, "' (expected .png, .jpg or .jpeg)"));
}

absl::StatusOr<RgbImage> DecodeRgb(const uint8_t* data, size_t size, const std::string& name) {
  ASSIGN_OR_RETURN(const ImageFormat format, DetectImageFormat(data, size, name));
  if (format == ImageFormat::kJpeg) return DecodeJpeg(data, size, name);
  std::vector<uint8_t> pixels;
  PngReadJob job;
  job.data = data;
  job.size = size;
  job.target = PngTarget::kRgb8;
  job.bytes = &pixels;
  if (!RunPngRead(&job)) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": cannot decode PNG: ", job.error.message));
  }
  RgbImage image;
  image.width = job.width;
  image.height = job.height;
  image.pixels = std::move(pixels);
  return image;
}

absl::StatusOr<RgbImage> ReadRgb(const std::string& path) {
  ASSIGN_OR_RETURN(const std::vector<uint8_t> bytes, ReadFileBytes(path));
  return DecodeRgb(bytes.data(), bytes.size(), path);
}

absl::StatusOr<std::vector<uint8_t>> EncodeRgbPng(const RgbImage& image, int compression_level) {
  RETURN_IF_ERROR(CheckImageSize(image.width, image.height, image.pixels.size(), 3, "RGB image"));
  return EncodePng(image.pixels.data(), image.width, image.height, 3, 8, compression_level);
}

absl::StatusOr<std::vector<uint8_t>> EncodeRgb(const RgbImage& image, ImageFormat format, int jpeg_quality) {
  RETURN_IF_ERROR(CheckImageSize(image.width, image.height, image.pixels.size(), 3, "RGB image"));
  if (format == ImageFormat::kPng) return EncodeRgbPng(image, 1);
  return EncodeJpeg(image, jpeg_quality);
}

absl::Status WriteRgb(const std::string& path, const RgbImage& image, int jpeg_quality) {
  ASSIGN_OR_RETURN(const ImageFormat format, ImageFormatFromExtension(path));
  absl::StatusOr<std::vector<uint8_t>> bytes = EncodeRgb(image, format, jpeg_quality);
  if (!bytes.ok()) {
    return absl::Status(bytes.status().code(), absl::StrCat(path, ": ", bytes.status().message()));
  }
  return WriteFileBytes(path, *bytes);
}

absl::StatusOr<Gray16Image> DecodeGray16Png(const uint8_t* data, size_t size, const std::string& name) {
  ASSIGN_OR_RETURN(const ImageFormat format, DetectImageFormat(data, size, name));
  if (format != ImageFormat::kPng) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": expected a 16-bit PNG, got a JPEG"));
  }
  std::vector<uint8_t> bytes;
  Gray16Image image;
  PngReadJob job;
  job.data = data;
  job.size = size;
  job.target = PngTarget::kGray;
  job.bytes = &bytes;
  job.words = &image.pixels;
  if (!RunPngRead(&job)) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": cannot decode PNG: ", job.error.message));
  }
  image.width = job.width;
  image.height = job.height;
  if (job.bit_depth == 8) image.pixels.assign(bytes.begin(), bytes.end());
  return image;
}

absl::StatusOr<Gray16Image> ReadGray16Png(const std::string& path) {
  ASSIGN_OR_RETURN(const std::vector<uint8_t> bytes, ReadFileBytes(path));
  return DecodeGray16Png(bytes.data(), bytes.size(), path);
}

absl::StatusOr<std::vector<uint8_t>> EncodeGray16Png(const Gray16Image& image, int compression_level) {
  RETURN_IF_ERROR(CheckImageSize(image.width, image.height, image.pixels.size(), 1, "16-bit image"));
  return EncodePng(reinterpret_cast<const uint8_t*>(image.pixels.data()), image.width, image.height, 1, 16,
                   compression_level);
}

absl::Status WriteGray16Png(const std::string& path, const Gray16Image& image, int compression_level) {
  absl::StatusOr<std::vector<uint8_t>> bytes = EncodeGray16Png(image, compression_level);
  if (!bytes.ok()) {
    return absl::Status(bytes.status().code(), absl::StrCat(path, ": ", bytes.status().message()));
  }
  return WriteFileBytes(path, *bytes);
}

namespace {
absl::Status CheckUnitsPerMeter(double units_per_meter) {
  if (!std::isfinite(units_per_meter) || units_per_meter <= 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("depth units_per_meter must be finite and > 0, got ", units_per_meter));
  }
  return absl::OkStatus();
}
}  // namespace

absl::StatusOr<Gray16Image> DepthToGray16(const DepthImage& depth, double units_per_meter) {
  RETURN_IF_ERROR(CheckUnitsPerMeter(units_per_meter));
  RETURN_IF_ERROR(CheckImageSize(depth.width, depth.height, depth.meters.size(), 1, "depth image"));
  Gray16Image image;
  image.width = depth.width;
  image.height = depth.height;
  image.pixels.resize(depth.meters.size());
  for (size_t i = 0; i < depth.meters.size(); ++i) {
    const double units = static_cast<double>(depth.meters[i]) * units_per_meter + 0.5;
    // The comparison is false for NaN, so NaN lands on 0 with negatives and overflows.
    image.pixels[i] = (units >= 1.0 && units < 65536.0) ? static_cast<uint16_t>(units) : 0;
  }
  return image;
}

absl::StatusOr<DepthImage> Gray16ToDepth(const Gray16Image& image, double units_per_meter) {
  RETURN_IF_ERROR(CheckUnitsPerMeter(units_per_meter));
  RETURN_IF_ERROR(CheckImageSize(image.width, image.height, image.pixels.size(), 1, "16-bit image"));
  // One division per possible value, exact to the float, instead of one per pixel.
  std::vector<float> meters_of_units(65536);
  for (int v = 0; v < 65536; ++v) meters_of_units[v] = static_cast<float>(v / units_per_meter);
  DepthImage depth(image.width, image.height);
  for (size_t i = 0; i < image.pixels.size(); ++i) depth.meters[i] = meters_of_units[image.pixels[i]];
  return depth;
}

absl::StatusOr<DepthImage> ReadDepthPng(const std::string& path, double units_per_meter) {
  if (!CheckUnitsPerMeter(units_per_meter).ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": ", CheckUnitsPerMeter(units_per_meter).message()));
  }
  ASSIGN_OR_RETURN(const Gray16Image image, ReadGray16Png(path));
  return Gray16ToDepth(image, units_per_meter);
}

absl::Status WriteDepthPng(const std::string& path, const DepthImage& depth, double units_per_meter,
                           int compression_level) {
  absl::StatusOr<Gray16Image> image = DepthToGray16(depth, units_per_meter);
  if (!image.ok()) {
    return absl::Status(image.status().code(), absl::StrCat(path, ": ", image.status().message()));
  }
  return WriteGray16Png(path, *image, compression_level);
}

absl::StatusOr<std::vector<uint8_t>> ReadFileBytes(const std::string& path) {
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (file == nullptr) return ErrnoStatus(errno, absl::StrCat(path, ": cannot open"));
  std::vector<uint8_t> bytes;
  // Read in chunks rather than trusting a seek-derived size, so pipes and files that change also work.
  size_t used = 0;
  if (std::fseek(file, 0, SEEK_END) == 0) {
    const long size = std::ftell(file);
    if (size > 0) bytes.resize(static_cast<size_t>(size) + 1);
    std::rewind(file);
  }
  while (true) {
    if (used == bytes.size()) bytes.resize(std::max<size_t>(bytes.size() * 2, 1 << 16));
    const size_t got = std::fread(bytes.data() + used, 1, bytes.size() - used, file);
    used += got;
    if (got == 0) break;
  }
  const bool failed = std::ferror(file) != 0;
  const int error_number = errno;
  std::fclose(file);
  if (failed) return ErrnoStatus(error_number, absl::StrCat(path, ": read error"));
  bytes.resize(used);
  return bytes;
}

absl::Status WriteFileBytes(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::FILE* file = std::fopen(path.c_str(), "wb");
  if (file == nullptr) return ErrnoStatus(errno, absl::StrCat(path, ": cannot open for writing"));
  const size_t written = bytes.empty() ? 0 : std::fwrite(bytes.data(), 1, bytes.size(), file);
  const int write_errno = errno;
  const bool close_failed = std::fclose(file) != 0;
  if (written != bytes.size()) return ErrnoStatus(write_errno, absl::StrCat(path, ": write error"));
  if (close_failed) return ErrnoStatus(errno, absl::StrCat(path, ": write error on close"));
  return absl::OkStatus();
}

}  // namespace hislam
