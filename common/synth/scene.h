// Procedural synthetic rooms: an axis-aligned room box seen from inside (floor, ceiling and four walls as
// separate surfaces) holding boxes rotated about the vertical, capped vertical cylinders and spheres.
//
// World frame: z up, floor at z = 0, room centred on the origin in x and y. Every surface carries an analytic
// parametrisation (u, v) in metres, its baked texture and its visible-side normal (inward for the room,
// outward for objects). Objects never overlap each other, stay inside the room, and keep a clearance from a
// set of "keep clear" points (the camera path), so the camera never enters or touches an object.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/synth/texture.h"

namespace hislam {

struct SceneOptions {
  Eigen::Vector3d room_size_min = Eigen::Vector3d(5.0, 4.0, 2.6);  // smallest room extents x, y, z (m)
  Eigen::Vector3d room_size_max = Eigen::Vector3d(7.0, 6.0, 3.0);  // largest room extents x, y, z (m)
  int num_objects = 8;               // boxes, cylinders and spheres (>= 6; at least two of each kind)
  double object_size_min_m = 0.3;    // smallest footprint side / diameter (m)
  double object_size_max_m = 0.8;    // largest footprint side / diameter (m)
  double object_height_min_m = 0.3;  // smallest box / cylinder height (m)
  double object_height_max_m = 1.2;  // largest box / cylinder height (m)
  double floating_sphere_fraction =
      0.3;                             // share of spheres that float above the floor instead of resting on it
  double path_clearance_m = 0.4;       // minimum distance from the camera path to any object surface (m)
  double object_gap_m = 0.1;           // minimum gap between objects (m)
  double wall_gap_m = 0.05;            // minimum gap between objects and walls / ceiling (m)
  int max_placement_attempts = 20000;  // random placements tried per object before giving up
  double texel_size_m = 0.005;         // texture resolution on the surfaces (m per texel)
  double textureless_fraction = 0.15;  // share of surfaces without texture; at least one of {ceiling, walls}
                                       // and at least one object are always texture-less
  double textureless_noise = 1.5;  // amplitude of the faint noise on texture-less surfaces (1/255 units, < 2)

  absl::Status Validate() const;
};

enum class ObjectType { kBox, kCylinder, kSphere };
const char* ObjectTypeName(ObjectType type);

struct SceneObject {
  ObjectType type = ObjectType::kBox;
  // Box: centre; cylinder: centre of the axis segment; sphere: centre (m).
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  // Box: half sizes along its local axes; cylinder: (radius, radius, half height); sphere: (r, r, r) (m).
  Eigen::Vector3d half_extents = Eigen::Vector3d::Ones();
  double yaw = 0.0;  // box rotation about world z (radians); world_from_local = Rz(yaw)
  bool textureless = false;
  int first_surface = 0;  // index into Scene::surfaces
  int num_surfaces = 0;   // box 6 (order -x +x -y +y -z +z), cylinder 3 (side, top, bottom), sphere 1

  double radius() const { return half_extents.x(); }
  double z_min() const { return center.z() - half_extents.z(); }
  double z_max() const { return center.z() + half_extents.z(); }
  // Radius of the vertical cylinder around `center` that contains the object.
  double BoundingRadiusXy() const;
  // Exact signed distance (m) from p to the object's surface, negative inside.
  double SignedDistance(const Eigen::Vector3d& p) const;
};

enum class SurfaceKind {
  kRectangle,     // origin + u axis_u + v axis_v, (u, v) in [0, extent_u] x [0, extent_v]
  kDisc,          // rectangle parametrisation restricted to the disc of `radius` around its centre
  kCylinderSide,  // origin + (r cos(u / r), r sin(u / r), v): origin = bottom centre, u in [0, 2 pi r)
  kSphere,  // origin + r (cos(lat) cos(lon), cos(lat) sin(lon), sin(lat)), lon = u / r, lat = v / r - pi / 2
};

struct Surface {
  std::string name;  // e.g. "floor", "wall_x_min", "box0_+z", "cylinder2_side"
  SurfaceKind kind = SurfaceKind::kRectangle;
  int object = -1;  // index into Scene::objects, -1 for the room
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_u = Eigen::Vector3d::UnitX();  // rectangle / disc
  Eigen::Vector3d axis_v = Eigen::Vector3d::UnitY();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // rectangle / disc: towards the visible side
  double radius = 0.0;                                // disc, cylinder side, sphere
  double extent_u = 0.0;                              // parameter ranges (m)
  double extent_v = 0.0;
  bool textureless = false;
  TextureStyle style;
  TextureMap texture;

  Eigen::Vector3d Point(double u, double v) const;
  // Unit normal on the visible side (into the room for room surfaces, outward for objects).
  Eigen::Vector3d Normal(double u, double v) const;
};

struct Scene {
  Eigen::AlignedBox3d room;
  std::vector<SceneObject> objects;
  // Room surfaces first: floor, ceiling, wall_x_min, wall_x_max, wall_y_min, wall_y_max; then object
  // surfaces.
  std::vector<Surface> surfaces;

  static constexpr int kNumRoomSurfaces = 6;
  int CountObjects(ObjectType type) const;
  int CountTexturelessObjects() const;
  int CountTexturelessRoomSurfaces() const;
  // Smallest signed distance from p to any object (+infinity without objects).
  double DistanceToObjects(const Eigen::Vector3d& p) const;
  // Texture memory of all surfaces (bytes).
  size_t TextureBytes() const;
};

// Draws the room extents (deterministic per seed): x, y, z uniform in [room_size_min, room_size_max].
absl::StatusOr<Eigen::AlignedBox3d> SampleRoom(const SceneOptions& options, uint64_t seed);

// Places the objects (at least path_clearance_m from every keep_clear point), chooses the texture-less
// surfaces and bakes all textures. Deterministic per seed. Fails when the objects cannot be placed.
absl::StatusOr<Scene> GenerateScene(const SceneOptions& options, uint64_t seed,
                                    const Eigen::AlignedBox3d& room,
                                    const std::vector<Eigen::Vector3d>& keep_clear);

}  // namespace hislam
