#include "common/io/ply_io.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <system_error>
#include <type_traits>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "common/core/status_macros.h"
#include "common/io/image_codec.h"

namespace hislam {
namespace {

// ---------------------------------------------------------------------------------------------------------
// Header model.

enum class PlyFormat { kAscii, kBinaryLittleEndian, kBinaryBigEndian };
enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;  // the item type for lists
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;  // lists only
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

struct PlyHeader {
  PlyFormat format = PlyFormat::kAscii;
  std::vector<PlyElement> elements;
  size_t body_offset = 0;  // first byte after the end_header line
};

bool ParsePlyType(absl::string_view name, PlyType* type) {
  struct Entry {
    const char* name;
    PlyType type;
  };
  static constexpr Entry kTypes[] = {
      {"char", PlyType::kInt8},       {"int8", PlyType::kInt8},       {"uchar", PlyType::kUint8},
      {"uint8", PlyType::kUint8},     {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16},   {"uint16", PlyType::kUint16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},     {"uint", PlyType::kUint32},     {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32},   {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64},
  };
  for (const Entry& entry : kTypes) {
    if (name == entry.name) {
      *type = entry.type;
      return true;
    }
  }
  return false;
}

size_t TypeSize(PlyType type) {
  switch (type) {
    case PlyType::kInt8:
    case PlyType::kUint8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUint16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUint32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 0;
}

bool IsIntegerType(PlyType type) { return type != PlyType::kFloat32 && type != PlyType::kFloat64; }

absl::string_view StripCarriageReturn(absl::string_view line) {
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  return line;
}

absl::StatusOr<PlyHeader> ParseHeader(const uint8_t* data, size_t size, const std::string& path) {
  const absl::string_view content(reinterpret_cast<const char*>(data), size);
  PlyHeader header;
  bool have_format = false;
  size_t line_start = 0;
  for (int line_number = 1;; ++line_number) {
    const size_t line_end = content.find('\n', line_start);
    if (line_end == absl::string_view::npos) {
      return absl::InvalidArgumentError(
          line_number == 1 ? absl::StrCat(path, ": not a PLY file (empty or no line break)")
                           : absl::StrCat(path, ": PLY header has no end_header line (truncated file?)"));
    }
    const absl::string_view line = StripCarriageReturn(content.substr(line_start, line_end - line_start));
    line_start = line_end + 1;
    const auto error = [&](absl::string_view what) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ":", line_number, ": ", what, " in PLY header line '", line, "'"));
    };
    if (line_number == 1) {
      if (line != "ply") {
        return absl::InvalidArgumentError(absl::StrCat(path, ": not a PLY file (no 'ply' magic)"));
      }
      continue;
    }
    const std::vector<absl::string_view> tokens =
        absl::StrSplit(line, absl::ByAnyChar(" \t"), absl::SkipEmpty());
    if (tokens.empty()) continue;
    const absl::string_view keyword = tokens[0];
    if (keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "end_header") {
      header.body_offset = line_start;
      break;
    }
    if (keyword == "format") {
      if (tokens.size() != 3) return error("expected 'format <type> <version>'");
      if (tokens[1] == "ascii") {
        header.format = PlyFormat::kAscii;
      } else if (tokens[1] == "binary_little_endian") {
        header.format = PlyFormat::kBinaryLittleEndian;
      } else if (tokens[1] == "binary_big_endian") {
        header.format = PlyFormat::kBinaryBigEndian;
      } else {
        return error("unknown format");
      }
      if (tokens[2] != "1.0" && tokens[2] != "1") return error("unsupported version");
      have_format = true;
    } else if (keyword == "element") {
      PlyElement element;
      if (tokens.size() != 3) return error("expected 'element <name> <count>'");
      element.name = std::string(tokens[1]);
      const auto result =
          std::from_chars(tokens[2].data(), tokens[2].data() + tokens[2].size(), element.count);
      if (result.ec != std::errc() || result.ptr != tokens[2].data() + tokens[2].size()) {
        return error("bad element count");
      }
      header.elements.push_back(std::move(element));
    } else if (keyword == "property") {
      if (header.elements.empty()) return error("property before any element");
      PlyProperty property;
      if (tokens.size() == 5 && tokens[1] == "list") {
        property.is_list = true;
        if (!ParsePlyType(tokens[2], &property.count_type) || !ParsePlyType(tokens[3], &property.type)) {
          return error("unknown type");
        }
        if (!IsIntegerType(property.count_type)) return error("list count type must be an integer type");
        property.name = std::string(tokens[4]);
      } else if (tokens.size() == 3 && tokens[1] != "list") {
        if (!ParsePlyType(tokens[1], &property.type)) return error("unknown type");
        property.name = std::string(tokens[2]);
      } else {
        return error("expected 'property <type> <name>' or 'property list <count type> <type> <name>'");
      }
      header.elements.back().properties.push_back(std::move(property));
    } else {
      return error("unknown keyword");
    }
  }
  if (!have_format) return absl::InvalidArgumentError(absl::StrCat(path, ": PLY header has no format line"));
  return header;
}

// ---------------------------------------------------------------------------------------------------------
// Body readers: the same interface over binary (either byte order) and ascii data, so the element walk below
// is written once. Both return false at the end of the data or on a malformed value.

bool IsLittleEndianHost() {
  const uint16_t probe = 1;
  uint8_t first;
  std::memcpy(&first, &probe, 1);
  return first == 1;
}

template <typename T>
T LoadSwapped(const uint8_t* p, bool swap) {
  uint8_t raw[sizeof(T)];
  std::memcpy(raw, p, sizeof(T));
  if (swap) std::reverse(raw, raw + sizeof(T));
  T value;
  std::memcpy(&value, raw, sizeof(T));
  return value;
}

class BinaryReader {
 public:
  BinaryReader(const uint8_t* begin, const uint8_t* end, bool big_endian)
      : p_(begin), end_(end), swap_(big_endian == IsLittleEndianHost()) {}

  size_t remaining() const { return static_cast<size_t>(end_ - p_); }
  bool Skip(size_t bytes) {
    if (bytes > remaining()) return false;
    p_ += bytes;
    return true;
  }

  bool Read(PlyType type, double* value) {
    const size_t size = TypeSize(type);
    if (size > remaining()) return false;
    switch (type) {
      case PlyType::kInt8:
        *value = static_cast<int8_t>(*p_);
        break;
      case PlyType::kUint8:
        *value = *p_;
        break;
      case PlyType::kInt16:
        *value = LoadSwapped<int16_t>(p_, swap_);
        break;
      case PlyType::kUint16:
        *value = LoadSwapped<uint16_t>(p_, swap_);
        break;
      case PlyType::kInt32:
        *value = LoadSwapped<int32_t>(p_, swap_);
        break;
      case PlyType::kUint32:
        *value = LoadSwapped<uint32_t>(p_, swap_);
        break;
      case PlyType::kFloat32:
        *value = LoadSwapped<float>(p_, swap_);
        break;
      case PlyType::kFloat64:
        *value = LoadSwapped<double>(p_, swap_);
        break;
    }
    p_ += size;
    return true;
  }

  bool SkipValues(PlyType type, uint64_t n) {
    const uint64_t size = TypeSize(type);
    if (n > remaining() / size) return false;
    p_ += n * size;
    return true;
  }

 private:
  const uint8_t* p_;
  const uint8_t* end_;
  bool swap_;
};

class AsciiReader {
 public:
  AsciiReader(const uint8_t* begin, const uint8_t* end)
      : p_(reinterpret_cast<const char*>(begin)), end_(reinterpret_cast<const char*>(end)) {}

  size_t remaining() const { return static_cast<size_t>(end_ - p_); }

  bool Read(PlyType type, double* value) {
    while (p_ < end_ && IsSpace(*p_)) ++p_;
    const char* start = p_;
    while (p_ < end_ && !IsSpace(*p_)) ++p_;
    if (p_ == start) return false;
    const char* first = start;
    if (*first == '+' && p_ - first > 1 && first[1] != '-') ++first;
    const auto result = std::from_chars(first, p_, *value);
    if (result.ec != std::errc() || result.ptr != p_) return false;
    // Integer-typed fields must hold integers (an index of 2.5 is corruption, not something to round).
    return !IsIntegerType(type) ||
           (std::isfinite(*value) && *value == std::floor(*value) && std::fabs(*value) <= 9007199254740992.0);
  }

  bool SkipValues(PlyType type, uint64_t n) {
    double unused;
    for (uint64_t i = 0; i < n; ++i) {
      if (!Read(type, &unused)) return false;
    }
    return true;
  }

 private:
  static bool IsSpace(char c) {
    return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v';
  }
  const char* p_;
  const char* end_;
};

// ---------------------------------------------------------------------------------------------------------
// What each property means to us.

enum class VertexRole { kNone, kX, kY, kZ, kRed, kGreen, kBlue, kNx, kNy, kNz };

VertexRole RoleOf(const std::string& name) {
  if (name == "x") return VertexRole::kX;
  if (name == "y") return VertexRole::kY;
  if (name == "z") return VertexRole::kZ;
  if (name == "red" || name == "r" || name == "diffuse_red") return VertexRole::kRed;
  if (name == "green" || name == "g" || name == "diffuse_green") return VertexRole::kGreen;
  if (name == "blue" || name == "b" || name == "diffuse_blue") return VertexRole::kBlue;
  if (name == "nx" || name == "normal_x") return VertexRole::kNx;
  if (name == "ny" || name == "normal_y") return VertexRole::kNy;
  if (name == "nz" || name == "normal_z") return VertexRole::kNz;
  return VertexRole::kNone;
}

uint8_t ColorToByte(double value, PlyType type) {
  double scaled;
  switch (type) {
    case PlyType::kFloat32:
    case PlyType::kFloat64:
      scaled = value * 255.0;  // [0, 1]
      break;
    case PlyType::kInt16:
    case PlyType::kUint16:
      scaled = value / 257.0;  // [0, 65535]
      break;
    default:
      scaled = value;  // [0, 255]
      break;
  }
  if (!(scaled > 0.0)) return 0;  // also NaN
  if (scaled >= 255.0) return 255;
  return static_cast<uint8_t>(scaled + 0.5);
}

struct ElementPlan {
  bool is_vertex = false;
  bool is_face = false;
  std::vector<VertexRole> roles;  // per property, vertex element only
  int face_list = -1;             // index of the vertex index list, face element only
  bool has_colors = false;
  bool has_normals = false;
  PlyType color_type = PlyType::kUint8;
};

absl::StatusOr<std::vector<ElementPlan>> PlanElements(const PlyHeader& header, const std::string& path) {
  std::vector<ElementPlan> plans(header.elements.size());
  bool seen_vertex = false, seen_face = false;
  for (size_t e = 0; e < header.elements.size(); ++e) {
    const PlyElement& element = header.elements[e];
    ElementPlan& plan = plans[e];
    if (element.name == "vertex" && !seen_vertex) {
      seen_vertex = true;
      plan.is_vertex = true;
      plan.roles.assign(element.properties.size(), VertexRole::kNone);
      bool seen[10] = {false};
      for (size_t p = 0; p < element.properties.size(); ++p) {
        const VertexRole role = RoleOf(element.properties[p].name);
        // The first of several aliases wins (e.g. red before diffuse_red); lists are never coordinates.
        if (role == VertexRole::kNone || element.properties[p].is_list || seen[static_cast<int>(role)]) {
          continue;
        }
        seen[static_cast<int>(role)] = true;
        plan.roles[p] = role;
        if (role == VertexRole::kRed) plan.color_type = element.properties[p].type;
      }
      const auto has = [&](VertexRole role) { return seen[static_cast<int>(role)]; };
      if (!has(VertexRole::kX) || !has(VertexRole::kY) || !has(VertexRole::kZ)) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": PLY vertex element lacks x, y or z"));
      }
      plan.has_colors = has(VertexRole::kRed) && has(VertexRole::kGreen) && has(VertexRole::kBlue);
      plan.has_normals = has(VertexRole::kNx) && has(VertexRole::kNy) && has(VertexRole::kNz);
      if (element.count > static_cast<uint64_t>(std::numeric_limits<int>::max())) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": too many vertices (", element.count, ")"));
      }
    } else if (element.name == "face" && !seen_face) {
      seen_face = true;
      plan.is_face = true;
      for (size_t p = 0; p < element.properties.size(); ++p) {
        const PlyProperty& property = element.properties[p];
        if (property.is_list && (property.name == "vertex_indices" || property.name == "vertex_index")) {
          if (!IsIntegerType(property.type)) {
            return absl::InvalidArgumentError(
                absl::StrCat(path, ": PLY face property ", property.name, " must have an integer type"));
          }
          plan.face_list = static_cast<int>(p);
          break;
        }
      }
      if (plan.face_list < 0 && element.count > 0) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": PLY face element has no vertex_indices / vertex_index list"));
      }
    }
  }
  if (!seen_vertex) return absl::InvalidArgumentError(absl::StrCat(path, ": PLY file has no vertex element"));
  return plans;
}

// Smallest encoded size of one record, to reject counts the remaining data cannot hold before allocating.
size_t MinRecordBytes(const PlyElement& element, bool binary) {
  size_t bytes = 0;
  for (const PlyProperty& property : element.properties) {
    bytes += binary ? TypeSize(property.is_list ? property.count_type : property.type) : 2;  // digit + space
  }
  return bytes;
}

template <typename Reader>
absl::Status ReadBody(Reader& reader, const PlyHeader& header, const std::vector<ElementPlan>& plans,
                      bool binary, const std::string& path, TriangleMesh* mesh) {
  std::vector<int64_t> polygon;
  for (size_t e = 0; e < header.elements.size(); ++e) {
    const PlyElement& element = header.elements[e];
    const ElementPlan& plan = plans[e];
    const auto truncated = [&](uint64_t record) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": PLY data ends early or is malformed in element '", element.name, "' (record ",
                       record, " of ", element.count, ")"));
    };
    // Ascii: the last value of the file needs no separator after it.
    const size_t min_bytes = MinRecordBytes(element, binary);
    const size_t available = reader.remaining() + (binary ? 0 : 1);
    if (min_bytes > 0 && element.count > available / min_bytes) return truncated(available / min_bytes);

    if (!plan.is_vertex && !plan.is_face) {
      // Elements we do not use (edges, materials, ...) are still read value by value so that their lists
      // are stepped over correctly; fixed-size binary records are jumped over at once.
      bool fixed = binary;
      for (const PlyProperty& property : element.properties) fixed = fixed && !property.is_list;
      if constexpr (std::is_same_v<Reader, BinaryReader>) {
        if (fixed) {
          if (!reader.Skip(element.count * min_bytes)) return truncated(0);
          continue;
        }
      }
    }
    if (plan.is_vertex) {
      mesh->vertices.resize(element.count);
      if (plan.has_colors) mesh->colors.resize(element.count);
      if (plan.has_normals) mesh->normals.resize(element.count);
    }
    if (plan.is_face) mesh->faces.reserve(element.count);

    for (uint64_t record = 0; record < element.count; ++record) {
      double rgb[3] = {0, 0, 0};
      for (size_t p = 0; p < element.properties.size(); ++p) {
        const PlyProperty& property = element.properties[p];
        double value = 0.0;
        if (property.is_list) {
          if (!reader.Read(property.count_type, &value) || value < 0) return truncated(record);
          const uint64_t n = static_cast<uint64_t>(value);
          if (plan.is_face && static_cast<int>(p) == plan.face_list) {
            polygon.clear();
            for (uint64_t k = 0; k < n; ++k) {
              if (!reader.Read(property.type, &value)) return truncated(record);
              polygon.push_back(static_cast<int64_t>(value));
            }
            // Fan triangulation; a polygon is assumed convex (as the PLY writers we know emit them).
            for (size_t k = 1; k + 1 < polygon.size(); ++k) {
              for (int64_t index : {polygon[0], polygon[k], polygon[k + 1]}) {
                if (index < 0 || index >= static_cast<int64_t>(mesh->vertices.size())) {
                  return absl::InvalidArgumentError(
                      absl::StrCat(path, ": PLY face ", record, " refers to vertex ", index,
                                   ", but there are only ", mesh->vertices.size(), " vertices"));
                }
              }
              mesh->faces.emplace_back(static_cast<int>(polygon[0]), static_cast<int>(polygon[k]),
                                       static_cast<int>(polygon[k + 1]));
            }
          } else if (!reader.SkipValues(property.type, n)) {
            return truncated(record);
          }
          continue;
        }
        if (!reader.Read(property.type, &value)) return truncated(record);
        if (!plan.is_vertex) continue;
        switch (plan.roles[p]) {
          case VertexRole::kX:
            mesh->vertices[record].x() = static_cast<float>(value);
            break;
          case VertexRole::kY:
            mesh->vertices[record].y() = static_cast<float>(value);
            break;
          case VertexRole::kZ:
            mesh->vertices[record].z() = static_cast<float>(value);
            break;
          case VertexRole::kRed:
            rgb[0] = value;
            break;
          case VertexRole::kGreen:
            rgb[1] = value;
            break;
          case VertexRole::kBlue:
            rgb[2] = value;
            break;
          case VertexRole::kNx:
            if (plan.has_normals) mesh->normals[record].x() = static_cast<float>(value);
            break;
          case VertexRole::kNy:
            if (plan.has_normals) mesh->normals[record].y() = static_cast<float>(value);
            break;
          case VertexRole::kNz:
            if (plan.has_normals) mesh->normals[record].z() = static_cast<float>(value);
            break;
          case VertexRole::kNone:
            break;
        }
      }
      if (plan.is_vertex && plan.has_colors) {
        for (int c = 0; c < 3; ++c) mesh->colors[record][c] = ColorToByte(rgb[c], plan.color_type);
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<TriangleMesh> DecodePly(const uint8_t* data, size_t size, const std::string& name) {
  ASSIGN_OR_RETURN(const PlyHeader header, ParseHeader(data, size, name));
  ASSIGN_OR_RETURN(const std::vector<ElementPlan> plans, PlanElements(header, name));
  // Faces may in principle precede the vertices; the index check needs the vertex count first.
  for (size_t e = 0; e < header.elements.size(); ++e) {
    if (plans[e].is_vertex) break;
    if (plans[e].is_face && header.elements[e].count > 0) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": PLY face element before the vertex element"));
    }
  }
  TriangleMesh mesh;
  const uint8_t* body = data + header.body_offset;
  const uint8_t* end = data + size;
  if (header.format == PlyFormat::kAscii) {
    AsciiReader reader(body, end);
    RETURN_IF_ERROR(ReadBody(reader, header, plans, false, name, &mesh));
  } else {
    BinaryReader reader(body, end, header.format == PlyFormat::kBinaryBigEndian);
    RETURN_IF_ERROR(ReadBody(reader, header, plans, true, name, &mesh));
  }
  return mesh;
}

absl::StatusOr<TriangleMesh> ReadPly(const std::string& path) {
  ASSIGN_OR_RETURN(const std::vector<uint8_t> bytes, ReadFileBytes(path));
  return DecodePly(bytes.data(), bytes.size(), path);
}

namespace {

template <typename T>
uint8_t* StoreLittleEndian(uint8_t* p, T value) {
  std::memcpy(p, &value, sizeof(T));
  if (!IsLittleEndianHost()) std::reverse(p, p + sizeof(T));
  return p + sizeof(T);
}

}  // namespace

absl::StatusOr<std::vector<uint8_t>> EncodePly(const TriangleMesh& mesh) {
  const size_t n = mesh.vertices.size();
  if (!mesh.colors.empty() && mesh.colors.size() != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("mesh has ", mesh.colors.size(), " colours for ", n, " vertices"));
  }
  if (!mesh.normals.empty() && mesh.normals.size() != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("mesh has ", mesh.normals.size(), " normals for ", n, " vertices"));
  }
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int index = mesh.faces[f][k];
      if (index < 0 || static_cast<size_t>(index) >= n) {
        return absl::InvalidArgumentError(
            absl::StrCat("face ", f, " refers to vertex ", index, ", but there are ", n, " vertices"));
      }
    }
  }
  const bool colors = mesh.HasColors();
  const bool normals = mesh.HasNormals();
  std::string header = absl::StrCat("ply\nformat binary_little_endian 1.0\nelement vertex ", n,
                                    "\nproperty float x\nproperty float y\nproperty float z\n");
  if (colors) header += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (normals) header += "property float nx\nproperty float ny\nproperty float nz\n";
  if (!mesh.faces.empty()) {
    absl::StrAppend(&header, "element face ", mesh.faces.size(),
                    "\nproperty list uchar int vertex_indices\n");
  }
  header += "end_header\n";

  const size_t vertex_bytes = 12 + (colors ? 3 : 0) + (normals ? 12 : 0);
  const size_t face_bytes = 1 + 3 * 4;
  // One buffer and one write: a million-vertex cloud is a single 15-27 MB fwrite.
  std::vector<uint8_t> buffer(header.size() + n * vertex_bytes + mesh.faces.size() * face_bytes);
  std::memcpy(buffer.data(), header.data(), header.size());
  uint8_t* p = buffer.data() + header.size();
  for (size_t i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) p = StoreLittleEndian(p, mesh.vertices[i][k]);
    if (colors) {
      for (int k = 0; k < 3; ++k) *p++ = mesh.colors[i][k];
    }
    if (normals) {
      for (int k = 0; k < 3; ++k) p = StoreLittleEndian(p, mesh.normals[i][k]);
    }
  }
  for (const Eigen::Vector3i& face : mesh.faces) {
    *p++ = 3;
    for (int k = 0; k < 3; ++k) p = StoreLittleEndian(p, static_cast<int32_t>(face[k]));
  }
  return buffer;
}

absl::Status WritePly(const std::string& path, const TriangleMesh& mesh) {
  absl::StatusOr<std::vector<uint8_t>> bytes = EncodePly(mesh);
  if (!bytes.ok()) {
    return absl::Status(bytes.status().code(), absl::StrCat(path, ": ", bytes.status().message()));
  }
  return WriteFileBytes(path, *bytes);
}

}  // namespace hislam
