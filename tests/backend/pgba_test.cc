#include "common/backend/pgba.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <cmath>
#include <vector>

#include "absl/strings/str_format.h"
#include "common/geometry/lie_tensor.h"

namespace hislam {
namespace {

constexpr int kHeight = 30, kWidth = 40;
constexpr double kFx = 24.0, kFy = 24.0, kCx = 19.5, kCy = 14.5;

// Distance along a unit-z ray (camera frame) to the walls of the box [-3, 3] x [-3, 3] x [-1.5, 1.5] from a
// camera inside it: the depth of the pixel.
double BoxDepth(const Se3d& world_from_camera, const Eigen::Vector3d& ray) {
  const Eigen::Vector3d origin = world_from_camera.translation();
  const Eigen::Vector3d direction = world_from_camera.rotation() * ray;
  const Eigen::Vector3d half(3.0, 3.0, 1.5);
  double t = 1e9;
  for (int axis = 0; axis < 3; ++axis) {
    if (std::abs(direction[axis]) < 1e-12) continue;
    const double wall = direction[axis] > 0 ? half[axis] : -half[axis];
    t = std::min(t, (wall - origin[axis]) / direction[axis]);
  }
  return t;
}

Eigen::Vector3d Ray(int u, int v) { return Eigen::Vector3d((u - kCx) / kFx, (v - kCy) / kFy, 1.0); }

torch::Tensor InverseDepth(const Se3d& world_from_camera) {
  torch::Tensor disps = torch::empty({kHeight, kWidth}, torch::kFloat64);
  auto a = disps.accessor<double, 2>();
  for (int v = 0; v < kHeight; ++v)
    for (int u = 0; u < kWidth; ++u) a[v][u] = 1.0 / BoxDepth(world_from_camera, Ray(u, v));
  return disps;
}

// Exact reprojections of keyframe i's pixels into keyframe j (true poses and depths), weight 1 where the
// point lies in front of j and inside its image.
void Targets(const Se3d& world_from_i, const Se3d& world_from_j, torch::Tensor* targets,
             torch::Tensor* weights) {
  *targets = torch::zeros({kHeight, kWidth, 2}, torch::kFloat64);
  *weights = torch::zeros({kHeight, kWidth, 2}, torch::kFloat64);
  auto t = targets->accessor<double, 3>();
  auto w = weights->accessor<double, 3>();
  const Se3d j_from_i = world_from_j.Inverse() * world_from_i;
  for (int v = 0; v < kHeight; ++v) {
    for (int u = 0; u < kWidth; ++u) {
      const Eigen::Vector3d x = j_from_i * (Ray(u, v) * BoxDepth(world_from_i, Ray(u, v)));
      if (x.z() < 0.1) continue;
      const double pu = kFx * x.x() / x.z() + kCx, pv = kFy * x.y() / x.z() + kCy;
      t[v][u][0] = pu;
      t[v][u][1] = pv;
      if (pu > -0.5 && pu < kWidth - 0.5 && pv > -0.5 && pv < kHeight - 0.5) w[v][u][0] = w[v][u][1] = 1.0;
    }
  }
}

// N keyframes on a circle of radius 0.6 m around the room's centre, each turned 360/N degrees further
// (looking outward-sideways), so that the last one sees what the first sees.
std::vector<Se3d> CirclePath(int n) {
  std::vector<Se3d> poses;
  for (int k = 0; k < n; ++k) {
    const double angle = 2.0 * M_PI * k / n;
    // Camera z (view direction) horizontal at `angle`, camera y down (world -z).
    Eigen::Matrix3d r;
    const Eigen::Vector3d z(std::cos(angle), std::sin(angle), 0.0), y(0.0, 0.0, -1.0);
    r.col(0) = y.cross(z);
    r.col(1) = y;
    r.col(2) = z;
    const Eigen::Vector3d centre(0.6 * std::cos(angle + 0.5), 0.6 * std::sin(angle + 0.5), 0.1);
    poses.push_back(Se3d(So3d::FromMatrix(r), centre));
  }
  return poses;
}

struct LoopScene {
  std::vector<Se3d> truth;          // world_from_camera
  std::vector<double> drift_scale;  // s_k of the drifted estimate
  PgbaProblem problem;
};

// The estimate drifts along the chain by D_k = Exp(k / (n - 1) * drift) (a Sim(3) drift: the estimate of
// keyframe k is D_k T_k, i.e. the rigid part of that with the depths times its scale), as a monocular
// tracker's does; the chain edges (k, k +- 1) and the loop edges (n - 1, 0), (0, n - 1) carry the exact
// correspondences.
LoopScene MakeLoopScene(int n, const Eigen::Matrix<double, 7, 1>& drift) {
  LoopScene scene;
  scene.truth = CirclePath(n);
  std::vector<Se3d> camera_from_world;
  std::vector<torch::Tensor> disps;
  for (int k = 0; k < n; ++k) {
    const Sim3d d = Sim3d::Exp(drift * (static_cast<double>(k) / (n - 1)));
    const Sim3d estimate = d * Sim3d(scene.truth[k]);
    scene.drift_scale.push_back(estimate.scale());
    camera_from_world.push_back(estimate.ToSe3().Inverse());
    disps.push_back(InverseDepth(scene.truth[k]) / estimate.scale());
  }
  scene.problem.camera_from_world = lie::Se3ToTensor(camera_from_world);
  scene.problem.inverse_depths = torch::stack(disps);
  scene.problem.intrinsics = torch::tensor({kFx, kFy, kCx, kCy}, torch::kFloat64);
  auto add = [&](PgbaEdges* edges, int i, int j, std::vector<torch::Tensor>* t,
                 std::vector<torch::Tensor>* w) {
    torch::Tensor targets, weights;
    Targets(scene.truth[i], scene.truth[j], &targets, &weights);
    edges->ii.push_back(i);
    edges->jj.push_back(j);
    t->push_back(targets);
    w->push_back(weights);
  };
  std::vector<torch::Tensor> ft, fw, lt, lw;
  for (int k = 0; k + 1 < n; ++k) {
    add(&scene.problem.factor_edges, k, k + 1, &ft, &fw);
    add(&scene.problem.factor_edges, k + 1, k, &ft, &fw);
  }
  add(&scene.problem.loop_edges, n - 1, 0, &lt, &lw);
  add(&scene.problem.loop_edges, 0, n - 1, &lt, &lw);
  scene.problem.factor_edges.targets = torch::stack(ft);
  scene.problem.factor_edges.weights = torch::stack(fw);
  scene.problem.loop_edges.targets = torch::stack(lt);
  scene.problem.loop_edges.weights = torch::stack(lw);
  return scene;
}

TEST(PgbaTest, RemovesASim3DriftAroundALoop) {
  const int n = 24;
  Eigen::Matrix<double, 7, 1> drift;
  drift << 0.15, -0.1, 0.05, 0.0, 0.0, 0.06, std::log(1.25);  // 15-18 cm, 3.4 degrees, 25 % scale
  const LoopScene scene = MakeLoopScene(n, drift);
  auto result = RunPgba(scene.problem);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->num_factors, 2 * (n - 1));
  EXPECT_EQ(result->num_loop_edges, 2);
  EXPECT_LT(result->reprojection_cost_after, 0.01 * result->reprojection_cost_before);
  double worst_translation = 0.0, worst_rotation_deg = 0.0, worst_scale = 0.0, drifted_translation = 0.0;
  for (int k = 0; k < n; ++k) {
    const Sim3d& estimate = result->world_from_camera[k];
    worst_translation =
        std::max(worst_translation, (estimate.translation() - scene.truth[k].translation()).norm());
    worst_rotation_deg =
        std::max(worst_rotation_deg,
                 (estimate.rotation().Inverse() * scene.truth[k].rotation()).Log().norm() * 180.0 / M_PI);
    // The corrected depths are the drifted ones times the estimate's scale: the truth needs 1 / s_k.
    worst_scale = std::max(worst_scale, std::abs(estimate.scale() * scene.drift_scale[k] - 1.0));
    const Sim3d drifted = Sim3d::Exp(drift * (static_cast<double>(k) / (n - 1))) * Sim3d(scene.truth[k]);
    drifted_translation =
        std::max(drifted_translation, (drifted.translation() - scene.truth[k].translation()).norm());
  }
  RecordProperty("worst_translation_m", absl::StrFormat("%.3g", worst_translation));
  RecordProperty("worst_rotation_deg", absl::StrFormat("%.3g", worst_rotation_deg));
  RecordProperty("worst_scale_error", absl::StrFormat("%.3g", worst_scale));
  RecordProperty("iterations", result->solver.iterations);
  EXPECT_GT(drifted_translation, 0.15);
  EXPECT_LT(worst_translation, 0.01) << "drifted by up to " << drifted_translation;
  EXPECT_LT(worst_rotation_deg, 0.2);
  EXPECT_LT(worst_scale, 0.01);
}

TEST(PgbaTest, LeavesAConsistentEstimateWhereItIs) {
  const LoopScene scene = MakeLoopScene(12, Eigen::Matrix<double, 7, 1>::Zero());
  auto result = RunPgba(scene.problem);
  ASSERT_TRUE(result.ok()) << result.status();
  for (int k = 0; k < 12; ++k) {
    EXPECT_LT((result->world_from_camera[k].translation() - scene.truth[k].translation()).norm(), 1e-4);
    EXPECT_NEAR(result->world_from_camera[k].scale(), 1.0, 1e-4);
  }
}

TEST(PgbaTest, RefusesProblemsWithoutUsableLoopEdges) {
  LoopScene scene = MakeLoopScene(6, Eigen::Matrix<double, 7, 1>::Zero());
  PgbaProblem no_loops = scene.problem;
  no_loops.loop_edges = PgbaEdges();
  EXPECT_EQ(RunPgba(no_loops).status().code(), absl::StatusCode::kInvalidArgument);
  PgbaProblem unweighted = scene.problem;
  unweighted.loop_edges.weights = torch::zeros_like(unweighted.loop_edges.weights);
  EXPECT_EQ(RunPgba(unweighted).status().code(), absl::StatusCode::kFailedPrecondition);
  PgbaProblem bad_index = scene.problem;
  bad_index.loop_edges.jj[0] = 6;
  EXPECT_EQ(RunPgba(bad_index).status().code(), absl::StatusCode::kInvalidArgument);
  PgbaProblem bad_shape = scene.problem;
  bad_shape.factor_edges.targets = bad_shape.factor_edges.targets.narrow(1, 0, 5);
  EXPECT_EQ(RunPgba(bad_shape).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace hislam
