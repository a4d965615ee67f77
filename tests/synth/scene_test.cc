#include "common/synth/scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "absl/strings/match.h"
#include "common/synth/sequence.h"
#include "synth_test_helpers.h"

namespace hislam {
namespace {

constexpr double kPi = 3.14159265358979323846;

// One shared small sequence (scene + path) for the read-only checks.
const SyntheticSequence& SharedSequence() {
  static const std::unique_ptr<SyntheticSequence> sequence = [] {
    auto created = SyntheticSequence::Create(SmallSynthOptions(7));
    EXPECT_TRUE(created.ok()) << created.status();
    return std::move(created).value();
  }();
  return *sequence;
}

// Points spread over every surface of an object.
std::vector<Eigen::Vector3d> SurfaceSamples(const Scene& scene, const SceneObject& object) {
  std::vector<Eigen::Vector3d> points;
  for (int s = object.first_surface; s < object.first_surface + object.num_surfaces; ++s) {
    const Surface& surface = scene.surfaces[s];
    for (int j = 0; j <= 10; ++j) {
      for (int i = 0; i <= 10; ++i) {
        double u = surface.extent_u * i / 10.0, v = surface.extent_v * j / 10.0;
        if (surface.kind == SurfaceKind::kDisc) {
          const double rho = surface.radius * j / 10.0, angle = 2.0 * kPi * i / 10.0;
          u = surface.radius + rho * std::cos(angle);
          v = surface.radius + rho * std::sin(angle);
        }
        points.push_back(surface.Point(u, v));
      }
    }
  }
  return points;
}

TEST(SceneTest, HasAtLeastSixObjectsOfEveryKind) {
  const Scene& scene = SharedSequence().scene();
  EXPECT_GE(scene.objects.size(), 6u);
  EXPECT_GE(scene.CountObjects(ObjectType::kBox), 2);
  EXPECT_GE(scene.CountObjects(ObjectType::kCylinder), 2);
  EXPECT_GE(scene.CountObjects(ObjectType::kSphere), 2);
  EXPECT_EQ(scene.surfaces[0].name, "floor");
  EXPECT_EQ(scene.surfaces[1].name, "ceiling");
  int expected_surfaces = Scene::kNumRoomSurfaces;
  for (const SceneObject& o : scene.objects) expected_surfaces += o.num_surfaces;
  EXPECT_EQ(static_cast<int>(scene.surfaces.size()), expected_surfaces);
}

TEST(SceneTest, HasTexturelessRoomSurfaceAndObject) {
  const Scene& scene = SharedSequence().scene();
  EXPECT_GE(scene.CountTexturelessRoomSurfaces(), 1);
  EXPECT_GE(scene.CountTexturelessObjects(), 1);
  EXPECT_FALSE(scene.surfaces[0].textureless) << "the floor keeps its texture";
  int textured_room = 0;
  for (int i = 0; i < Scene::kNumRoomSurfaces; ++i) {
    const Surface& s = scene.surfaces[i];
    textured_room += !s.textureless;
    if (!s.textureless) continue;
    // Texture-less: every texel within a few 8-bit steps of the mean (faint noise < 2/255 plus rounding).
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(1.0f), hi = Eigen::Vector3f::Zero();
    for (int j = 0; j < s.texture.height(); j += 3) {
      for (int k = 0; k < s.texture.width(); k += 3) {
        const Eigen::Vector3f t = s.texture.Texel(0, k, j);
        lo = lo.cwiseMin(t);
        hi = hi.cwiseMax(t);
      }
    }
    EXPECT_LE((hi - lo).maxCoeff() * 255.0f, 5.0f) << s.name;
  }
  EXPECT_GE(textured_room, 3);
}

TEST(SceneTest, ObjectsStayInsideTheRoomAndApart) {
  const Scene& scene = SharedSequence().scene();
  const SceneOptions& options = SharedSequence().options().scene;
  for (size_t a = 0; a < scene.objects.size(); ++a) {
    for (const Eigen::Vector3d& p : SurfaceSamples(scene, scene.objects[a])) {
      EXPECT_TRUE((p.array() >= scene.room.min().array() - 1e-9).all() &&
                  (p.array() <= scene.room.max().array() + 1e-9).all())
          << "object " << a << " leaves the room";
      for (size_t b = 0; b < scene.objects.size(); ++b) {
        if (b == a) continue;
        EXPECT_GT(scene.objects[b].SignedDistance(p), 0.9 * options.object_gap_m) << a << " touches " << b;
      }
    }
  }
}

TEST(SceneTest, CameraPathKeepsClearanceFromObjectsAndWalls) {
  const SyntheticSequence& sequence = SharedSequence();
  const Scene& scene = sequence.scene();
  const double clearance = sequence.options().scene.path_clearance_m;
  ASSERT_GE(clearance, 0.4);
  double closest = 1e9, closest_wall = 1e9;
  for (const Eigen::Vector3d& p : sequence.path().SamplePositions(0.005)) {
    closest = std::min(closest, scene.DistanceToObjects(p));
    const Eigen::Vector3d to_min = p - scene.room.min(), to_max = scene.room.max() - p;
    closest_wall = std::min({closest_wall, to_min.minCoeff(), to_max.minCoeff()});
  }
  // The 2 cm placement samples allow at most 1 cm of slack between samples.
  EXPECT_GE(closest, clearance - 0.01);
  EXPECT_GE(closest_wall, sequence.options().path.room_clearance_m - 1e-9);
  for (const StampedPose& pose : sequence.trajectory()) {
    EXPECT_GE(scene.DistanceToObjects(pose.world_from_camera.translation()), clearance - 0.01);
  }
}

TEST(SceneTest, SignedDistanceIsExactForSimpleCases) {
  SceneObject box;
  box.type = ObjectType::kBox;
  box.center = Eigen::Vector3d(1.0, 2.0, 0.5);
  box.half_extents = Eigen::Vector3d(0.5, 0.25, 0.5);
  box.yaw = kPi / 2;  // local x is world y
  EXPECT_NEAR(box.SignedDistance(Eigen::Vector3d(1.0, 2.0 + 0.5 + 0.3, 0.5)), 0.3, 1e-12);
  EXPECT_NEAR(box.SignedDistance(Eigen::Vector3d(1.0 + 0.25 + 0.3, 2.0, 0.5)), 0.3, 1e-12);
  EXPECT_NEAR(box.SignedDistance(box.center), -0.25, 1e-12);
  SceneObject cylinder;
  cylinder.type = ObjectType::kCylinder;
  cylinder.center = Eigen::Vector3d(0.0, 0.0, 0.5);
  cylinder.half_extents = Eigen::Vector3d(0.2, 0.2, 0.5);
  EXPECT_NEAR(cylinder.SignedDistance(Eigen::Vector3d(0.5, 0.0, 0.5)), 0.3, 1e-12);
  EXPECT_NEAR(cylinder.SignedDistance(Eigen::Vector3d(0.0, 0.0, 1.4)), 0.4, 1e-12);
  EXPECT_NEAR(cylinder.SignedDistance(Eigen::Vector3d(0.5, 0.0, 1.4)), 0.5, 1e-12);
  SceneObject sphere;
  sphere.type = ObjectType::kSphere;
  sphere.center = Eigen::Vector3d(0.0, 0.0, 1.0);
  sphere.half_extents = Eigen::Vector3d::Constant(0.3);
  EXPECT_NEAR(sphere.SignedDistance(Eigen::Vector3d(0.0, 1.0, 1.0)), 0.7, 1e-12);
}

TEST(SceneTest, SurfaceParametrisationsMatchTheirObjects) {
  const Scene& scene = SharedSequence().scene();
  for (const SceneObject& object : scene.objects) {
    for (const Eigen::Vector3d& p : SurfaceSamples(scene, object)) {
      EXPECT_NEAR(object.SignedDistance(p), 0.0, 1e-9) << ObjectTypeName(object.type);
    }
  }
  // Normals of planar surfaces point into the room / out of objects.
  const Eigen::Vector3d room_center = scene.room.center();
  for (int i = 0; i < Scene::kNumRoomSurfaces; ++i) {
    const Surface& s = scene.surfaces[i];
    const Eigen::Vector3d p = s.Point(0.5 * s.extent_u, 0.5 * s.extent_v);
    EXPECT_GT(s.Normal(0, 0).dot(room_center - p), 0.0) << s.name;
  }
  for (const SceneObject& object : scene.objects) {
    for (int k = object.first_surface; k < object.first_surface + object.num_surfaces; ++k) {
      const Surface& s = scene.surfaces[k];
      const double u = 0.3 * s.extent_u, v = 0.6 * s.extent_v;
      const Eigen::Vector3d p =
          s.Point(s.kind == SurfaceKind::kDisc ? s.radius : u, s.kind == SurfaceKind::kDisc ? s.radius : v);
      const Eigen::Vector3d n = s.Normal(u, v);
      EXPECT_GT(object.SignedDistance(p + 0.01 * n), 0.0) << s.name;
      EXPECT_LT(object.SignedDistance(p - 0.01 * n), 0.0) << s.name;
    }
  }
}

TEST(SceneTest, IsDeterministicPerSeed) {
  const SceneOptions options = SmallSynthOptions().scene;
  const auto room = SampleRoom(options, 3);
  ASSERT_TRUE(room.ok());
  const std::vector<Eigen::Vector3d> keep_clear = {room->center()};
  const auto a = GenerateScene(options, 3, *room, keep_clear);
  const auto b = GenerateScene(options, 3, *room, keep_clear);
  const auto c = GenerateScene(options, 4, *room, keep_clear);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  ASSERT_EQ(a->objects.size(), b->objects.size());
  bool differs = false;
  for (size_t i = 0; i < a->objects.size(); ++i) {
    EXPECT_EQ(a->objects[i].center, b->objects[i].center);
    EXPECT_EQ(a->objects[i].half_extents, b->objects[i].half_extents);
    EXPECT_EQ(a->objects[i].textureless, b->objects[i].textureless);
    differs |= a->objects[i].center != c->objects[i].center;
  }
  EXPECT_TRUE(differs);
  for (size_t s = 0; s < a->surfaces.size(); ++s) {
    ASSERT_EQ(a->surfaces[s].texture.width(), b->surfaces[s].texture.width());
    EXPECT_EQ(a->surfaces[s].texture.Texel(0, 3, 2), b->surfaces[s].texture.Texel(0, 3, 2));
  }
  const auto other_room = SampleRoom(options, 4);
  ASSERT_TRUE(other_room.ok());
  EXPECT_NE(room->sizes(), other_room->sizes());
}

TEST(SceneTest, ValidationNamesTheField) {
  SceneOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.num_objects = 5;
  absl::Status status = options.Validate();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StrContains(status.message(), "num_objects")) << status;
  options = SceneOptions();
  options.room_size_max.x() = 4.0;  // below room_size_min
  EXPECT_TRUE(absl::StrContains(options.Validate().message(), "room_size_max"));
  options = SceneOptions();
  options.textureless_noise = 2.5;
  EXPECT_TRUE(absl::StrContains(options.Validate().message(), "textureless_noise"));
  options = SceneOptions();
  options.texel_size_m = 0.0;
  EXPECT_TRUE(absl::StrContains(options.Validate().message(), "texel_size_m"));
  options = SceneOptions();
  options.object_height_max_m = 3.0;  // above the lowest ceiling
  EXPECT_FALSE(options.Validate().ok());
}

TEST(SceneTest, FailsCleanlyWhenObjectsDoNotFit) {
  SceneOptions options = SmallSynthOptions().scene;
  options.room_size_min = options.room_size_max = Eigen::Vector3d(3.0, 3.0, 2.5);
  options.num_objects = 40;
  options.object_size_min_m = options.object_size_max_m = 0.8;
  options.max_placement_attempts = 200;
  const auto room = SampleRoom(options, 1);
  ASSERT_TRUE(room.ok());
  const auto scene = GenerateScene(options, 1, *room, {});
  EXPECT_EQ(scene.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(absl::StrContains(scene.status().message(), "could not place")) << scene.status();
}

}  // namespace
}  // namespace hislam
