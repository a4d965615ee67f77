#include "common/mapping/neural_map.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <cmath>
#include <limits>
#include <vector>

#include "common/camera/image_tensor.h"
#include "common/eval/mesh_metrics.h"
#include "common/meshing/mesh_culling.h"
#include "common/synth/sequence.h"

namespace hislam {
namespace {

CameraCalibration SmallCamera(int width = 64, int height = 48) {
  CameraCalibration c;
  c.width = width;
  c.height = height;
  c.intrinsics = {0.8 * width, 0.8 * width, (width - 1) / 2.0, (height - 1) / 2.0};
  return c;
}

// A cheap field for CPU tests: 8 levels, 2^12 rows, 8 cm finest cells.
NeuralMapOptions SmallOptions() {
  NeuralMapOptions options;
  options.field.hash_grid.num_levels = 8;
  options.field.hash_grid.log2_table_size = 12;
  options.field.hash_grid.finest_cell_size_m = 0.08;
  options.rays_per_iteration = 256;
  return options;
}

// A keyframe looking down +z at a fronto-parallel plane at `depth` metres, random texture.
MapKeyframe PlaneKeyframe(int64_t id, const CameraCalibration& c, double depth, const Se3d& pose = Se3d()) {
  MapKeyframe k;
  k.id = id;
  k.world_from_camera = pose;
  k.image = torch::randint(0, 256, {3, c.height, c.width}, torch::kInt64).to(torch::kUInt8);
  k.depth = torch::full({c.height / 4, c.width / 4}, static_cast<float>(depth));
  return k;
}

TEST(NeuralMapTest, RejectsBadKeyframesAndKeepsState) {
  const CameraCalibration c = SmallCamera();
  auto map = NeuralMap::Create(SmallOptions(), c);
  ASSERT_TRUE(map.ok()) << map.status();
  ASSERT_TRUE((*map)->UpsertKeyframe(PlaneKeyframe(0, c, 2.0)).ok());

  MapKeyframe wrong_size = PlaneKeyframe(1, c, 2.0);
  wrong_size.image = torch::zeros({3, c.height, c.width + 8}, torch::kUInt8);
  EXPECT_EQ((*map)->UpsertKeyframe(wrong_size).code(), absl::StatusCode::kInvalidArgument);

  MapKeyframe nan_pose = PlaneKeyframe(1, c, 2.0);
  nan_pose.world_from_camera = Se3d(So3d(), Eigen::Vector3d(std::nan(""), 0.0, 0.0));
  EXPECT_EQ((*map)->UpsertKeyframe(nan_pose).code(), absl::StatusCode::kInvalidArgument);

  MapKeyframe other_grid = PlaneKeyframe(1, c, 2.0);
  other_grid.depth = torch::full({c.height / 8, c.width / 8}, 2.0f);
  EXPECT_EQ((*map)->UpsertKeyframe(other_grid).code(), absl::StatusCode::kInvalidArgument);

  EXPECT_EQ((*map)->RemoveKeyframe(42).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ((*map)->SetPoses({{42, Se3d()}}).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ((*map)->num_keyframes(), 1);
  EXPECT_EQ((*map)->pending_iterations(), 10);
}

TEST(NeuralMapTest, OwesTenIterationsPerKeyframeAndFiftyAfterGlobalUpdate) {
  const CameraCalibration c = SmallCamera();
  auto map = NeuralMap::Create(SmallOptions(), c);
  ASSERT_TRUE(map.ok());
  ASSERT_TRUE((*map)->UpsertKeyframe(PlaneKeyframe(0, c, 2.0)).ok());
  ASSERT_TRUE((*map)->UpsertKeyframe(PlaneKeyframe(1, c, 2.0)).ok());
  // Re-feeding a known keyframe (new image or depth from the tracker, inside the box) owes nothing.
  ASSERT_TRUE((*map)->UpsertKeyframe(PlaneKeyframe(1, c, 1.9)).ok());
  EXPECT_EQ((*map)->stats().bounds_growths, 0);
  EXPECT_EQ((*map)->pending_iterations(), 20);
  auto run = (*map)->RunPendingIterations(5);
  ASSERT_TRUE(run.ok()) << run.status();
  EXPECT_EQ(run->iterations, 5);
  EXPECT_EQ((*map)->pending_iterations(), 15);
  ASSERT_TRUE((*map)->SetPoses({{0, Se3d()}, {1, Se3d()}}).ok());
  EXPECT_EQ((*map)->pending_iterations(), 65);
  EXPECT_EQ((*map)->stats().global_updates, 1);
}

TEST(NeuralMapTest, GrowsFieldWhenKeyframesLeaveItsBox) {
  const CameraCalibration c = SmallCamera();
  auto map = NeuralMap::Create(SmallOptions(), c);
  ASSERT_TRUE(map.ok());
  ASSERT_TRUE((*map)->UpsertKeyframe(PlaneKeyframe(0, c, 2.0)).ok());
  const AxisAlignedBox first = (*map)->field_box();
  EXPECT_LE(first.min.z(), 0.0);
  EXPECT_GE(first.max.z(), 2.0);
  EXPECT_EQ((*map)->stats().bounds_growths, 0);
  ASSERT_TRUE((*map)->RunPendingIterations().ok());
  // What the field learned in the first box, probed at points inside it.
  const torch::Tensor probe = torch::tensor({{0.0f, 0.0f, 1.9f}, {0.2f, -0.1f, 2.0f}, {-0.3f, 0.2f, 1.0f}});
  auto before = (*map)->field()->Query(probe, /*need_gradient=*/false);
  ASSERT_TRUE(before.ok()) << before.status();
  // A camera 3 m to the side sees a plane outside the first box.
  ASSERT_TRUE(
      (*map)->UpsertKeyframe(PlaneKeyframe(1, c, 2.0, Se3d(So3d(), Eigen::Vector3d(3.0, 0, 0)))).ok());
  const AxisAlignedBox grown = (*map)->field_box();
  EXPECT_EQ((*map)->stats().bounds_growths, 1);
  EXPECT_GE(grown.max.x(), (*map)->observed_bounds().max().x());
  EXPECT_LE(grown.min.x(), first.min.x());
  // Growing keeps the field (no retraining owed: only the new keyframe's iterations are pending) ...
  EXPECT_EQ((*map)->pending_iterations(), 10);
  auto after = (*map)->field()->Query(probe, /*need_gradient=*/false);
  ASSERT_TRUE(after.ok()) << after.status();
  EXPECT_TRUE(torch::equal(before->sdf, after->sdf));
  // ... and the new region is inside it.
  auto far = (*map)->field()->Query(torch::tensor({{3.0f, 0.0f, 2.0f}}), /*need_gradient=*/false);
  ASSERT_TRUE(far.ok()) << far.status();
  EXPECT_TRUE(far->inside[0].item<bool>());

  NeuralMapOptions fixed = SmallOptions();
  fixed.fixed_bounds = true;
  fixed.bounds = AxisAlignedBox{Eigen::Vector3d(-2, -2, -1), Eigen::Vector3d(2, 2, 3)};
  auto fixed_map = NeuralMap::Create(fixed, c);
  ASSERT_TRUE(fixed_map.ok());
  ASSERT_TRUE(
      (*fixed_map)->UpsertKeyframe(PlaneKeyframe(1, c, 2.0, Se3d(So3d(), Eigen::Vector3d(3.0, 0, 0)))).ok());
  EXPECT_EQ((*fixed_map)->stats().bounds_growths, 0);
  EXPECT_EQ((*fixed_map)->field_box().max.x(), 2.0);
}

TEST(NeuralMapTest, KeyframeStacksGrowByDoublingNotPerKeyframe) {
  // The stacks are rebuilt after each new keyframe; their storage doubles when it runs out (from 8 rows), so
  // 20 keyframes take 3 allocations per stack (8, 18, 38 rows) for the images and the depths. One allocation
  // per keyframe made the CUDA caching allocator's reserve grow with the square of the keyframes.
  const CameraCalibration c = SmallCamera(32, 24);
  NeuralMapOptions options = SmallOptions();
  options.rays_per_iteration = 32;
  auto map = NeuralMap::Create(options, c);
  ASSERT_TRUE(map.ok());
  for (int64_t id = 0; id < 20; ++id) {
    ASSERT_TRUE(
        (*map)
            ->UpsertKeyframe(PlaneKeyframe(id, c, 2.0, Se3d(So3d(), Eigen::Vector3d(0.01 * id, 0, 0))))
            .ok());
    const absl::StatusOr<MapIterationSummary> run = (*map)->RunPendingIterations(1);
    ASSERT_TRUE(run.ok()) << run.status();
  }
  EXPECT_EQ((*map)->stats().stack_allocations, 6);
}

TEST(NeuralMapTest, DepthFromInverseDepthPropagatesVariance) {
  const torch::Tensor inverse = torch::tensor({0.5f, 0.0f, 2.0f});
  const torch::Tensor variance = torch::tensor({0.01f, 0.01f, 0.04f});
  const DepthFromInverse d = DepthFromInverseDepth(inverse, variance, 3.0);
  EXPECT_FLOAT_EQ(d.depth[0].item<float>(), 6.0f);
  EXPECT_FLOAT_EQ(d.depth[1].item<float>(), 0.0f);  // invalid inverse depth
  EXPECT_FLOAT_EQ(d.depth[2].item<float>(), 1.5f);
  // var(1/x) ~ var(x) / x^4 (relative: the scale is not applied).
  EXPECT_NEAR(d.variance[0].item<float>(), 0.01f / 0.0625f, 1e-5);
  EXPECT_TRUE(std::isinf(d.variance[1].item<float>()));
  EXPECT_NEAR(d.variance[2].item<float>(), 0.04f / 16.0f, 1e-7);
}

TEST(NeuralMapTest, LearnsPlaneDepthFromOneKeyframe) {
  torch::manual_seed(3);
  const CameraCalibration c = SmallCamera();
  NeuralMapOptions options = SmallOptions();
  options.sampling.far_m = 3.0;
  auto map = NeuralMap::Create(options, c);
  ASSERT_TRUE(map.ok());
  ASSERT_TRUE((*map)->UpsertKeyframe(PlaneKeyframe(0, c, 1.5)).ok());
  auto summary = (*map)->Optimize(150);
  ASSERT_TRUE(summary.ok()) << summary.status();
  auto depth = (*map)->RenderDepth(Se3d(), /*stride=*/8);
  ASSERT_TRUE(depth.ok()) << depth.status();
  double error = 0.0;
  int count = 0;
  for (float d : depth->meters) {
    ASSERT_GT(d, 0.0f);
    error += std::abs(d - 1.5);
    ++count;
  }
  EXPECT_LT(error / count, 0.03);
}

TEST(NeuralMapTest, IsReproducibleForAGivenSeedOnTheCpu) {
  // Sampling, the jitter along rays and the initial weights all come from the map's seed, so the same
  // keyframes give the same field; another seed gives another one (the check can fail).
  torch::manual_seed(11);
  const CameraCalibration c = SmallCamera();
  const MapKeyframe first = PlaneKeyframe(0, c, 1.5);
  const MapKeyframe second = PlaneKeyframe(1, c, 1.6, Se3d(So3d(), Eigen::Vector3d(0.1, 0.0, 0.0)));
  auto train = [&](uint64_t seed) -> torch::Tensor {
    NeuralMapOptions options = SmallOptions();
    options.seed = seed;
    auto map = NeuralMap::Create(options, c);
    EXPECT_TRUE(map.ok()) << map.status();
    EXPECT_TRUE((*map)->UpsertKeyframe(first).ok());
    EXPECT_TRUE((*map)->UpsertKeyframe(second).ok());
    // torch's global generator is moved between the runs: the map must not depend on it.
    torch::rand({static_cast<int64_t>(seed) + 7});
    EXPECT_TRUE((*map)->Optimize(15).ok());
    auto sdf = (*map)->field()->QuerySdf(torch::linspace(-0.5, 1.8, 1500).view({500, 3}));
    EXPECT_TRUE(sdf.ok()) << sdf.status();
    return *sdf;
  };
  const torch::Tensor a = train(5), b = train(5), other = train(6);
  EXPECT_TRUE(torch::equal(a, b)) << "max difference " << (a - b).abs().max().item<float>();
  EXPECT_GT((a - other).abs().max().item<float>(), 1e-4);
}

TEST(NeuralMapTest, OneCallAndOneCallPerIterationGiveTheSameField) {
  // Optimize picks the rays of up to ten iterations in one batch; the batching must not change what an
  // iteration sees: 13 iterations in one call (batches of 10 and 3) and in 13 calls (batches of 1) give the
  // same field on the CPU, where the arithmetic is deterministic.
  torch::manual_seed(12);
  const CameraCalibration c = SmallCamera();
  const MapKeyframe first = PlaneKeyframe(0, c, 1.5);
  const MapKeyframe second = PlaneKeyframe(1, c, 1.7, Se3d(So3d(), Eigen::Vector3d(0.1, 0.05, 0.0)));
  auto train = [&](const std::vector<int>& calls) -> torch::Tensor {
    auto map = NeuralMap::Create(SmallOptions(), c);
    EXPECT_TRUE(map.ok()) << map.status();
    EXPECT_TRUE((*map)->UpsertKeyframe(first).ok());
    EXPECT_TRUE((*map)->UpsertKeyframe(second).ok());
    for (const int iterations : calls) EXPECT_TRUE((*map)->Optimize(iterations).ok());
    auto sdf = (*map)->field()->QuerySdf(torch::linspace(-0.5, 1.8, 1500).view({500, 3}));
    EXPECT_TRUE(sdf.ok()) << sdf.status();
    return *sdf;
  };
  const torch::Tensor one_call = train({13});
  const torch::Tensor per_iteration = train(std::vector<int>(13, 1));
  const torch::Tensor fewer = train({12});
  EXPECT_TRUE(torch::equal(one_call, per_iteration))
      << "max difference " << (one_call - per_iteration).abs().max().item<float>();
  EXPECT_GT((one_call - fewer).abs().max().item<float>(), 0.0f) << "the check can fail";
}

TEST(NeuralMapTest, KeyframeReFedWithoutItsImageKeepsItsImageAndNormals) {
  // The tracker re-feeds every keyframe's pose and depth after each new keyframe; without the image and
  // prior, a known keyframe keeps those it has. Trained after the same re-feed, with and without the image,
  // the two maps must be the same field (bit for bit on the CPU, same seed); a map whose keyframe had lost
  // its normals (a prior-less keyframe image) must not be.
  torch::manual_seed(17);
  const CameraCalibration c = SmallCamera();
  MapKeyframe first = PlaneKeyframe(0, c, 1.5);
  first.normal_prior = torch::zeros({c.height, c.width, 3});
  first.normal_prior.select(2, 2).fill_(-1.0f);
  const MapKeyframe second = PlaneKeyframe(1, c, 1.6, Se3d(So3d(), Eigen::Vector3d(0.1, 0.0, 0.0)));
  MapKeyframe refed = first;
  refed.depth = torch::full_like(first.depth, 1.45f);
  refed.world_from_camera = Se3d(So3d(), Eigen::Vector3d(0.0, 0.02, 0.0));
  auto train = [&](const MapKeyframe& update) -> torch::Tensor {
    auto map = NeuralMap::Create(SmallOptions(), c);
    EXPECT_TRUE(map.ok()) << map.status();
    EXPECT_TRUE((*map)->UpsertKeyframe(first).ok());
    EXPECT_TRUE((*map)->UpsertKeyframe(second).ok());
    const absl::Status status = (*map)->UpsertKeyframe(update);
    EXPECT_TRUE(status.ok()) << status;
    EXPECT_TRUE((*map)->Optimize(10).ok());
    auto sdf = (*map)->field()->QuerySdf(torch::linspace(-0.5, 1.8, 1500).view({500, 3}));
    EXPECT_TRUE(sdf.ok()) << sdf.status();
    return *sdf;
  };
  MapKeyframe without_image = refed;
  without_image.image = torch::Tensor();
  without_image.normal_prior = torch::Tensor();
  MapKeyframe without_normals = refed;
  without_normals.normal_prior = torch::Tensor();
  const torch::Tensor full = train(refed), kept = train(without_image), lost = train(without_normals);
  EXPECT_TRUE(torch::equal(full, kept)) << "max difference " << (full - kept).abs().max().item<float>();
  EXPECT_GT((full - lost).abs().max().item<float>(), 1e-5);

  // A keyframe the map does not hold needs its image.
  auto map = NeuralMap::Create(SmallOptions(), c);
  ASSERT_TRUE(map.ok());
  MapKeyframe new_without_image = second;
  new_without_image.image = torch::Tensor();
  EXPECT_EQ((*map)->UpsertKeyframe(new_without_image).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ((*map)->num_keyframes(), 0);
}

TEST(NeuralMapTest, SnapshotMeshesTheMapAsItWasWhenTaken) {
  torch::manual_seed(13);
  const CameraCalibration c = SmallCamera();
  NeuralMapOptions options = SmallOptions();
  options.sampling.far_m = 3.0;
  options.meshing.voxel_size = 0.05f;
  auto map = NeuralMap::Create(options, c);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ((*map)->SnapshotForMeshing().status().code(), absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE((*map)->UpsertKeyframe(PlaneKeyframe(0, c, 1.5)).ok());
  ASSERT_TRUE((*map)->Optimize(60).ok());
  auto now = (*map)->ExtractMesh();
  ASSERT_TRUE(now.ok()) << now.status();
  ASSERT_GT(now->faces.size(), 100u);
  auto snapshot = (*map)->SnapshotForMeshing();
  ASSERT_TRUE(snapshot.ok()) << snapshot.status();
  // The map trains on and gets a keyframe more; the snapshot still meshes the map of its time.
  ASSERT_TRUE(
      (*map)->UpsertKeyframe(PlaneKeyframe(1, c, 1.4, Se3d(So3d(), Eigen::Vector3d(0.2, 0.0, 0.0)))).ok());
  ASSERT_TRUE((*map)->Optimize(20).ok());
  auto from_snapshot = ExtractMesh(*snapshot);
  ASSERT_TRUE(from_snapshot.ok()) << from_snapshot.status();
  ASSERT_EQ(from_snapshot->vertices.size(), now->vertices.size());
  ASSERT_EQ(from_snapshot->faces.size(), now->faces.size());
  for (size_t v = 0; v < now->vertices.size(); ++v)
    ASSERT_EQ(from_snapshot->vertices[v], now->vertices[v]) << v;
  auto later = (*map)->ExtractMesh();
  ASSERT_TRUE(later.ok()) << later.status();
  EXPECT_FALSE(later->vertices == now->vertices);  // the check can fail: the map did change
}

// Ground-truth poses and depths of a generated room: the culled mesh lies on the true surfaces and covers
// most of what the keyframes saw. (Looser than the 2 cm: a small CPU-sized field, 96 x 72 images.)
TEST(NeuralMapTest, ReconstructsGeneratedRoomFromGroundTruth) {
  torch::manual_seed(5);
  SynthOptions synth;
  synth.seed = 3;
  synth.num_frames = 120;
  synth.camera.width = 96;
  synth.camera.height = 72;
  auto sequence = SyntheticSequence::Create(synth);
  ASSERT_TRUE(sequence.ok()) << sequence.status();
  NeuralMapOptions options = SmallOptions();
  options.meshing.voxel_size = 0.05f;
  auto map = NeuralMap::Create(options, (*sequence)->calibration());
  ASSERT_TRUE(map.ok());
  std::vector<SynthFrame> keyframes;
  for (int i = 0; i < synth.num_frames; i += 12) {
    auto frame = (*sequence)->RenderFrame(i);
    ASSERT_TRUE(frame.ok());
    MapKeyframe k;
    k.id = i;
    k.world_from_camera = frame->world_from_camera;
    k.image = RgbImageToTensor(frame->rgb);
    k.depth = DepthImageToTensor(frame->depth);
    ASSERT_TRUE((*map)->UpsertKeyframe(k).ok());
    const absl::StatusOr<MapIterationSummary> pending = (*map)->RunPendingIterations();
    ASSERT_TRUE(pending.ok()) << pending.status();
    keyframes.push_back(*std::move(frame));
  }
  ASSERT_TRUE((*map)->Optimize(100).ok());
  auto mesh = (*map)->ExtractMesh();
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_GT(mesh->faces.size(), 1000u);

  // The ground truth restricted to what the keyframes saw.
  std::vector<CullingKeyframe> seen;
  for (const SynthFrame& f : keyframes) seen.push_back({f.world_from_camera, &f.depth});
  auto truth = CullMesh((*sequence)->GroundTruthMesh(), seen, (*sequence)->calibration());
  ASSERT_TRUE(truth.ok()) << truth.status();
  MeshMetricsOptions metrics_options;
  metrics_options.num_samples = 20000;
  auto metrics = EvaluateMesh(*mesh, *truth, metrics_options);
  ASSERT_TRUE(metrics.ok()) << metrics.status();
  // Measured 3.82 / 3.84 cm / 75.5 % on two CPU cores (the map is deterministic there; 61 % before the
  // meshing grid reached past the observed bounds, where the floor and the walls lie).
  EXPECT_LT(metrics->accuracy_cm, 5.0);
  EXPECT_LT(metrics->completion_cm, 6.0);
  EXPECT_GT(metrics->completion_ratio_pct, 68.0);
  std::printf("room: accuracy %.2f cm completion %.2f cm ratio %.1f %%\n", metrics->accuracy_cm,
              metrics->completion_cm, metrics->completion_ratio_pct);
}

}  // namespace
}  // namespace hislam
