#include "common/priors/ground_truth_priors.h"

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

namespace hislam {

SmoothField SmoothField::Random(std::mt19937_64* rng, int width, int height) {
  std::uniform_real_distribution<double> periods(0.5, 3.0), angle(0.0, 2.0 * M_PI);
  SmoothField field;
  const double size = std::max(width, height);
  for (int k = 0; k < 4; ++k) {
    // Drawn in this order (direction, periods, phase) so that a seed keeps giving the same prior folders.
    const double direction = angle(*rng);
    const double cycles = periods(*rng);
    const double phase = angle(*rng);
    field.waves_.push_back({2.0 * M_PI * cycles * std::cos(direction) / size,
                            2.0 * M_PI * cycles * std::sin(direction) / size, phase, 0.25});
  }
  return field;
}

double SmoothField::At(int x, int y) const {
  double sum = 0.0;
  for (const Wave& w : waves_) sum += w.amplitude * std::cos(w.kx * x + w.ky * y + w.phase);
  return sum;
}

MonocularPriors DistortedDepthPrior(const DepthImage& depth, const PriorDistortion& distortion) {
  MonocularPriors priors;
  priors.width = depth.width;
  priors.height = depth.height;
  priors.inverse_depth.assign(priors.PixelCount(), 0.0f);
  for (int y = 0; y < depth.height; ++y) {
    for (int x = 0; x < depth.width; ++x) {
      const float z = depth.at(x, y);
      // (Infinite depths are skipped too: 1 / z = 0 would otherwise give a prior where there is no depth.)
      if (!(z > 0) || !std::isfinite(z)) continue;
      const double value = (1.0 / z - distortion.offset) / distortion.scale *
                           (1.0 + distortion.noise * distortion.field.At(x, y));
      if (value > 0)
        priors.inverse_depth[static_cast<size_t>(y) * depth.width + x] = static_cast<float>(value);
    }
  }
  return priors;
}

std::vector<float> NormalsFromDepth(const DepthImage& depth, const PinholeIntrinsics& intrinsics) {
  const int w = depth.width, h = depth.height;
  std::vector<float> normals(static_cast<size_t>(w) * h * 3, 0.0f);
  auto point = [&](int x, int y) {
    const double z = depth.at(x, y);
    return Eigen::Vector3d((x - intrinsics.cx) / intrinsics.fx * z, (y - intrinsics.cy) / intrinsics.fy * z,
                           z);
  };
  for (int y = 1; y + 1 < h; ++y) {
    for (int x = 1; x + 1 < w; ++x) {
      const double z = depth.at(x, y);
      const double neighbours[4] = {depth.at(x - 1, y), depth.at(x + 1, y), depth.at(x, y - 1),
                                    depth.at(x, y + 1)};
      bool smooth = z > 0;
      for (double n : neighbours) smooth = smooth && n > 0 && std::abs(n - z) < 0.05 * z;
      if (!smooth) continue;
      const Eigen::Vector3d dx = point(x + 1, y) - point(x - 1, y), dy = point(x, y + 1) - point(x, y - 1);
      Eigen::Vector3d n = dy.cross(dx);
      if (n.norm() < 1e-12) continue;
      n.normalize();
      if (n.dot(point(x, y)) > 0) n = -n;  // facing the camera
      for (int c = 0; c < 3; ++c)
        normals[(static_cast<size_t>(y) * w + x) * 3 + c] = static_cast<float>(n[c]);
    }
  }
  return normals;
}

void PerturbNormals(std::vector<float>* normals, int width, int height, double max_degrees,
                    const SmoothField& field_x, const SmoothField& field_y) {
  const double radians = max_degrees * M_PI / 180.0;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      float* n = &(*normals)[(static_cast<size_t>(y) * width + x) * 3];
      if (n[0] == 0 && n[1] == 0 && n[2] == 0) continue;
      const Eigen::Vector3d axis_angle(radians * field_x.At(x, y), radians * field_y.At(x, y), 0.0);
      const double angle = axis_angle.norm();
      const Eigen::AngleAxisd turn(
          angle, angle > 0 ? Eigen::Vector3d(axis_angle / angle) : Eigen::Vector3d::UnitZ());
      const Eigen::Vector3d turned = (turn * Eigen::Vector3d(n[0], n[1], n[2])).normalized();
      for (int c = 0; c < 3; ++c) n[c] = static_cast<float>(turned[c]);
    }
  }
}

}  // namespace hislam
