// hislam_bench_meshing: marching cubes and mesh culling speed.
//
//   hislam_bench_meshing [grid_samples_per_axis (default 256)] [keyframes (default 100)]
//
// Field: a bumpy sphere filling most of a grid of n^3 samples (voxel 2 cm). Measured:
//   mc_dense_ms      ExtractMesh on the sampled grid (best of 3)
//   mc_chunked_ms    ExtractMeshChunked with the analytic field as the callback (field evaluation included)
//   cull_ms          CullMesh against `keyframes` cameras on a ring around the sphere, each with a 160x120
//                    depth map of the plain sphere
//   cull_half_ring_ms  the same with the keyframes of half of the ring (many vertices seen by none)
// Prints one `key value` pair per line.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <vector>

#include "common/core/parallel.h"
#include "common/core/timer.h"
#include "common/meshing/marching_cubes.h"
#include "common/meshing/mesh_culling.h"

namespace {

constexpr float kVoxel = 0.02f;

float Field(const Eigen::Vector3f& p, float radius) {
  return p.norm() - radius +
         0.02f * std::sin(11.0f * p.x()) * std::sin(13.0f * p.y()) * std::sin(7.0f * p.z());
}

}  // namespace

int main(int argc, char** argv) {
  using namespace hislam;
  const int n = argc > 1 ? std::atoi(argv[1]) : 256;
  const int num_keyframes = argc > 2 ? std::atoi(argv[2]) : 100;
  if (n < 4 || num_keyframes < 1) {
    std::fprintf(stderr, "usage: hislam_bench_meshing [samples_per_axis >= 4] [keyframes >= 1]\n");
    return 1;
  }
  const float half = 0.5f * kVoxel * (n - 1);
  const float radius = 0.8f * half;
  const Eigen::AlignedBox3f bounds(Eigen::Vector3f::Constant(-half), Eigen::Vector3f::Constant(half));
  const SdfFunction sdf = [&](const std::vector<Eigen::Vector3f>& points, std::vector<float>* values) {
    values->resize(points.size());
    ParallelFor(
        static_cast<int64_t>(points.size()),
        [&](int64_t begin, int64_t end) {
          for (int64_t i = begin; i < end; ++i) (*values)[i] = Field(points[i], radius);
        },
        4096);
    return absl::OkStatus();
  };

  Timer timer;
  const auto grid = SampleSdfGrid(bounds, kVoxel, sdf);
  if (!grid.ok()) {
    std::fprintf(stderr, "hislam_bench_meshing: %s\n", grid.status().ToString().c_str());
    return 1;
  }
  const double sample_ms = timer.ElapsedMilliseconds();

  double dense_ms = std::numeric_limits<double>::infinity();
  TriangleMesh mesh;
  for (int repeat = 0; repeat < 3; ++repeat) {
    timer.Restart();
    auto extracted = ExtractMesh(*grid);
    dense_ms = std::min(dense_ms, timer.ElapsedMilliseconds());
    if (!extracted.ok()) {
      std::fprintf(stderr, "hislam_bench_meshing: %s\n", extracted.status().ToString().c_str());
      return 1;
    }
    mesh = *std::move(extracted);
  }

  ChunkedMeshingOptions chunked_options;
  chunked_options.voxel_size = kVoxel;
  timer.Restart();
  const auto chunked = ExtractMeshChunked(bounds, sdf, chunked_options);
  const double chunked_ms = timer.ElapsedMilliseconds();
  if (!chunked.ok()) {
    std::fprintf(stderr, "hislam_bench_meshing: %s\n", chunked.status().ToString().c_str());
    return 1;
  }

  // Keyframes on a ring at 2.5 radii, looking at the centre (world up = +z; camera y down).
  CameraCalibration calibration;
  calibration.width = 640;
  calibration.height = 480;
  calibration.intrinsics = {500.0, 500.0, 319.5, 239.5};
  const int depth_width = 160, depth_height = 120;
  const PinholeIntrinsics depth_k = ScaleIntrinsics(calibration.intrinsics, 0.25, 0.25);
  std::vector<DepthImage> depths(num_keyframes, DepthImage(depth_width, depth_height));
  std::vector<CullingKeyframe> keyframes(num_keyframes);
  for (int k = 0; k < num_keyframes; ++k) {
    const double angle = 2.0 * M_PI * k / num_keyframes;
    const Eigen::Vector3d position(2.5 * radius * std::cos(angle), 2.5 * radius * std::sin(angle),
                                   0.3 * radius * std::sin(3.0 * angle));
    const Eigen::Vector3d forward = (-position).normalized();
    const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
    const Eigen::Vector3d down = forward.cross(right);
    Eigen::Matrix3d rotation;
    rotation << right, down, forward;
    keyframes[k].world_from_camera = Se3d(So3d::FromMatrix(rotation), position);
    keyframes[k].depth = &depths[k];
    const Eigen::Vector3d centre_in_camera = rotation.transpose() * (-position);
    for (int y = 0; y < depth_height; ++y) {
      for (int x = 0; x < depth_width; ++x) {
        const Eigen::Vector3d ray((x - depth_k.cx) / depth_k.fx, (y - depth_k.cy) / depth_k.fy, 1.0);
        const double a = ray.squaredNorm(), b = -2.0 * ray.dot(centre_in_camera);
        const double c = centre_in_camera.squaredNorm() - static_cast<double>(radius) * radius;
        const double disc = b * b - 4.0 * a * c;
        if (disc >= 0.0) depths[k].at(x, y) = static_cast<float>((-b - std::sqrt(disc)) / (2.0 * a));
      }
    }
  }
  MeshCullingSummary summary;
  timer.Restart();
  const auto culled = CullMesh(mesh, keyframes, calibration, {}, &summary);
  const double cull_ms = timer.ElapsedMilliseconds();
  if (!culled.ok()) {
    std::fprintf(stderr, "hislam_bench_meshing: %s\n", culled.status().ToString().c_str());
    return 1;
  }

  // Half of the ring: about half of the vertices are seen by no keyframe and test all of them.
  const std::vector<CullingKeyframe> half_ring(keyframes.begin(),
                                               keyframes.begin() + (num_keyframes + 1) / 2);
  MeshCullingSummary half_summary;
  timer.Restart();
  const auto half_culled = CullMesh(mesh, half_ring, calibration, {}, &half_summary);
  const double half_cull_ms = timer.ElapsedMilliseconds();
  if (!half_culled.ok()) {
    std::fprintf(stderr, "hislam_bench_meshing: %s\n", half_culled.status().ToString().c_str());
    return 1;
  }

  std::printf("threads %d\n", NumWorkerThreads());
  std::printf("grid_samples_per_axis %d\n", n);
  std::printf("sample_grid_ms %.1f\n", sample_ms);
  std::printf("mc_dense_ms %.1f\n", dense_ms);
  std::printf("mc_vertices %zu\n", mesh.vertices.size());
  std::printf("mc_faces %zu\n", mesh.faces.size());
  std::printf("mc_chunked_ms %.1f\n", chunked_ms);
  std::printf("mc_chunked_matches_dense %d\n",
              chunked->faces == mesh.faces && chunked->vertices == mesh.vertices ? 1 : 0);
  std::printf("cull_keyframes %d\n", num_keyframes);
  std::printf("cull_ms %.1f\n", cull_ms);
  std::printf("cull_kept_faces %lld\n", static_cast<long long>(summary.kept_faces));
  std::printf("cull_half_ring_keyframes %zu\n", half_ring.size());
  std::printf("cull_half_ring_ms %.1f\n", half_cull_ms);
  std::printf("cull_half_ring_kept_faces %lld\n", static_cast<long long>(half_summary.kept_faces));
  return 0;
}
