#include "common/synth/scene.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/synth/random.h"

namespace hislam {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr uint64_t kRoomStream = 1;
constexpr uint64_t kPlacementStream = 3;
constexpr uint64_t kTextureStream = 4;
// Width of periodic (cylinder, sphere) textures is a multiple of this, so every mip level wraps exactly.
constexpr int kWrapWidthMultiple = 1 << (TextureMap::kMaxLevels - 1);

bool AllFinite(const Eigen::Vector3d& v) { return v.allFinite(); }

absl::Status FieldError(const std::string& field, const std::string& message) {
  return absl::InvalidArgumentError(absl::StrCat("SceneOptions.", field, ": ", message));
}

Eigen::Matrix3d YawRotation(double yaw) {
  return Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

int CeilDiv(double length, double step) {
  return std::max(1, static_cast<int>(std::ceil(length / step - 1e-9)));
}
int RoundUpTo(int value, int multiple) { return ((value + multiple - 1) / multiple) * multiple; }

Surface Rectangle(std::string name, int object, const Eigen::Vector3d& origin, const Eigen::Vector3d& axis_u,
                  const Eigen::Vector3d& axis_v, const Eigen::Vector3d& normal, double extent_u,
                  double extent_v) {
  Surface s;
  s.name = std::move(name);
  s.kind = SurfaceKind::kRectangle;
  s.object = object;
  s.origin = origin;
  s.axis_u = axis_u;
  s.axis_v = axis_v;
  s.normal = normal;
  s.extent_u = extent_u;
  s.extent_v = extent_v;
  return s;
}

// Object surfaces in the order documented on SceneObject::num_surfaces.
void AddObjectSurfaces(int index, SceneObject* object, std::vector<Surface>* surfaces) {
  object->first_surface = static_cast<int>(surfaces->size());
  const std::string prefix = absl::StrCat(ObjectTypeName(object->type), index, "_");
  const Eigen::Vector3d& c = object->center;
  const Eigen::Vector3d& h = object->half_extents;
  switch (object->type) {
    case ObjectType::kBox: {
      const Eigen::Matrix3d rotation = YawRotation(object->yaw);
      for (int k = 0; k < 3; ++k) {
        const int i = k == 0 ? 1 : 0;
        const int j = k == 2 ? 1 : 2;
        for (int sign = -1; sign <= 1; sign += 2) {
          Eigen::Vector3d corner_local = Eigen::Vector3d::Zero();
          corner_local[k] = sign * h[k];
          corner_local[i] = -h[i];
          corner_local[j] = -h[j];
          const char* axis_names[3] = {"x", "y", "z"};
          surfaces->push_back(Rectangle(absl::StrCat(prefix, sign < 0 ? "-" : "+", axis_names[k]), index,
                                        c + rotation * corner_local, rotation.col(i), rotation.col(j),
                                        sign * rotation.col(k), 2.0 * h[i], 2.0 * h[j]));
        }
      }
      break;
    }
    case ObjectType::kCylinder: {
      const double r = h.x();
      Surface side;
      side.name = prefix + "side";
      side.kind = SurfaceKind::kCylinderSide;
      side.object = index;
      side.origin = Eigen::Vector3d(c.x(), c.y(), object->z_min());
      side.radius = r;
      side.extent_u = 2.0 * kPi * r;
      side.extent_v = 2.0 * h.z();
      surfaces->push_back(side);
      for (int top = 1; top >= 0; --top) {
        Surface cap = Rectangle(
            prefix + (top ? "top" : "bottom"), index,
            Eigen::Vector3d(c.x() - r, c.y() - r, top ? object->z_max() : object->z_min()),
            Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
            top ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d(-Eigen::Vector3d::UnitZ()), 2.0 * r, 2.0 * r);
        cap.kind = SurfaceKind::kDisc;
        cap.radius = r;
        surfaces->push_back(cap);
      }
      break;
    }
    case ObjectType::kSphere: {
      Surface sphere;
      sphere.name = prefix + "surface";
      sphere.kind = SurfaceKind::kSphere;
      sphere.object = index;
      sphere.origin = c;
      sphere.radius = h.x();
      sphere.extent_u = 2.0 * kPi * h.x();
      sphere.extent_v = kPi * h.x();
      surfaces->push_back(sphere);
      break;
    }
  }
  object->num_surfaces = static_cast<int>(surfaces->size()) - object->first_surface;
}

void BakeSurface(double texel, Surface* surface) {
  int width, height;
  double texel_u, texel_v;
  bool wrap = false;
  if (surface->kind == SurfaceKind::kCylinderSide || surface->kind == SurfaceKind::kSphere) {
    wrap = true;
    width = RoundUpTo(CeilDiv(surface->extent_u, texel), kWrapWidthMultiple);
  } else {
    width = CeilDiv(surface->extent_u, texel);
  }
  height = CeilDiv(surface->extent_v, texel);
  texel_u = surface->extent_u / width;
  texel_v = surface->extent_v / height;
  const Surface* s = surface;
  surface->texture = TextureMap::Bake(width, height, texel_u, texel_v, wrap, [s](double u, double v) {
    return EvaluateTexture(s->style, s->Point(u, v).cast<float>());
  });
}

// Chooses `count` distinct indices of [0, n) (partial Fisher-Yates with our own generator).
std::vector<int> ChooseDistinct(int n, int count, Random* random) {
  std::vector<int> indices(n);
  std::iota(indices.begin(), indices.end(), 0);
  count = std::min(count, n);
  for (int i = 0; i < count; ++i) std::swap(indices[i], indices[random->UniformInt(i, n - 1)]);
  indices.resize(count);
  return indices;
}

}  // namespace

const char* ObjectTypeName(ObjectType type) {
  switch (type) {
    case ObjectType::kBox:
      return "box";
    case ObjectType::kCylinder:
      return "cylinder";
    case ObjectType::kSphere:
      return "sphere";
  }
  return "unknown";
}

absl::Status SceneOptions::Validate() const {
  if (!AllFinite(room_size_min) || (room_size_min.array() < 2.0).any()) {
    return FieldError("room_size_min", "every extent must be finite and >= 2 m");
  }
  if (!AllFinite(room_size_max) || (room_size_max.array() < room_size_min.array()).any()) {
    return FieldError("room_size_max", "every extent must be finite and >= room_size_min");
  }
  if (num_objects < 6 || num_objects > 64) {
    return FieldError("num_objects", absl::StrCat(num_objects, " is outside [6, 64]"));
  }
  if (!(object_size_min_m > 0.0) || !(object_size_max_m >= object_size_min_m) ||
      !std::isfinite(object_size_max_m)) {
    return FieldError("object_size_min_m", "need 0 < object_size_min_m <= object_size_max_m");
  }
  if (!(object_height_min_m > 0.0) || !(object_height_max_m >= object_height_min_m) ||
      !std::isfinite(object_height_max_m)) {
    return FieldError("object_height_min_m", "need 0 < object_height_min_m <= object_height_max_m");
  }
  if (object_height_max_m + wall_gap_m >= room_size_min.z()) {
    return FieldError("object_height_max_m", "objects must fit below the lowest ceiling (room_size_min.z)");
  }
  if (!(floating_sphere_fraction >= 0.0 && floating_sphere_fraction <= 1.0)) {
    return FieldError("floating_sphere_fraction", "must be in [0, 1]");
  }
  if (!(path_clearance_m >= 0.0) || !std::isfinite(path_clearance_m)) {
    return FieldError("path_clearance_m", "must be finite and >= 0");
  }
  if (!(object_gap_m >= 0.0) || !std::isfinite(object_gap_m))
    return FieldError("object_gap_m", "must be >= 0");
  if (!(wall_gap_m >= 0.0) || !std::isfinite(wall_gap_m)) return FieldError("wall_gap_m", "must be >= 0");
  if (max_placement_attempts < 1) return FieldError("max_placement_attempts", "must be >= 1");
  if (!(texel_size_m >= 0.001 && texel_size_m <= 0.05)) {
    return FieldError("texel_size_m", absl::StrCat(texel_size_m, " is outside [0.001, 0.05] m"));
  }
  if (!(textureless_fraction >= 0.0 && textureless_fraction <= 1.0)) {
    return FieldError("textureless_fraction", "must be in [0, 1]");
  }
  if (!(textureless_noise >= 0.0 && textureless_noise < 2.0)) {
    return FieldError("textureless_noise", "must be in [0, 2) (units of 1/255)");
  }
  return absl::OkStatus();
}

double SceneObject::BoundingRadiusXy() const {
  return type == ObjectType::kBox ? half_extents.head<2>().norm() : half_extents.x();
}

double SceneObject::SignedDistance(const Eigen::Vector3d& p) const {
  switch (type) {
    case ObjectType::kBox: {
      const Eigen::Vector3d local = YawRotation(-yaw) * (p - center);
      const Eigen::Vector3d d = local.cwiseAbs() - half_extents;
      return d.cwiseMax(0.0).norm() + std::min(d.maxCoeff(), 0.0);
    }
    case ObjectType::kCylinder: {
      const Eigen::Vector2d d((p.head<2>() - center.head<2>()).norm() - half_extents.x(),
                              std::abs(p.z() - center.z()) - half_extents.z());
      return d.cwiseMax(0.0).norm() + std::min(d.maxCoeff(), 0.0);
    }
    case ObjectType::kSphere:
      return (p - center).norm() - half_extents.x();
  }
  return std::numeric_limits<double>::infinity();
}

Eigen::Vector3d Surface::Point(double u, double v) const {
  switch (kind) {
    case SurfaceKind::kRectangle:
    case SurfaceKind::kDisc:
      return origin + u * axis_u + v * axis_v;
    case SurfaceKind::kCylinderSide: {
      const double angle = u / radius;
      return origin + Eigen::Vector3d(radius * std::cos(angle), radius * std::sin(angle), v);
    }
    case SurfaceKind::kSphere: {
      const double lon = u / radius, lat = v / radius - 0.5 * kPi;
      return origin + radius * Eigen::Vector3d(std::cos(lat) * std::cos(lon), std::cos(lat) * std::sin(lon),
                                               std::sin(lat));
    }
  }
  return origin;
}

Eigen::Vector3d Surface::Normal(double u, double v) const {
  switch (kind) {
    case SurfaceKind::kRectangle:
    case SurfaceKind::kDisc:
      return normal;
    case SurfaceKind::kCylinderSide:
      return Eigen::Vector3d(std::cos(u / radius), std::sin(u / radius), 0.0);
    case SurfaceKind::kSphere:
      return (Point(u, v) - origin) / radius;
  }
  return normal;
}

int Scene::CountObjects(ObjectType type) const {
  return static_cast<int>(
      std::count_if(objects.begin(), objects.end(), [type](const SceneObject& o) { return o.type == type; }));
}

int Scene::CountTexturelessObjects() const {
  return static_cast<int>(
      std::count_if(objects.begin(), objects.end(), [](const SceneObject& o) { return o.textureless; }));
}

int Scene::CountTexturelessRoomSurfaces() const {
  int count = 0;
  for (int i = 0; i < kNumRoomSurfaces && i < static_cast<int>(surfaces.size()); ++i)
    count += surfaces[i].textureless;
  return count;
}

double Scene::DistanceToObjects(const Eigen::Vector3d& p) const {
  double best = std::numeric_limits<double>::infinity();
  for (const SceneObject& object : objects) best = std::min(best, object.SignedDistance(p));
  return best;
}

size_t Scene::TextureBytes() const {
  size_t bytes = 0;
  for (const Surface& s : surfaces) bytes += s.texture.MemoryBytes();
  return bytes;
}

absl::StatusOr<Eigen::AlignedBox3d> SampleRoom(const SceneOptions& options, uint64_t seed) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  Random random(StreamSeed(seed, kRoomStream));
  Eigen::Vector3d size;
  for (int k = 0; k < 3; ++k) size[k] = random.Uniform(options.room_size_min[k], options.room_size_max[k]);
  return Eigen::AlignedBox3d(Eigen::Vector3d(-0.5 * size.x(), -0.5 * size.y(), 0.0),
                             Eigen::Vector3d(0.5 * size.x(), 0.5 * size.y(), size.z()));
}

absl::StatusOr<Scene> GenerateScene(const SceneOptions& options, uint64_t seed,
                                    const Eigen::AlignedBox3d& room,
                                    const std::vector<Eigen::Vector3d>& keep_clear) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  if (room.isEmpty() || !room.min().allFinite() || !room.max().allFinite()) {
    return absl::InvalidArgumentError("GenerateScene: the room box is empty or not finite");
  }
  Scene scene;
  scene.room = room;
  const double ceiling = room.max().z() - options.wall_gap_m;
  const double max_height = std::min(options.object_height_max_m, ceiling - room.min().z());

  // ---- Objects: rejection sampling of non-overlapping placements away from the camera path.
  Random placement(StreamSeed(seed, kPlacementStream));
  for (int index = 0; index < options.num_objects; ++index) {
    // The first six cycle through the three kinds, so every kind appears at least twice.
    ObjectType type = static_cast<ObjectType>(index < 6 ? index % 3 : placement.UniformInt(0, 2));
    bool placed = false;
    SceneObject object;
    for (int attempt = 0; attempt < options.max_placement_attempts && !placed; ++attempt) {
      object = SceneObject();
      object.type = type;
      double base_z = room.min().z();
      if (type == ObjectType::kBox) {
        const double sx = placement.Uniform(options.object_size_min_m, options.object_size_max_m);
        const double sy = placement.Uniform(options.object_size_min_m, options.object_size_max_m);
        const double sz = placement.Uniform(options.object_height_min_m, max_height);
        object.half_extents = 0.5 * Eigen::Vector3d(sx, sy, sz);
        object.yaw = placement.Uniform(0.0, 0.5 * kPi);
        object.center.z() = base_z + 0.5 * sz;
      } else if (type == ObjectType::kCylinder) {
        const double r = 0.5 * placement.Uniform(options.object_size_min_m, options.object_size_max_m);
        const double sz = placement.Uniform(options.object_height_min_m, max_height);
        object.half_extents = Eigen::Vector3d(r, r, 0.5 * sz);
        object.center.z() = base_z + 0.5 * sz;
      } else {
        const double r = 0.5 * placement.Uniform(options.object_size_min_m, options.object_size_max_m);
        object.half_extents = Eigen::Vector3d(r, r, r);
        object.center.z() = base_z + r;
        const double top = ceiling - r;
        if (placement.Bernoulli(options.floating_sphere_fraction) && top > base_z + r + 0.3) {
          object.center.z() = placement.Uniform(base_z + r + 0.3, top);
        }
      }
      const double radius_xy = object.BoundingRadiusXy();
      const double margin = radius_xy + options.wall_gap_m;
      if (room.max().x() - room.min().x() <= 2.0 * margin ||
          room.max().y() - room.min().y() <= 2.0 * margin) {
        continue;
      }
      object.center.x() = placement.Uniform(room.min().x() + margin, room.max().x() - margin);
      object.center.y() = placement.Uniform(room.min().y() + margin, room.max().y() - margin);

      bool ok = true;
      for (const SceneObject& other : scene.objects) {
        const double dxy = (object.center.head<2>() - other.center.head<2>()).norm();
        const bool z_overlap = object.z_min() < other.z_max() + options.object_gap_m &&
                               other.z_min() < object.z_max() + options.object_gap_m;
        if (z_overlap && dxy < radius_xy + other.BoundingRadiusXy() + options.object_gap_m) {
          ok = false;
          break;
        }
      }
      for (size_t k = 0; ok && k < keep_clear.size(); ++k) {
        const Eigen::Vector3d& p = keep_clear[k];
        // The bounding cylinder rejects most points without the exact distance.
        if ((p.head<2>() - object.center.head<2>()).norm() - radius_xy >= options.path_clearance_m) continue;
        if (object.SignedDistance(p) < options.path_clearance_m) ok = false;
      }
      placed = ok;
    }
    if (!placed) {
      return absl::FailedPreconditionError(
          absl::StrFormat("GenerateScene: could not place object %d (%s) in %d attempts in a %.2f x %.2f x "
                          "%.2f m room; reduce "
                          "num_objects (%d), the object sizes or path_clearance_m (%g m)",
                          index, ObjectTypeName(type), options.max_placement_attempts, room.sizes().x(),
                          room.sizes().y(), room.sizes().z(), options.num_objects, options.path_clearance_m));
    }
    scene.objects.push_back(object);
  }

  // ---- Surfaces.
  const Eigen::Vector3d& lo = room.min();
  const Eigen::Vector3d& hi = room.max();
  const Eigen::Vector3d size = room.sizes();
  const Eigen::Vector3d ex = Eigen::Vector3d::UnitX(), ey = Eigen::Vector3d::UnitY(),
                        ez = Eigen::Vector3d::UnitZ();
  scene.surfaces.push_back(Rectangle("floor", -1, lo, ex, ey, ez, size.x(), size.y()));
  scene.surfaces.push_back(
      Rectangle("ceiling", -1, Eigen::Vector3d(lo.x(), lo.y(), hi.z()), ex, ey, -ez, size.x(), size.y()));
  scene.surfaces.push_back(Rectangle("wall_x_min", -1, lo, ey, ez, ex, size.y(), size.z()));
  scene.surfaces.push_back(
      Rectangle("wall_x_max", -1, Eigen::Vector3d(hi.x(), lo.y(), lo.z()), ey, ez, -ex, size.y(), size.z()));
  scene.surfaces.push_back(Rectangle("wall_y_min", -1, lo, ex, ez, ey, size.x(), size.z()));
  scene.surfaces.push_back(
      Rectangle("wall_y_max", -1, Eigen::Vector3d(lo.x(), hi.y(), lo.z()), ex, ez, -ey, size.x(), size.z()));
  for (int i = 0; i < static_cast<int>(scene.objects.size()); ++i) {
    AddObjectSurfaces(i, &scene.objects[i], &scene.surfaces);
  }

  // ---- Texture-less surfaces: the ceiling always, then walls in random order; objects at random.
  Random textures(StreamSeed(seed, kTextureStream));
  const int room_flat =
      std::clamp(static_cast<int>(std::lround(options.textureless_fraction * Scene::kNumRoomSurfaces)), 1, 5);
  scene.surfaces[1].textureless = true;
  for (int wall : ChooseDistinct(4, room_flat - 1, &textures)) scene.surfaces[2 + wall].textureless = true;
  const int num_objects = static_cast<int>(scene.objects.size());
  const int object_flat =
      std::clamp(static_cast<int>(std::lround(options.textureless_fraction * num_objects)), 1, num_objects);
  for (int index : ChooseDistinct(num_objects, object_flat, &textures))
    scene.objects[index].textureless = true;

  const float flat_amplitude = static_cast<float>(options.textureless_noise / 255.0);
  for (int i = 0; i < Scene::kNumRoomSurfaces; ++i) {
    scene.surfaces[i].style = RandomTextureStyle(&textures, scene.surfaces[i].textureless, flat_amplitude);
  }
  for (const SceneObject& object : scene.objects) {
    // One solid texture per object: its faces meet seamlessly.
    const TextureStyle style = RandomTextureStyle(&textures, object.textureless, flat_amplitude);
    for (int s = object.first_surface; s < object.first_surface + object.num_surfaces; ++s) {
      scene.surfaces[s].style = style;
      scene.surfaces[s].textureless = object.textureless;
    }
  }
  for (Surface& surface : scene.surfaces) BakeSurface(options.texel_size_m, &surface);
  return scene;
}

}  // namespace hislam
