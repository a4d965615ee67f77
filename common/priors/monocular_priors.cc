#include "common/priors/monocular_priors.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "common/core/status_macros.h"
#include "common/io/image_codec.h"

namespace hislam {
namespace {

namespace fs = std::filesystem;

bool Exists(const fs::path& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec);
}

// The file of one kind for a frame: <stem>.png / .npy, else the six-digit index; empty when none exists.
fs::path FindFile(const fs::path& folder, const std::string& stem, int64_t index) {
  const std::string fallback = absl::StrFormat("%06d", index);
  for (const std::string& name : {stem, fallback}) {
    if (name.empty()) continue;
    for (const char* extension : {".png", ".npy"}) {
      const fs::path candidate = folder / (name + extension);
      if (Exists(candidate)) return candidate;
    }
  }
  return {};
}

absl::Status ReadDepthFile(const fs::path& path, const PriorFolderOptions& options, MonocularPriors* out) {
  std::vector<float> values;
  int width = 0, height = 0;
  if (path.extension() == ".png") {
    ASSIGN_OR_RETURN(DepthImage depth, ReadDepthPng(path.string(), options.depth_units));
    width = depth.width;
    height = depth.height;
    values = std::move(depth.meters);
  } else {
    ASSIGN_OR_RETURN(NpyArray array, ReadNpy(path.string()));
    if (array.shape.size() != 2) {
      return absl::InvalidArgumentError(absl::StrCat(path.string(), ": a depth prior must be a 2-D array"));
    }
    height = static_cast<int>(array.shape[0]);
    width = static_cast<int>(array.shape[1]);
    values = std::move(array.values);
  }
  if (width > 0 && height > 0 && out->width > 0 && (width != out->width || height != out->height)) {
    return absl::InvalidArgumentError(absl::StrCat(path.string(), ": ", width, "x", height,
                                                   " differs from the normal prior's ", out->width, "x",
                                                   out->height));
  }
  for (float& v : values) {
    if (!std::isfinite(v) || v <= 0.0f) {
      v = 0.0f;
    } else if (!options.inverse_depth) {
      v = 1.0f / v;
    }
  }
  out->width = width;
  out->height = height;
  out->inverse_depth = std::move(values);
  return absl::OkStatus();
}

absl::Status ReadNormalFile(const fs::path& path, MonocularPriors* out) {
  std::vector<float> normals;
  int width = 0, height = 0;
  if (path.extension() == ".png") {
    ASSIGN_OR_RETURN(RgbImage rgb, ReadRgb(path.string()));
    width = rgb.width;
    height = rgb.height;
    normals.resize(rgb.pixels.size());
    for (size_t i = 0; i < rgb.pixels.size(); ++i) normals[i] = rgb.pixels[i] / 127.5f - 1.0f;
  } else {
    ASSIGN_OR_RETURN(NpyArray array, ReadNpy(path.string()));
    if (array.shape.size() != 3 || array.shape[2] != 3) {
      return absl::InvalidArgumentError(absl::StrCat(path.string(), ": a normal prior must be [H, W, 3]"));
    }
    height = static_cast<int>(array.shape[0]);
    width = static_cast<int>(array.shape[1]);
    normals = std::move(array.values);
  }
  // Renormalise (8-bit quantisation leaves |n| up to about 1 % off); near-zero vectors mark no prior.
  for (size_t p = 0; p + 2 < normals.size(); p += 3) {
    const float norm = std::sqrt(normals[p] * normals[p] + normals[p + 1] * normals[p + 1] +
                                 normals[p + 2] * normals[p + 2]);
    const bool valid = std::isfinite(norm) && norm > 0.5f;
    for (int c = 0; c < 3; ++c) normals[p + c] = valid ? normals[p + c] / norm : 0.0f;
  }
  out->width = width;
  out->height = height;
  out->normals = std::move(normals);
  return absl::OkStatus();
}

}  // namespace

absl::Status MonocularPriors::Validate() const {
  if (width < 0 || height < 0) return absl::InvalidArgumentError("MonocularPriors: negative size");
  if (has_depth() && inverse_depth.size() != PixelCount()) {
    return absl::InvalidArgumentError(absl::StrCat("MonocularPriors: ", inverse_depth.size(),
                                                   " inverse depths for ", width, "x", height, " pixels"));
  }
  if (has_normals() && normals.size() != 3 * PixelCount()) {
    return absl::InvalidArgumentError(absl::StrCat("MonocularPriors: ", normals.size(), " normal values for ",
                                                   width, "x", height, " pixels"));
  }
  for (float v : inverse_depth) {
    if (!std::isfinite(v) || v < 0.0f) {
      return absl::InvalidArgumentError("MonocularPriors: inverse depths must be finite and >= 0");
    }
  }
  for (size_t p = 0; p + 2 < normals.size(); p += 3) {
    const double n = std::sqrt(double{normals[p]} * normals[p] + double{normals[p + 1]} * normals[p + 1] +
                               double{normals[p + 2]} * normals[p + 2]);
    if (!std::isfinite(n) || (n != 0.0 && std::abs(n - 1.0) > 0.01)) {
      return absl::InvalidArgumentError("MonocularPriors: normals must be unit vectors or zero");
    }
  }
  return absl::OkStatus();
}

absl::Status PriorFolderOptions::Validate() const {
  if (!(depth_units > 0.0) || !std::isfinite(depth_units)) {
    return absl::InvalidArgumentError("PriorFolderOptions::depth_units must be finite and > 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<MonocularPriors> ReadPriorFolderFrame(const std::string& dir, const std::string& stem,
                                                     int64_t index, const PriorFolderOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    return absl::NotFoundError(absl::StrCat("prior folder ", dir, " not found"));
  MonocularPriors priors;
  const fs::path normal = FindFile(fs::path(dir) / "normal", stem, index);
  if (!normal.empty()) RETURN_IF_ERROR(ReadNormalFile(normal, &priors));
  const fs::path depth = FindFile(fs::path(dir) / "depth", stem, index);
  if (!depth.empty()) RETURN_IF_ERROR(ReadDepthFile(depth, options, &priors));
  RETURN_IF_ERROR(priors.Validate());
  return priors;
}

absl::Status WritePriorFolderFrame(const std::string& dir, const std::string& stem,
                                   const MonocularPriors& priors, const PriorFolderOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  RETURN_IF_ERROR(priors.Validate());
  std::error_code ec;
  if (priors.has_depth()) {
    fs::create_directories(fs::path(dir) / "depth", ec);
    if (ec) return absl::InternalError(absl::StrCat("cannot create ", dir, "/depth: ", ec.message()));
    DepthImage depth(priors.width, priors.height);
    const double limit = 65535.0 / options.depth_units;
    for (size_t p = 0; p < priors.PixelCount(); ++p) {
      const float d = priors.inverse_depth[p];
      if (d <= 0.0f) continue;
      const double value = options.inverse_depth ? d : 1.0 / d;
      if (value > limit) {
        return absl::OutOfRangeError(absl::StrCat("prior depth ", value, " exceeds the 16-bit range ", limit,
                                                  " at depth_units ", options.depth_units));
      }
      depth.meters[p] = static_cast<float>(value);
    }
    RETURN_IF_ERROR(
        WriteDepthPng((fs::path(dir) / "depth" / (stem + ".png")).string(), depth, options.depth_units));
  }
  if (priors.has_normals()) {
    fs::create_directories(fs::path(dir) / "normal", ec);
    if (ec) return absl::InternalError(absl::StrCat("cannot create ", dir, "/normal: ", ec.message()));
    RgbImage rgb(priors.width, priors.height);
    for (size_t i = 0; i < priors.normals.size(); ++i) {
      rgb.pixels[i] =
          static_cast<uint8_t>(std::clamp(std::lround((priors.normals[i] + 1.0f) * 127.5f), 0L, 255L));
    }
    RETURN_IF_ERROR(WriteRgb((fs::path(dir) / "normal" / (stem + ".png")).string(), rgb));
  }
  return absl::OkStatus();
}

absl::StatusOr<MonocularPriors> ResizePriors(const MonocularPriors& priors, int width, int height) {
  RETURN_IF_ERROR(priors.Validate());
  if (width <= 0 || height <= 0) return absl::InvalidArgumentError("ResizePriors: non-positive size");
  MonocularPriors out;
  out.width = width;
  out.height = height;
  if (priors.PixelCount() == 0) return out;
  const double sx = static_cast<double>(width) / priors.width,
               sy = static_cast<double>(height) / priors.height;
  auto source = [&](int x, int y) {
    const int u = std::min(priors.width - 1, static_cast<int>(std::floor((x + 0.5) / sx)));
    const int v = std::min(priors.height - 1, static_cast<int>(std::floor((y + 0.5) / sy)));
    return static_cast<size_t>(v) * priors.width + u;
  };
  if (priors.has_depth()) out.inverse_depth.resize(out.PixelCount());
  if (priors.has_normals()) out.normals.resize(3 * out.PixelCount());
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const size_t from = source(x, y), to = static_cast<size_t>(y) * width + x;
      if (priors.has_depth()) out.inverse_depth[to] = priors.inverse_depth[from];
      if (priors.has_normals()) {
        for (int c = 0; c < 3; ++c) out.normals[3 * to + c] = priors.normals[3 * from + c];
      }
    }
  }
  return out;
}

absl::StatusOr<MonocularPriors> ApplyResize(const MonocularPriors& priors, const ResizeGeometry& geometry) {
  ASSIGN_OR_RETURN(MonocularPriors resized,
                   ResizePriors(priors, geometry.resized_width, geometry.resized_height));
  MonocularPriors out;
  out.width = geometry.output_width;
  out.height = geometry.output_height;
  if (resized.has_depth()) out.inverse_depth.resize(out.PixelCount());
  if (resized.has_normals()) out.normals.resize(3 * out.PixelCount());
  for (int y = 0; y < out.height; ++y) {
    for (int x = 0; x < out.width; ++x) {
      const size_t from = static_cast<size_t>(y + geometry.crop_y) * resized.width + (x + geometry.crop_x);
      const size_t to = static_cast<size_t>(y) * out.width + x;
      if (resized.has_depth()) out.inverse_depth[to] = resized.inverse_depth[from];
      if (resized.has_normals()) {
        for (int c = 0; c < 3; ++c) out.normals[3 * to + c] = resized.normals[3 * from + c];
      }
    }
  }
  return out;
}

absl::StatusOr<NpyArray> ReadNpy(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto corrupt = [&](const std::string& why) { return absl::DataLossError(absl::StrCat(path, ": ", why)); };
  if (bytes.size() < 10 || bytes.compare(0, 6, "\x93NUMPY") != 0) return corrupt("not a .npy file");
  const int major = static_cast<unsigned char>(bytes[6]);
  size_t header_length = 0, offset = 0;
  if (major == 1) {
    header_length = static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
    offset = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) return corrupt("truncated header");
    header_length = 0;
    for (int b = 3; b >= 0; --b)
      header_length = (header_length << 8) | static_cast<unsigned char>(bytes[8 + b]);
    offset = 12;
  } else {
    return corrupt(absl::StrCat("unsupported .npy version ", major));
  }
  if (offset + header_length > bytes.size()) return corrupt("truncated header");
  const std::string header = bytes.substr(offset, header_length);
  auto field = [&](const std::string& key) -> std::string {
    const size_t at = header.find("'" + key + "'");
    if (at == std::string::npos) return {};
    const size_t colon = header.find(':', at);
    return colon == std::string::npos ? std::string() : header.substr(colon + 1);
  };
  const std::string descr = field("descr"), order = field("fortran_order"), shape_text = field("shape");
  int element = 0;
  if (absl::StartsWith(absl::StripLeadingAsciiWhitespace(descr), "'<f4'")) element = 4;
  if (absl::StartsWith(absl::StripLeadingAsciiWhitespace(descr), "'<f8'")) element = 8;
  if (element == 0) return corrupt("only little-endian float32 (<f4) or float64 (<f8) arrays are supported");
  if (!absl::StartsWith(absl::StripLeadingAsciiWhitespace(order), "False")) {
    return corrupt("Fortran-order arrays are not supported (save with np.ascontiguousarray)");
  }
  const size_t open = shape_text.find('('), close = shape_text.find(')');
  if (open == std::string::npos || close == std::string::npos) return corrupt("no shape in the header");
  NpyArray array;
  int64_t count = 1;
  for (absl::string_view part : absl::StrSplit(shape_text.substr(open + 1, close - open - 1), ',')) {
    part = absl::StripAsciiWhitespace(part);
    if (part.empty()) continue;
    int64_t dim = 0;
    if (!absl::SimpleAtoi(part, &dim) || dim < 0) return corrupt("bad shape in the header");
    array.shape.push_back(dim);
    count *= dim;
  }
  const size_t data = offset + header_length;
  if (bytes.size() - data < static_cast<size_t>(count) * element) return corrupt("truncated data");
  array.values.resize(count);
  for (int64_t i = 0; i < count; ++i) {
    if (element == 4) {
      float v;
      std::memcpy(&v, bytes.data() + data + 4 * i, 4);
      array.values[i] = v;
    } else {
      double v;
      std::memcpy(&v, bytes.data() + data + 8 * i, 8);
      array.values[i] = static_cast<float>(v);
    }
  }
  return array;
}

absl::Status WriteNpy(const std::string& path, const NpyArray& array) {
  int64_t count = 1;
  std::string shape;
  for (int64_t d : array.shape) {
    count *= d;
    absl::StrAppend(&shape, d, ",");
    if (array.shape.size() > 1) shape += " ";
  }
  if (count != static_cast<int64_t>(array.values.size())) {
    return absl::InvalidArgumentError("WriteNpy: shape and value count differ");
  }
  std::string header = absl::StrCat("{'descr': '<f4', 'fortran_order': False, 'shape': (",
                                    absl::StripTrailingAsciiWhitespace(shape), "), }");
  // Pad so that the data starts at a multiple of 64 bytes, ending the header with a newline.
  while ((10 + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::ofstream out(path, std::ios::binary);
  if (!out) return absl::InternalError(absl::StrCat(path, ": cannot write"));
  out.write("\x93NUMPY\x01\x00", 8);
  const uint16_t length = static_cast<uint16_t>(header.size());
  const char length_bytes[2] = {static_cast<char>(length & 0xff), static_cast<char>(length >> 8)};
  out.write(length_bytes, 2);
  out.write(header.data(), static_cast<std::streamsize>(header.size()));
  out.write(reinterpret_cast<const char*>(array.values.data()),
            static_cast<std::streamsize>(array.values.size() * sizeof(float)));
  if (!out) return absl::InternalError(absl::StrCat(path, ": write failed"));
  return absl::OkStatus();
}

}  // namespace hislam
