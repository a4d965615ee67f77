// A PGBA problem with exact measurements (tests and hislam_bench_pgba): keyframes on a circle inside a box
// room, each turned 360/N degrees further, so that the last ones see what the first ones see. The estimate
// drifts along the chain by D_k = Exp(k / (N - 1) * drift) (a Sim(3) drift: keyframe k's estimate is the
// rigid part of D_k T_k, its depths times the scale of that), as a monocular tracker's does; chain edges (k,
// k +- m) for m <= chain_neighbours and loop edges (N - 1 - a, a), (a, N - 1 - a) for a < loop_pairs carry
// the exact correspondences (weight 1 inside the target image).
#pragma once

#include <torch/types.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "common/backend/pgba.h"
#include "common/geometry/lie_tensor.h"

namespace hislam::testing {

struct BoxLoopSceneOptions {
  int keyframes = 24;
  int height = 30, width = 40;  // the 1/8 grid
  double focal = 24.0;          // pixels of that grid (cx, cy at the centre)
  int chain_neighbours = 1;
  int loop_pairs = 1;
  Eigen::Matrix<double, 7, 1> drift = Eigen::Matrix<double, 7, 1>::Zero();
  torch::Device device = torch::kCPU;
  torch::ScalarType dtype = torch::kFloat64;
};

struct BoxLoopScene {
  std::vector<Se3d> truth;          // world_from_camera
  std::vector<double> drift_scale;  // scale of D_k T_k: the truth needs the estimate's depths / it
  PgbaProblem problem;
};

namespace internal {

// Distance along the camera ray to the walls of the box [-3, 3] x [-3, 3] x [-1.5, 1.5].
inline double BoxDepth(const Se3d& world_from_camera, const Eigen::Vector3d& ray) {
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

}  // namespace internal

inline BoxLoopScene MakeBoxLoopScene(const BoxLoopSceneOptions& o) {
  const int n = o.keyframes, h = o.height, w = o.width;
  const double cx = (w - 1) / 2.0, cy = (h - 1) / 2.0;
  auto ray = [&](int u, int v) { return Eigen::Vector3d((u - cx) / o.focal, (v - cy) / o.focal, 1.0); };
  BoxLoopScene scene;
  for (int k = 0; k < n; ++k) {
    const double angle = 2.0 * M_PI * k / n;
    const Eigen::Vector3d z(std::cos(angle), std::sin(angle), 0.0), y(0.0, 0.0, -1.0);
    Eigen::Matrix3d r;
    r.col(0) = y.cross(z);
    r.col(1) = y;
    r.col(2) = z;
    const Eigen::Vector3d centre(0.6 * std::cos(angle + 0.5), 0.6 * std::sin(angle + 0.5), 0.1);
    scene.truth.push_back(Se3d(So3d::FromMatrix(r), centre));
  }
  std::vector<Se3d> camera_from_world;
  torch::Tensor disps = torch::empty({n, h, w}, torch::kFloat64);
  auto disp = disps.accessor<double, 3>();
  for (int k = 0; k < n; ++k) {
    const Sim3d estimate =
        Sim3d::Exp(o.drift * (static_cast<double>(k) / std::max(1, n - 1))) * Sim3d(scene.truth[k]);
    scene.drift_scale.push_back(estimate.scale());
    camera_from_world.push_back(estimate.ToSe3().Inverse());
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u)
        disp[k][v][u] = 1.0 / internal::BoxDepth(scene.truth[k], ray(u, v)) / estimate.scale();
  }
  const auto options = torch::TensorOptions().dtype(o.dtype).device(o.device);
  scene.problem.camera_from_world = lie::Se3ToTensor(camera_from_world, options);
  scene.problem.inverse_depths = disps.to(options);
  scene.problem.intrinsics = torch::tensor({o.focal, o.focal, cx, cy}, torch::kFloat64).to(options);
  auto measure = [&](int i, int j, PgbaEdges* edges, std::vector<torch::Tensor>* targets,
                     std::vector<torch::Tensor>* weights) {
    torch::Tensor t = torch::zeros({h, w, 2}, torch::kFloat64), wt = torch::zeros({h, w, 2}, torch::kFloat64);
    auto ta = t.accessor<double, 3>();
    auto wa = wt.accessor<double, 3>();
    const Se3d j_from_i = scene.truth[j].Inverse() * scene.truth[i];
    for (int v = 0; v < h; ++v) {
      for (int u = 0; u < w; ++u) {
        const Eigen::Vector3d x = j_from_i * (ray(u, v) * internal::BoxDepth(scene.truth[i], ray(u, v)));
        if (x.z() < 0.1) continue;
        const double pu = o.focal * x.x() / x.z() + cx, pv = o.focal * x.y() / x.z() + cy;
        ta[v][u][0] = pu;
        ta[v][u][1] = pv;
        if (pu > -0.5 && pu < w - 0.5 && pv > -0.5 && pv < h - 0.5) wa[v][u][0] = wa[v][u][1] = 1.0;
      }
    }
    edges->ii.push_back(i);
    edges->jj.push_back(j);
    targets->push_back(t);
    weights->push_back(wt);
  };
  std::vector<torch::Tensor> ft, fw, lt, lw;
  for (int k = 0; k < n; ++k) {
    for (int m = 1; m <= o.chain_neighbours && k + m < n; ++m) {
      measure(k, k + m, &scene.problem.factor_edges, &ft, &fw);
      measure(k + m, k, &scene.problem.factor_edges, &ft, &fw);
    }
  }
  for (int a = 0; a < o.loop_pairs; ++a) {
    measure(n - 1 - a, a, &scene.problem.loop_edges, &lt, &lw);
    measure(a, n - 1 - a, &scene.problem.loop_edges, &lt, &lw);
  }
  scene.problem.factor_edges.targets = torch::stack(ft).to(options);
  scene.problem.factor_edges.weights = torch::stack(fw).to(options);
  scene.problem.loop_edges.targets = torch::stack(lt).to(options);
  scene.problem.loop_edges.weights = torch::stack(lw).to(options);
  return scene;
}

}  // namespace hislam::testing
