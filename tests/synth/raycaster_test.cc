#include "common/synth/raycaster.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "common/synth/mesh_export.h"
#include "common/synth/sequence.h"
#include "synth_test_helpers.h"

namespace hislam {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::unique_ptr<SyntheticSequence> MakeSequence(const SynthOptions& options) {
  auto created = SyntheticSequence::Create(options);
  EXPECT_TRUE(created.ok()) << created.status();
  return created.ok() ? std::move(created).value() : nullptr;
}

const SyntheticSequence& SharedSequence() {
  static const std::unique_ptr<SyntheticSequence> sequence = MakeSequence(SmallSynthOptions(11));
  return *sequence;
}

// A hand-made scene: 6 x 4 x 3 m room, one box, one cylinder, one sphere; no textures needed for geometry.
Scene HandMadeScene() {
  Scene scene;
  scene.room = Eigen::AlignedBox3d(Eigen::Vector3d(-3, -2, 0), Eigen::Vector3d(3, 2, 3));
  const char* names[6] = {"floor", "ceiling", "wall_x_min", "wall_x_max", "wall_y_min", "wall_y_max"};
  for (const char* name : names) {
    Surface s;
    s.name = name;
    s.texture = TextureMap::Bake(2, 2, 1.0, 1.0, false,
                                 [](double, double) { return Eigen::Vector3f(0.5f, 0.5f, 0.5f); });
    scene.surfaces.push_back(s);
  }
  const auto add = [&](ObjectType type, Eigen::Vector3d center, Eigen::Vector3d half, double yaw,
                       int surfaces) {
    SceneObject o;
    o.type = type;
    o.center = center;
    o.half_extents = half;
    o.yaw = yaw;
    o.first_surface = static_cast<int>(scene.surfaces.size());
    o.num_surfaces = surfaces;
    for (int i = 0; i < surfaces; ++i) scene.surfaces.push_back(scene.surfaces[0]);
    scene.objects.push_back(o);
  };
  add(ObjectType::kBox, Eigen::Vector3d(2.0, 0.0, 0.5), Eigen::Vector3d(0.4, 0.3, 0.5), kPi / 4, 6);
  add(ObjectType::kCylinder, Eigen::Vector3d(-2.0, 0.0, 0.6), Eigen::Vector3d(0.3, 0.3, 0.6), 0.0, 3);
  add(ObjectType::kSphere, Eigen::Vector3d(0.0, 1.2, 1.5), Eigen::Vector3d::Constant(0.25), 0.0, 1);
  return scene;
}

TEST(RaycasterTest, IntersectsPrimitivesAnalytically) {
  const Scene scene = HandMadeScene();
  const Raycaster caster(scene, RenderOptions());
  RayHit hit;
  const Eigen::Vector3d origin(0.0, 0.0, 1.0);
  // Straight down: the floor at 1 m; straight up: the ceiling at 2 m.
  ASSERT_TRUE(caster.Intersect(origin, Eigen::Vector3d(0, 0, -1), &hit));
  EXPECT_EQ(hit.surface, 0);
  EXPECT_NEAR(hit.t, 1.0, 1e-12);
  EXPECT_NEAR(hit.u, 3.0, 1e-12);
  EXPECT_NEAR(hit.v, 2.0, 1e-12);
  ASSERT_TRUE(caster.Intersect(origin, Eigen::Vector3d(0, 0, 2), &hit));  // t in units of the direction
  EXPECT_EQ(hit.surface, 1);
  EXPECT_NEAR(hit.t, 1.0, 1e-12);
  EXPECT_NEAR(hit.normal.z(), -1.0, 1e-12);
  // Along +x towards the box rotated by 45 degrees: on y = 0 its local y extent (0.3) binds, |x - 2| <= 0.3 /
  // cos 45.
  ASSERT_TRUE(caster.Intersect(Eigen::Vector3d(0, 0, 0.5), Eigen::Vector3d(1, 0, 0), &hit));
  const double corner = 2.0 - 0.3 / std::cos(kPi / 4);
  EXPECT_NEAR(hit.t, corner, 1e-9);
  EXPECT_GE(hit.surface, scene.objects[0].first_surface);
  EXPECT_LT(hit.surface, scene.objects[0].first_surface + 6);
  // Along -x to the cylinder side at x = -1.7; a ray from above hits its top cap.
  ASSERT_TRUE(caster.Intersect(Eigen::Vector3d(0, 0, 0.5), Eigen::Vector3d(-1, 0, 0), &hit));
  EXPECT_NEAR(hit.t, 1.7, 1e-12);
  EXPECT_EQ(hit.surface, scene.objects[1].first_surface);
  EXPECT_NEAR(hit.normal.x(), 1.0, 1e-12);
  EXPECT_NEAR(hit.u, 0.0, 1e-9);   // the point at angle 0 (+x side of the axis)
  EXPECT_NEAR(hit.v, 0.5, 1e-12);  // height above the cylinder's bottom
  ASSERT_TRUE(caster.Intersect(Eigen::Vector3d(-2.1, 0.1, 2.5), Eigen::Vector3d(0, 0, -1), &hit));
  EXPECT_NEAR(hit.t, 2.5 - 1.2, 1e-12);
  EXPECT_EQ(hit.surface, scene.objects[1].first_surface + 1);
  // Towards the sphere centre from 1 m away: hit at 0.75 m.
  const Eigen::Vector3d from(0.0, 0.2, 1.5);
  ASSERT_TRUE(caster.Intersect(from, Eigen::Vector3d(0, 1, 0), &hit));
  EXPECT_NEAR(hit.t, 0.75, 1e-12);
  EXPECT_EQ(hit.surface, scene.objects[2].first_surface);
  EXPECT_NEAR(hit.normal.y(), -1.0, 1e-12);
  // A ray passing 1 mm beside the sphere misses it and hits the wall.
  ASSERT_TRUE(caster.Intersect(Eigen::Vector3d(0.251, 0.2, 1.5), Eigen::Vector3d(0, 1, 0), &hit));
  EXPECT_EQ(hit.surface, 5);
  EXPECT_NEAR(hit.t, 1.8, 1e-12);
}

TEST(RaycasterTest, DepthIsCameraZOfTheHitPoint) {
  const SyntheticSequence& sequence = SharedSequence();
  const auto frame = sequence.RenderFrame(5);
  ASSERT_TRUE(frame.ok());
  const PinholeIntrinsics& k = sequence.calibration().intrinsics;
  const Se3d& pose = frame->world_from_camera;
  int checked = 0;
  for (int y = 3; y < frame->depth.height; y += 17) {
    for (int x = 5; x < frame->depth.width; x += 19) {
      const double z = frame->depth.at(x, y);
      ASSERT_GT(z, 0.0);
      const Eigen::Vector3d ray_camera((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);
      RayHit hit;
      const Eigen::Vector3d direction = pose.rotation() * ray_camera.normalized();
      ASSERT_TRUE(sequence.raycaster().Intersect(pose.translation(), direction, &hit));
      const Eigen::Vector3d point_camera = pose.Inverse() * (pose.translation() + hit.t * direction);
      EXPECT_NEAR(point_camera.z(), z, 1e-5 * z);
      ++checked;
    }
  }
  EXPECT_GT(checked, 30);
}

// Bilinear interpolation of inverse depth (exact for planes) at a sub-pixel position; false near
// discontinuities.
bool InterpolateDepth(const DepthImage& depth, double u, double v, double* z) {
  const int x0 = static_cast<int>(std::floor(u)), y0 = static_cast<int>(std::floor(v));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= depth.width || y0 + 1 >= depth.height) return false;
  const double fx = u - x0, fy = v - y0;
  const float d[4] = {depth.at(x0, y0), depth.at(x0 + 1, y0), depth.at(x0, y0 + 1), depth.at(x0 + 1, y0 + 1)};
  const float lo = *std::min_element(d, d + 4), hi = *std::max_element(d, d + 4);
  if (lo <= 0.0f || hi > 1.05f * lo) return false;
  // Inverse depth is affine in the pixel coordinates on a plane: a 2 x 2 patch that is not (beyond curvature)
  // straddles a depth edge or crease, where interpolation is meaningless.
  const double non_affine = std::abs(1.0 / d[0] + 1.0 / d[3] - 1.0 / d[1] - 1.0 / d[2]);
  if (non_affine > 1e-3 / lo) return false;
  const double inv =
      (1 - fx) * (1 - fy) / d[0] + fx * (1 - fy) / d[1] + (1 - fx) * fy / d[2] + fx * fy / d[3];
  *z = 1.0 / inv;
  return true;
}

TEST(RaycasterTest, DepthIsConsistentAcrossViews) {
  const SyntheticSequence& sequence = SharedSequence();
  const PinholeIntrinsics& k = sequence.calibration().intrinsics;
  for (const auto& [i, j] : {std::pair<int, int>{3, 5}, {10, 12}, {20, 23}}) {
    const auto fi = sequence.RenderFrame(i), fj = sequence.RenderFrame(j);
    ASSERT_TRUE(fi.ok() && fj.ok());
    const Se3d j_from_i = fj->world_from_camera.Inverse() * fi->world_from_camera;
    int compared = 0, agree = 0, total = 0;
    double color_error = 0.0;
    for (int y = 0; y < fi->depth.height; ++y) {
      for (int x = 0; x < fi->depth.width; ++x) {
        ++total;
        const double z = fi->depth.at(x, y);
        const Eigen::Vector3d p_i(z * (x - k.cx) / k.fx, z * (y - k.cy) / k.fy, z);
        const Eigen::Vector3d p_j = j_from_i * p_i;
        if (p_j.z() <= 0.0) continue;
        const double u = k.fx * p_j.x() / p_j.z() + k.cx, v = k.fy * p_j.y() / p_j.z() + k.cy;
        double zj;
        if (!InterpolateDepth(fj->depth, u, v, &zj)) continue;
        if (p_j.z() > zj + 0.01) continue;  // occluded in view j
        ++compared;
        if (std::abs(p_j.z() - zj) < 1e-3) ++agree;
        const int uj = static_cast<int>(std::lround(u)), vj = static_cast<int>(std::lround(v));
        for (int c = 0; c < 3; ++c) color_error += std::abs(fi->rgb.at(x, y)[c] - fj->rgb.at(uj, vj)[c]);
      }
    }
    ASSERT_GT(compared, total / 3) << i << " -> " << j;
    EXPECT_GT(agree, 0.98 * compared) << i << " -> " << j << ": " << agree << " / " << compared;
    // Lambertian shading: corresponding pixels have similar colours (nearest-pixel lookup, textured scene).
    EXPECT_LT(color_error / (3.0 * compared), 12.0) << i << " -> " << j;
  }
}

// Brute-force nearest ray-triangle intersection (Moller-Trumbore).
double CastMesh(const TriangleMesh& mesh, const Eigen::Vector3d& origin, const Eigen::Vector3d& direction) {
  double best = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3i& f : mesh.faces) {
    const Eigen::Vector3d a = mesh.vertices[f[0]].cast<double>();
    const Eigen::Vector3d e1 = mesh.vertices[f[1]].cast<double>() - a;
    const Eigen::Vector3d e2 = mesh.vertices[f[2]].cast<double>() - a;
    const Eigen::Vector3d p = direction.cross(e2);
    const double det = e1.dot(p);
    if (std::abs(det) < 1e-14) continue;
    const Eigen::Vector3d s = origin - a;
    const double b1 = s.dot(p) / det;
    if (b1 < 0.0 || b1 > 1.0) continue;
    const Eigen::Vector3d q = s.cross(e1);
    const double b2 = direction.dot(q) / det;
    if (b2 < 0.0 || b1 + b2 > 1.0) continue;
    const double t = e2.dot(q) / det;
    if (t > 1e-9 && t < best) best = t;
  }
  return best;
}

TEST(RaycasterTest, DepthAgreesWithRayCastingTheExportedMesh) {
  const SyntheticSequence& sequence = SharedSequence();
  const TriangleMesh mesh = sequence.GroundTruthMesh();
  ASSERT_GT(mesh.faces.size(), 1000u);
  const PinholeIntrinsics& k = sequence.calibration().intrinsics;
  int rays = 0, agree = 0, exact = 0;
  for (int index : {0, 13, 27}) {
    const auto frame = sequence.RenderFrame(index);
    ASSERT_TRUE(frame.ok());
    const Se3d& pose = frame->world_from_camera;
    for (int y = 4; y < frame->depth.height; y += 11) {
      for (int x = 4; x < frame->depth.width; x += 11) {
        const Eigen::Vector3d direction =
            pose.rotation() * Eigen::Vector3d((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);
        const double t =
            CastMesh(mesh, pose.translation(), direction);  // = depth: direction has camera z = 1
        ASSERT_TRUE(std::isfinite(t)) << "the mesh is closed around the camera";
        const double error = std::abs(t - frame->depth.at(x, y));
        ++rays;
        agree += error < 2e-3;
        exact += error < 1e-5;
      }
    }
  }
  EXPECT_GE(agree, 0.97 * rays) << agree << " / " << rays;
  EXPECT_GE(exact, 0.5 * rays) << "planar surfaces are exact: " << exact << " / " << rays;
}

TEST(RaycasterTest, RenderingIsDeterministicAndThreadIndependent) {
  SynthOptions options = SmallSynthOptions(21, 10);
  options.render.noise_sigma = 2.0;
  const auto a = MakeSequence(options);
  const auto b = MakeSequence(options);
  options.seed = 22;
  const auto c = MakeSequence(options);
  ASSERT_TRUE(a && b && c);
  const auto fa = a->RenderFrame(4, true), fb = b->RenderFrame(4, false), fc = c->RenderFrame(4, true);
  ASSERT_TRUE(fa.ok() && fb.ok() && fc.ok());
  EXPECT_EQ(fa->rgb.pixels, fb->rgb.pixels);
  EXPECT_EQ(fa->depth.meters, fb->depth.meters);
  EXPECT_NE(fa->rgb.pixels, fc->rgb.pixels);
  EXPECT_NE(fa->depth.meters, fc->depth.meters);
  EXPECT_FALSE(a->RenderFrame(10).ok());
  EXPECT_FALSE(a->RenderFrame(-1).ok());
}

double MeanIntensity(const RgbImage& image) {
  double sum = 0.0;
  for (uint8_t v : image.pixels) sum += v;
  return sum / image.pixels.size();
}

double GradientEnergy(const RgbImage& image) {
  double sum = 0.0;
  for (int y = 0; y < image.height; ++y) {
    for (int x = 1; x < image.width; ++x) sum += std::abs(image.at(x, y)[1] - image.at(x - 1, y)[1]);
  }
  return sum / (image.height * (image.width - 1));
}

TEST(RaycasterTest, NoiseBlurAndExposureChangeOnlyTheImage) {
  const SynthOptions base = SmallSynthOptions(31, 60);
  SynthOptions noisy = base, blurred = base, exposed = base;
  noisy.render.noise_sigma = 4.0;
  blurred.render.blur_sigma_px = 1.5;
  exposed.render.exposure_amplitude = 0.3;
  exposed.render.exposure_period_s = 2.0;
  const auto s0 = MakeSequence(base), s1 = MakeSequence(noisy), s2 = MakeSequence(blurred),
             s3 = MakeSequence(exposed);
  ASSERT_TRUE(s0 && s1 && s2 && s3);
  const auto f0 = s0->RenderFrame(7), f1 = s1->RenderFrame(7), f2 = s2->RenderFrame(7);
  ASSERT_TRUE(f0.ok() && f1.ok() && f2.ok());
  EXPECT_EQ(f0->depth.meters, f1->depth.meters);
  EXPECT_EQ(f0->depth.meters, f2->depth.meters);
  // Noise: the difference has about the requested standard deviation (clipping at 0/255 aside).
  double sum_sq = 0.0;
  for (size_t i = 0; i < f0->rgb.pixels.size(); ++i) {
    const double d = static_cast<double>(f1->rgb.pixels[i]) - f0->rgb.pixels[i];
    sum_sq += d * d;
  }
  EXPECT_NEAR(std::sqrt(sum_sq / f0->rgb.pixels.size()), 4.0, 0.5);
  // Blur removes high-frequency energy but keeps the mean.
  EXPECT_LT(GradientEnergy(f2->rgb), 0.8 * GradientEnergy(f0->rgb));
  EXPECT_NEAR(MeanIntensity(f2->rgb), MeanIntensity(f0->rgb), 1.0);
  // Exposure: the gain varies smoothly over frames and scales the image brightness accordingly.
  double min_gain = 10.0, max_gain = 0.0;
  for (int i = 0; i < 60; ++i) {
    min_gain = std::min(min_gain, s3->ExposureGain(i));
    max_gain = std::max(max_gain, s3->ExposureGain(i));
    if (i > 0) EXPECT_LT(std::abs(s3->ExposureGain(i) - s3->ExposureGain(i - 1)), 0.04);
    EXPECT_EQ(s0->ExposureGain(i), 1.0);
  }
  EXPECT_LT(min_gain, 0.8);
  EXPECT_GT(max_gain, 1.2);
  int frame_index = 0;
  for (int i = 0; i < 60; ++i) {
    if (std::abs(s3->ExposureGain(i) - 1.0) > std::abs(s3->ExposureGain(frame_index) - 1.0)) frame_index = i;
  }
  const auto g0 = s0->RenderFrame(frame_index), g3 = s3->RenderFrame(frame_index);
  ASSERT_TRUE(g0.ok() && g3.ok());
  const double ratio = MeanIntensity(g3->rgb) / MeanIntensity(g0->rgb);
  EXPECT_NEAR(ratio, s3->ExposureGain(frame_index), 0.05);
}

TEST(RaycasterTest, ValidatesOptions) {
  RenderOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.noise_sigma = -1.0;
  EXPECT_FALSE(options.Validate().ok());
  options = RenderOptions();
  options.exposure_amplitude = 1.0;
  EXPECT_FALSE(options.Validate().ok());
  options = RenderOptions();
  options.blur_sigma_px = std::nan("");
  EXPECT_FALSE(options.Validate().ok());
}

}  // namespace
}  // namespace hislam
