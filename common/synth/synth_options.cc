#include "common/synth/synth_options.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace hislam {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Largest depth a Replica depth PNG holds: 65535 / 6553.5 units per metre.
constexpr double kMaxPngDepthM = 10.0;

// Shortest decimal form that reads back to the same double.
std::string FormatDouble(double value) {
  for (int precision = 6; precision <= 17; ++precision) {
    const std::string text = absl::StrFormat("%.*g", precision, value);
    if (std::strtod(text.c_str(), nullptr) == value) return text;
  }
  return absl::StrFormat("%.17g", value);
}

std::string Where(const std::string& source, const YAML::Mark& mark) {
  if (mark.line < 0) return source;
  return absl::StrCat(source, ":", mark.line + 1, ":", mark.column + 1);
}

// One key of the schema: how to read it, how to write it, and its documentation.
struct Field {
  std::string name;
  std::string doc;
  std::function<void(const YAML::Node&)> read;  // may throw YAML::Exception
  std::function<void(YAML::Emitter&)> write;
};

struct Section {
  std::string name;  // empty for the top level
  std::vector<Field> fields;
};

Field DoubleField(const std::string& name, double* value, const std::string& doc) {
  return {name, doc, [value](const YAML::Node& n) { *value = n.as<double>(); },
          [value](YAML::Emitter& e) { e << FormatDouble(*value); }};
}
Field IntField(const std::string& name, int* value, const std::string& doc) {
  return {name, doc, [value](const YAML::Node& n) { *value = n.as<int>(); },
          [value](YAML::Emitter& e) { e << *value; }};
}
Field BoolField(const std::string& name, bool* value, const std::string& doc) {
  return {name, doc, [value](const YAML::Node& n) { *value = n.as<bool>(); },
          [value](YAML::Emitter& e) { e << (*value ? "true" : "false"); }};
}
Field Uint64Field(const std::string& name, uint64_t* value, const std::string& doc) {
  return {name, doc, [value](const YAML::Node& n) { *value = n.as<uint64_t>(); },
          [value](YAML::Emitter& e) { e << absl::StrCat(*value); }};
}
Field Vector3Field(const std::string& name, Eigen::Vector3d* value, const std::string& doc) {
  return {name, doc,
          [name, value](const YAML::Node& n) {
            if (!n.IsSequence() || n.size() != 3) {
              throw YAML::Exception(n.Mark(), absl::StrCat("'", name, "' must be a list of 3 numbers"));
            }
            for (int k = 0; k < 3; ++k) (*value)[k] = n[k].as<double>();
          },
          [value](YAML::Emitter& e) {
            e << YAML::Flow << YAML::BeginSeq;
            for (int k = 0; k < 3; ++k) e << FormatDouble((*value)[k]);
            e << YAML::EndSeq;
          }};
}

std::vector<Section> Schema(SynthOptions* o) {
  std::vector<Section> schema;
  schema.push_back(
      {"",
       {Uint64Field("seed", &o->seed, "determines room, objects, textures, path, exposure and noise"),
        IntField("num_frames", &o->num_frames, "frames over all loops; 0 = derived from path.speed_mps"),
        IntField("jpeg_quality", &o->jpeg_quality, "JPEG quality of results/frame%06d.jpg (1-100)")}});
  SynthCameraOptions& c = o->camera;
  schema.push_back(
      {"camera",
       {IntField("width", &c.width, "image width (pixels)"),
        IntField("height", &c.height, "image height (pixels)"),
        DoubleField("hfov_deg", &c.hfov_deg, "horizontal field of view (degrees); sets fx = fy if 0"),
        DoubleField("fx", &c.fx, "focal length x (pixels); 0 = from hfov_deg"),
        DoubleField("fy", &c.fy, "focal length y (pixels); 0 = from hfov_deg"),
        DoubleField("cx", &c.cx, "principal point x (pixels, centres at integers); 0 = (width-1)/2"),
        DoubleField("cy", &c.cy, "principal point y (pixels); 0 = (height-1)/2")}});
  SceneOptions& s = o->scene;
  schema.push_back(
      {"scene",
       {Vector3Field("room_size_min", &s.room_size_min, "smallest room extents x, y, z (m)"),
        Vector3Field("room_size_max", &s.room_size_max, "largest room extents x, y, z (m)"),
        IntField("num_objects", &s.num_objects, "boxes, cylinders and spheres (6-64, >= 2 of each kind)"),
        DoubleField("object_size_min_m", &s.object_size_min_m, "smallest footprint side / diameter (m)"),
        DoubleField("object_size_max_m", &s.object_size_max_m, "largest footprint side / diameter (m)"),
        DoubleField("object_height_min_m", &s.object_height_min_m, "smallest box / cylinder height (m)"),
        DoubleField("object_height_max_m", &s.object_height_max_m, "largest box / cylinder height (m)"),
        DoubleField("floating_sphere_fraction", &s.floating_sphere_fraction,
                    "share of spheres floating above the floor (0-1)"),
        DoubleField("path_clearance_m", &s.path_clearance_m, "minimum distance camera path - object (m)"),
        DoubleField("object_gap_m", &s.object_gap_m, "minimum gap between objects (m)"),
        DoubleField("wall_gap_m", &s.wall_gap_m, "minimum gap between objects and walls / ceiling (m)"),
        IntField("max_placement_attempts", &s.max_placement_attempts, "random placements tried per object"),
        DoubleField("texel_size_m", &s.texel_size_m, "texture resolution on surfaces (m per texel)"),
        DoubleField("textureless_fraction", &s.textureless_fraction,
                    "share of texture-less surfaces (0-1); >= 1 of ceiling/walls and >= 1 object always"),
        DoubleField("textureless_noise", &s.textureless_noise,
                    "faint noise amplitude on texture-less surfaces (1/255 units, < 2)")}});
  CameraPathOptions& p = o->path;
  schema.push_back(
      {"path",
       {IntField("num_loops", &p.num_loops, "loops around the room (the end meets the start)"),
        DoubleField("fps", &p.fps, "frame rate (Hz) for the timestamps"),
        DoubleField("speed_mps", &p.speed_mps, "camera speed (m/s); 0 = set by num_frames"),
        DoubleField("radius_fraction", &p.radius_fraction,
                    "path ellipse semi-axes / room half-extents (0-0.95)"),
        DoubleField("shape_variation", &p.shape_variation,
                    "relative amplitude of random radial harmonics (0-0.3)"),
        DoubleField("loop_variation_m", &p.loop_variation_m, "offset that differs between loops (m)"),
        DoubleField("height_m", &p.height_m, "mean camera height above the floor (m)"),
        DoubleField("height_variation_m", &p.height_variation_m, "amplitude of the height oscillation (m)"),
        DoubleField("look_inward", &p.look_inward,
                    "heading: 1 = towards the room centre, 0 = along the path"),
        DoubleField("pitch_deg", &p.pitch_deg, "mean pitch (degrees), negative looks down"),
        DoubleField("pitch_amplitude_deg", &p.pitch_amplitude_deg, "pitch oscillation amplitude (degrees)"),
        DoubleField("roll_amplitude_deg", &p.roll_amplitude_deg, "roll oscillation amplitude (degrees)"),
        DoubleField("yaw_amplitude_deg", &p.yaw_amplitude_deg, "extra yaw oscillation amplitude (degrees)"),
        IntField("rotation_cycles_per_loop", &p.rotation_cycles_per_loop,
                 "yaw/pitch/roll oscillations per loop (rotation speed); 0 = none"),
        DoubleField("room_clearance_m", &p.room_clearance_m,
                    "minimum distance path - walls/floor/ceiling (m)")}});
  RenderOptions& r = o->render;
  schema.push_back(
      {"render",
       {DoubleField("noise_sigma", &r.noise_sigma, "Gaussian pixel noise std-dev (8-bit units); 0 = off"),
        DoubleField("blur_sigma_px", &r.blur_sigma_px, "Gaussian blur std-dev (pixels); 0 = off"),
        DoubleField("exposure_amplitude", &r.exposure_amplitude,
                    "relative amplitude of the smooth exposure change (0.2 = +-20%); 0 = off"),
        DoubleField("exposure_period_s", &r.exposure_period_s, "period of the exposure change (s)"),
        DoubleField("brightness", &r.brightness, "base gain of every frame"),
        DoubleField("ambient", &r.ambient, "ambient light (fraction of the albedo)"),
        DoubleField("light_intensity", &r.light_intensity, "intensity of each of the two point lights"),
        DoubleField("light_falloff_m", &r.light_falloff_m, "distance where a light's intensity halves (m)"),
        BoolField("mip_mapping", &r.mip_mapping, "filter textures by the pixel footprint (anti-aliasing)")}});
  MeshExportOptions& m = o->mesh;
  schema.push_back({"mesh",
                    {DoubleField("max_edge_m", &m.max_edge_m, "longest triangle edge on planar surfaces (m)"),
                     DoubleField("max_surface_error_m", &m.max_surface_error_m,
                                 "largest mesh-to-surface distance on curves (m)"),
                     BoolField("include_hidden_bottoms", &m.include_hidden_bottoms,
                               "also export object bottoms that stand on the floor")}});
  return schema;
}

absl::Status ApplyNode(const YAML::Node& root, const std::string& source, SynthOptions* options) {
  if (root.IsNull()) return absl::OkStatus();  // an empty file changes nothing
  if (!root.IsMap()) {
    return absl::InvalidArgumentError(
        absl::StrCat(Where(source, root.Mark()), ": the document must be a map"));
  }
  std::vector<Section> schema = Schema(options);
  const auto find_field = [](Section& section, const std::string& key) -> Field* {
    for (Field& f : section.fields) {
      if (f.name == key) return &f;
    }
    return nullptr;
  };
  for (const auto& entry : root) {
    const std::string key = entry.first.as<std::string>();
    if (key == "effective") continue;
    if (Field* field = find_field(schema[0], key)) {
      field->read(entry.second);
      continue;
    }
    Section* section = nullptr;
    for (size_t i = 1; i < schema.size(); ++i) {
      if (schema[i].name == key) section = &schema[i];
    }
    if (section == nullptr) {
      return absl::InvalidArgumentError(
          absl::StrCat(Where(source, entry.first.Mark()), ": unknown key '", key, "'"));
    }
    if (entry.second.IsNull()) continue;
    if (!entry.second.IsMap()) {
      return absl::InvalidArgumentError(
          absl::StrCat(Where(source, entry.second.Mark()), ": section '", key, "' must be a map"));
    }
    for (const auto& item : entry.second) {
      const std::string name = item.first.as<std::string>();
      Field* field = find_field(*section, name);
      if (field == nullptr) {
        return absl::InvalidArgumentError(
            absl::StrCat(Where(source, item.first.Mark()), ": unknown key '", key, ".", name, "'"));
      }
      try {
        field->read(item.second);
      } catch (const YAML::Exception& e) {
        return absl::InvalidArgumentError(absl::StrCat(Where(source, item.second.Mark()), ": bad value for '",
                                                       key, ".", name, "': ", e.msg));
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status SynthCameraOptions::Validate() const {
  if (width < 8 || height < 8 || width > 16384 || height > 16384) {
    return absl::InvalidArgumentError(
        absl::StrFormat("SynthCameraOptions: image size %dx%d is outside [8, 16384]", width, height));
  }
  if ((fx == 0.0 || fy == 0.0) && !(hfov_deg > 1.0 && hfov_deg < 170.0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("SynthCameraOptions.hfov_deg = %g is outside (1, 170) degrees", hfov_deg));
  }
  for (double v : {fx, fy, cx, cy}) {
    if (!std::isfinite(v) || v < 0.0) {
      return absl::InvalidArgumentError(
          "SynthCameraOptions: fx, fy, cx, cy must be finite and >= 0 (0 = derived)");
    }
  }
  return absl::OkStatus();
}

CameraCalibration SynthCameraOptions::Calibration() const {
  CameraCalibration calibration;
  calibration.width = width;
  calibration.height = height;
  const double f = 0.5 * width / std::tan(0.5 * hfov_deg * kPi / 180.0);
  calibration.intrinsics.fx = fx > 0.0 ? fx : f;
  calibration.intrinsics.fy = fy > 0.0 ? fy : f;
  calibration.intrinsics.cx = cx > 0.0 ? cx : 0.5 * (width - 1);
  calibration.intrinsics.cy = cy > 0.0 ? cy : 0.5 * (height - 1);
  return calibration;
}

absl::Status SynthOptions::Validate() const {
  if (absl::Status s = camera.Validate(); !s.ok()) return s;
  if (absl::Status s = camera.Calibration().Validate(); !s.ok()) return s;
  if (absl::Status s = scene.Validate(); !s.ok()) return s;
  if (absl::Status s = path.Validate(); !s.ok()) return s;
  if (absl::Status s = render.Validate(); !s.ok()) return s;
  if (absl::Status s = mesh.Validate(); !s.ok()) return s;
  if (num_frames < 0 || num_frames > 1000000) {
    return absl::InvalidArgumentError(
        absl::StrCat("SynthOptions.num_frames = ", num_frames, " is outside [0, 1e6]"));
  }
  if (num_frames == 0 && path.speed_mps <= 0.0) {
    return absl::InvalidArgumentError(
        "SynthOptions: num_frames is 0 but path.speed_mps is not set; set one of them");
  }
  if (num_frames > 0 && path.speed_mps > 0.0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("SynthOptions: both num_frames (%d) and path.speed_mps (%g) are set; set num_frames "
                        "= 0 to use the speed",
                        num_frames, path.speed_mps));
  }
  if (num_frames == 1) return absl::InvalidArgumentError("SynthOptions.num_frames must be >= 2 (or 0)");
  if (jpeg_quality < 1 || jpeg_quality > 100) {
    return absl::InvalidArgumentError(
        absl::StrCat("SynthOptions.jpeg_quality = ", jpeg_quality, " is outside [1, 100]"));
  }
  if (scene.room_size_max.norm() >= kMaxPngDepthM) {
    return absl::InvalidArgumentError(
        absl::StrFormat("SceneOptions.room_size_max: the room diagonal (%.2f m) must stay below %.1f m, the "
                        "largest depth of a "
                        "Replica depth PNG (6553.5 units/m)",
                        scene.room_size_max.norm(), kMaxPngDepthM));
  }
  return absl::OkStatus();
}

absl::Status ApplySynthOptionsYaml(const std::string& yaml_text, const std::string& source,
                                   SynthOptions* options) {
  try {
    return ApplyNode(YAML::Load(yaml_text), source, options);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(Where(source, e.mark), ": ", e.msg));
  }
}

absl::Status LoadSynthOptionsYaml(const std::string& path, SynthOptions* options) {
  std::ifstream file(path, std::ios::binary);
  if (!file) return absl::NotFoundError(absl::StrCat("cannot open config file ", path));
  std::stringstream buffer;
  buffer << file.rdbuf();
  if (file.bad()) return absl::DataLossError(absl::StrCat("cannot read config file ", path));
  return ApplySynthOptionsYaml(buffer.str(), path, options);
}

std::string SynthOptionsToYaml(const SynthOptions& options,
                               const std::vector<std::pair<std::string, std::string>>& effective) {
  SynthOptions copy = options;
  const std::vector<Section> schema = Schema(&copy);
  YAML::Emitter out;
  out << YAML::BeginMap;
  for (const Section& section : schema) {
    if (!section.name.empty()) out << YAML::Key << section.name << YAML::Value << YAML::BeginMap;
    for (const Field& field : section.fields) {
      out << YAML::Key << field.name << YAML::Value;
      field.write(out);
      out << YAML::Comment(field.doc);
    }
    if (!section.name.empty()) out << YAML::EndMap;
  }
  if (!effective.empty()) {
    out << YAML::Key << "effective" << YAML::Comment("derived values, for reference; ignored when loaded")
        << YAML::Value << YAML::BeginMap;
    for (const auto& [key, value] : effective) out << YAML::Key << key << YAML::Value << value;
    out << YAML::EndMap;
  }
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

}  // namespace hislam
