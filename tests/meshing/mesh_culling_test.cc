#include "common/meshing/mesh_culling.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "common/meshing/marching_cubes.h"

namespace hislam {
namespace {

using ::testing::HasSubstr;

// 64x48 camera with a 77 x 62 degree field of view.
CameraCalibration TestCalibration() {
  CameraCalibration calibration;
  calibration.width = 64;
  calibration.height = 48;
  calibration.intrinsics = {40.0, 40.0, 31.5, 23.5};
  return calibration;
}

// Appends a small triangle (1 cm) around `centre`, with a colour and normal per vertex.
void AddTriangle(TriangleMesh* mesh, const Eigen::Vector3f& centre, uint8_t tag) {
  const int base = static_cast<int>(mesh->vertices.size());
  for (const Eigen::Vector3f& offset :
       {Eigen::Vector3f(-0.005f, 0.0f, 0.0f), Eigen::Vector3f(0.005f, 0.0f, 0.0f),
        Eigen::Vector3f(0.0f, 0.005f, 0.0f)}) {
    mesh->vertices.push_back(centre + offset);
    mesh->colors.emplace_back(tag, tag, tag);
    mesh->normals.emplace_back(0.0f, 0.0f, -1.0f);
  }
  mesh->faces.emplace_back(base, base + 1, base + 2);
}

// The tags of the kept triangles, in order.
std::vector<int> KeptTags(const TriangleMesh& mesh) {
  std::vector<int> tags;
  for (const Eigen::Vector3i& f : mesh.faces) tags.push_back(mesh.colors[f[0]][0]);
  return tags;
}

TEST(MeshCullingTest, KeepsFacesInsideTheFrustum) {
  TriangleMesh mesh;
  AddTriangle(&mesh, {0.0f, 0.0f, 2.0f}, 1);    // in front: kept
  AddTriangle(&mesh, {0.0f, 0.0f, -2.0f}, 2);   // behind the camera
  AddTriangle(&mesh, {10.0f, 0.0f, 2.0f}, 3);   // right of the image
  AddTriangle(&mesh, {0.0f, -5.0f, 2.0f}, 4);   // above the image
  AddTriangle(&mesh, {0.0f, 0.0f, 20.0f}, 5);   // beyond far_m
  AddTriangle(&mesh, {0.0f, 0.0f, 0.005f}, 6);  // nearer than near_m
  AddTriangle(&mesh, {1.4f, 1.0f, 2.0f}, 7);    // near the bottom-right corner, inside: kept
  const std::vector<CullingKeyframe> keyframes = {{Se3d(), nullptr}};
  MeshCullingSummary summary;
  const auto culled = CullMesh(mesh, keyframes, TestCalibration(), {}, &summary);
  ASSERT_TRUE(culled.ok()) << culled.status();
  EXPECT_EQ(KeptTags(*culled), std::vector<int>({1, 7}));
  EXPECT_EQ(culled->vertices.size(), 6u);  // unreferenced vertices removed
  ASSERT_TRUE(culled->HasColors());
  ASSERT_TRUE(culled->HasNormals());
  EXPECT_EQ(culled->vertices[0], mesh.vertices[0]);
  EXPECT_EQ(culled->vertices[3], mesh.vertices[18]);
  EXPECT_EQ(summary.input_faces, 7);
  EXPECT_EQ(summary.kept_faces, 2);
  EXPECT_EQ(summary.input_vertices, 21);
  EXPECT_EQ(summary.kept_vertices, 6);
}

TEST(MeshCullingTest, RemovesFacesBehindTheObservedDepth) {
  TriangleMesh mesh;
  AddTriangle(&mesh, {0.0f, 0.0f, 1.0f}, 1);   // in front of the surface (free space): kept
  AddTriangle(&mesh, {0.0f, 0.0f, 2.0f}, 2);   // on it: kept
  AddTriangle(&mesh, {0.0f, 0.0f, 2.04f}, 3);  // within the 5 cm margin: kept
  AddTriangle(&mesh, {0.0f, 0.0f, 2.1f}, 4);   // hidden
  AddTriangle(&mesh, {0.2f, 0.1f, 3.0f}, 5);   // hidden
  DepthImage depth(32, 24);                    // half resolution
  depth.meters.assign(depth.meters.size(), 2.0f);
  const auto culled = CullMesh(mesh, {{Se3d(), &depth}}, TestCalibration());
  ASSERT_TRUE(culled.ok()) << culled.status();
  EXPECT_EQ(KeptTags(*culled), std::vector<int>({1, 2, 3}));

  MeshCullingOptions wide;
  wide.depth_margin_m = 0.2;
  const auto kept_more = CullMesh(mesh, {{Se3d(), &depth}}, TestCalibration(), wide);
  ASSERT_TRUE(kept_more.ok()) << kept_more.status();
  EXPECT_EQ(KeptTags(*kept_more), std::vector<int>({1, 2, 3, 4}));
}

TEST(MeshCullingTest, LooksUpDepthMapsOfAnyResolution) {
  // Left half of the image observes a wall at 1 m, the right half one at 5 m.
  for (const int width : {16, 64, 128}) {
    DepthImage depth(width, width * 3 / 4);
    for (int y = 0; y < depth.height; ++y) {
      for (int x = 0; x < depth.width; ++x) depth.at(x, y) = x < width / 2 ? 1.0f : 5.0f;
    }
    TriangleMesh mesh;
    AddTriangle(&mesh, {-0.8f, 0.0f, 3.0f}, 1);   // u = 20.8: left, hidden behind the 1 m wall
    AddTriangle(&mesh, {0.8f, 0.0f, 3.0f}, 2);    // u = 42.2: right, in front of the 5 m wall
    AddTriangle(&mesh, {0.09f, 0.0f, 3.0f}, 3);   // u = 32.7: just right of the middle, kept
    AddTriangle(&mesh, {-0.09f, 0.0f, 3.0f}, 4);  // u = 30.3: just left of it, hidden
    const auto culled = CullMesh(mesh, {{Se3d(), &depth}}, TestCalibration());
    ASSERT_TRUE(culled.ok()) << culled.status();
    EXPECT_EQ(KeptTags(*culled), std::vector<int>({2, 3})) << width;
  }
}

TEST(MeshCullingTest, AnyKeyframeMaySeeAFace) {
  TriangleMesh mesh;
  AddTriangle(&mesh, {0.0f, 0.0f, 2.0f}, 1);
  AddTriangle(&mesh, {0.0f, 0.0f, -2.0f}, 2);
  AddTriangle(&mesh, {5.0f, 0.0f, 0.0f}, 3);  // beside both cameras
  // The second camera sits at x = -1 and looks along -z (rotated by pi about y).
  const Se3d looking_back(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY())),
                          Eigen::Vector3d(-1.0, 0.0, 0.0));
  DepthImage far_wall(64, 48);
  far_wall.meters.assign(far_wall.meters.size(), 4.0f);
  const auto one = CullMesh(mesh, {{Se3d(), nullptr}}, TestCalibration());
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_EQ(KeptTags(*one), std::vector<int>({1}));
  const auto two = CullMesh(mesh, {{Se3d(), nullptr}, {looking_back, &far_wall}}, TestCalibration());
  ASSERT_TRUE(two.ok()) << two.status();
  EXPECT_EQ(KeptTags(*two), std::vector<int>({1, 2}));
}

TEST(MeshCullingTest, InvalidDepthPixelsFollowTheOption) {
  TriangleMesh mesh;
  AddTriangle(&mesh, {0.0f, 0.0f, 2.0f}, 1);
  DepthImage holes(64, 48);  // all zero: nothing measured
  const auto strict = CullMesh(mesh, {{Se3d(), &holes}}, TestCalibration());
  ASSERT_TRUE(strict.ok()) << strict.status();
  EXPECT_TRUE(strict->faces.empty());
  EXPECT_TRUE(strict->vertices.empty());
  MeshCullingOptions lenient;
  lenient.keep_where_depth_invalid = true;
  const auto kept = CullMesh(mesh, {{Se3d(), &holes}}, TestCalibration(), lenient);
  ASSERT_TRUE(kept.ok()) << kept.status();
  EXPECT_EQ(kept->faces.size(), 1u);
}

TEST(MeshCullingTest, FaceRulesDecideFacesOnTheFrustumBorder) {
  // At z = 2 the image's right border is at x = (63.5 - 31.5) / 40 * 2 = 1.6.
  TriangleMesh mesh;
  mesh.vertices = {
      {1.5f, 0.0f, 2.0f}, {1.7f, 0.0f, 2.0f}, {1.7f, 0.1f, 2.0f},    // one vertex inside, centroid out
      {1.5f, 0.0f, 2.0f}, {1.5f, 0.1f, 2.0f}, {1.65f, 0.0f, 2.0f}};  // centroid inside
  mesh.faces = {{0, 1, 2}, {3, 4, 5}};
  const std::vector<CullingKeyframe> keyframes = {{Se3d(), nullptr}};
  MeshCullingOptions options;
  std::vector<size_t> kept;
  for (const FaceCullingRule rule :
       {FaceCullingRule::kAllVertices, FaceCullingRule::kAnyVertex, FaceCullingRule::kCentroid}) {
    options.face_rule = rule;
    const auto culled = CullMesh(mesh, keyframes, TestCalibration(), options);
    ASSERT_TRUE(culled.ok()) << culled.status();
    kept.push_back(culled->faces.size());
  }
  EXPECT_EQ(kept, std::vector<size_t>({0, 2, 1}));
}

// A marching-cubes sphere seen from one side with a rendered depth map keeps the visible cap only.
TEST(MeshCullingTest, KeepsTheVisibleCapOfASphere) {
  const float radius = 0.5f;
  const SdfFunction sphere = [&](const std::vector<Eigen::Vector3f>& points, std::vector<float>* sdf) {
    sdf->resize(points.size());
    for (size_t i = 0; i < points.size(); ++i) (*sdf)[i] = points[i].norm() - radius;
    return absl::OkStatus();
  };
  ChunkedMeshingOptions meshing;
  meshing.voxel_size = 0.04f;
  const auto mesh = ExtractMeshChunked({Eigen::Vector3f::Constant(-0.6f), Eigen::Vector3f::Constant(0.6f)},
                                       sphere, meshing);
  ASSERT_TRUE(mesh.ok()) << mesh.status();

  // Camera at z = -2 looking at the origin; depth from ray-sphere intersection (0 where the ray misses).
  const CameraCalibration calibration = TestCalibration();
  const Se3d world_from_camera(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.0, 0.0, -2.0));
  DepthImage depth(calibration.width, calibration.height);
  for (int y = 0; y < depth.height; ++y) {
    for (int x = 0; x < depth.width; ++x) {
      const Eigen::Vector3d ray((x - calibration.intrinsics.cx) / calibration.intrinsics.fx,
                                (y - calibration.intrinsics.cy) / calibration.intrinsics.fy, 1.0);
      const Eigen::Vector3d centre_in_camera(0.0, 0.0, 2.0);
      // |t ray - c|^2 = r^2, nearest root; depth along z is t since ray.z = 1.
      const double a = ray.squaredNorm(), b = -2.0 * ray.dot(centre_in_camera);
      const double c = centre_in_camera.squaredNorm() - radius * radius;
      const double disc = b * b - 4 * a * c;
      if (disc >= 0.0) depth.at(x, y) = static_cast<float>((-b - std::sqrt(disc)) / (2 * a));
    }
  }
  MeshCullingSummary summary;
  const auto culled = CullMesh(*mesh, {{world_from_camera, &depth}}, calibration, {}, &summary);
  ASSERT_TRUE(culled.ok()) << culled.status();
  ASSERT_GT(culled->faces.size(), mesh->faces.size() / 4);
  EXPECT_LT(culled->faces.size(), mesh->faces.size() / 2);
  // The camera sees the cap z < -r^2 / 2 = -0.125; the depth margin and pixel size let in a little more.
  for (const Eigen::Vector3f& v : culled->vertices) EXPECT_LT(v.z(), 0.05f);
  // Where the surface faces the camera (z < -0.4), the nearest-pixel depth is within the margin: all kept.
  int front_faces = 0, front_kept = 0;
  for (const Eigen::Vector3i& f : mesh->faces) front_faces += mesh->vertices[f[0]].z() < -0.4f;
  for (const Eigen::Vector3i& f : culled->faces) front_kept += culled->vertices[f[0]].z() < -0.4f;
  EXPECT_GT(front_faces, 0);
  EXPECT_EQ(front_kept, front_faces);
}

TEST(MeshCullingTest, RejectsInvalidInput) {
  TriangleMesh mesh;
  AddTriangle(&mesh, {0.0f, 0.0f, 2.0f}, 1);
  CameraCalibration distorted = TestCalibration();
  distorted.distortion.k1 = 0.1;
  EXPECT_THAT(std::string(CullMesh(mesh, {{Se3d(), nullptr}}, distorted).status().message()),
              HasSubstr("distortion"));

  DepthImage broken(4, 4);
  broken.meters.resize(3);
  EXPECT_THAT(std::string(CullMesh(mesh, {{Se3d(), &broken}}, TestCalibration()).status().message()),
              HasSubstr("depth map"));

  TriangleMesh bad_faces = mesh;
  bad_faces.faces.emplace_back(0, 1, 7);
  EXPECT_THAT(std::string(CullMesh(bad_faces, {{Se3d(), nullptr}}, TestCalibration()).status().message()),
              HasSubstr("face 1"));

  MeshCullingOptions options;
  options.far_m = 0.0;
  EXPECT_THAT(std::string(options.Validate().message()), HasSubstr("far_m"));
  options = {};
  options.near_m = -1.0;
  EXPECT_THAT(std::string(options.Validate().message()), HasSubstr("near_m"));
  options = {};
  options.depth_margin_m = -0.1;
  EXPECT_THAT(std::string(options.Validate().message()), HasSubstr("depth_margin_m"));

  // No keyframes: nothing was observed.
  const auto none = CullMesh(mesh, {}, TestCalibration());
  ASSERT_TRUE(none.ok()) << none.status();
  EXPECT_TRUE(none->faces.empty());
}

}  // namespace
}  // namespace hislam
