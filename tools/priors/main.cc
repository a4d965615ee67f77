// hislam_priors: prior folders (common/priors/monocular_priors.h) for testing the JDSA without a network.
//
//   hislam_priors make --dataset DIR [--format auto] --out PRIORS [--seed 1]
//                      [--scale-min 0.5] [--scale-max 2] [--offset 0.15] [--noise 0.03]
//                      [--normal-noise-deg 0] [--no-normals]
//
// From a dataset with ground-truth depth it writes what a monocular network's output looks like to the
// JDSA: per frame an unknown scale s_f and offset o_f in inverse depth and a smooth error,
//
//   prior_f(p) = (1 / depth_f(p) - o_f) / s_f * (1 + noise * n_f(p)),
//
// with log s_f uniform in [log scale_min, log scale_max], o_f uniform in +-offset x the frame's median
// inverse depth, and n_f a smooth zero-mean field in [-1, 1] (a sum of four random plane waves of 0.5-3
// periods across the image). Normals come from the ground-truth depth (cross product of the back-projected
// neighbours; zero across depth edges), optionally turned by a smooth random rotation of up to
// normal-noise-deg. distortion.txt lists `stem s_f o_f` per frame so that an estimate can be checked.
#include <CLI/CLI.hpp>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "common/datasets/dataset_factory.h"
#include "common/priors/monocular_priors.h"

namespace hislam {
namespace {

struct Wave {
  double kx, ky, phase, amplitude;
};

// Four plane waves whose sum lies in [-1, 1].
std::vector<Wave> RandomField(std::mt19937_64* rng, int width, int height) {
  std::uniform_real_distribution<double> periods(0.5, 3.0), angle(0.0, 2.0 * M_PI);
  std::vector<Wave> waves;
  for (int k = 0; k < 4; ++k) {
    const double direction = angle(*rng), cycles = periods(*rng);
    const double size = std::max(width, height);
    waves.push_back({2.0 * M_PI * cycles * std::cos(direction) / size,
                     2.0 * M_PI * cycles * std::sin(direction) / size, angle(*rng), 0.25});
  }
  return waves;
}

double FieldAt(const std::vector<Wave>& waves, int x, int y) {
  double sum = 0.0;
  for (const Wave& w : waves) sum += w.amplitude * std::cos(w.kx * x + w.ky * y + w.phase);
  return sum;
}

std::string Stem(const std::string& source, int64_t index) {
  const std::string stem = std::filesystem::path(source).stem().string();
  return stem.empty() ? absl::StrFormat("%06d", index) : stem;
}

// Camera-frame unit normals from depth (zero where a neighbour is missing or across a depth edge of > 5 %).
std::vector<float> NormalsFromDepth(const DepthImage& depth, const PinholeIntrinsics& k) {
  const int w = depth.width, h = depth.height;
  std::vector<float> normals(static_cast<size_t>(w) * h * 3, 0.0f);
  auto point = [&](int x, int y) {
    const double z = depth.at(x, y);
    return Eigen::Vector3d((x - k.cx) / k.fx * z, (y - k.cy) / k.fy * z, z);
  };
  for (int y = 1; y + 1 < h; ++y) {
    for (int x = 1; x + 1 < w; ++x) {
      const double z = depth.at(x, y);
      const double zs[4] = {depth.at(x - 1, y), depth.at(x + 1, y), depth.at(x, y - 1), depth.at(x, y + 1)};
      bool ok = z > 0;
      for (double n : zs) ok = ok && n > 0 && std::abs(n - z) < 0.05 * z;
      if (!ok) continue;
      const Eigen::Vector3d dx = point(x + 1, y) - point(x - 1, y), dy = point(x, y + 1) - point(x, y - 1);
      Eigen::Vector3d n = dy.cross(dx);  // towards the camera for x right, y down, z forward
      if (n.norm() < 1e-12) continue;
      n.normalize();
      if (n.dot(point(x, y)) > 0) n = -n;
      for (int c = 0; c < 3; ++c)
        normals[(static_cast<size_t>(y) * w + x) * 3 + c] = static_cast<float>(n[c]);
    }
  }
  return normals;
}

int Make(const std::string& dataset, const std::string& format, const std::string& out, uint64_t seed,
         double scale_min, double scale_max, double offset, double noise, double normal_noise_deg,
         bool normals) {
  DatasetOptions options;
  auto reader = CreateDatasetReader(format, dataset, options);
  if (!reader.ok()) {
    std::fprintf(stderr, "hislam_priors: %s\n", reader.status().ToString().c_str());
    return 1;
  }
  std::error_code ec;
  std::filesystem::create_directories(out, ec);
  std::ofstream distortion(std::filesystem::path(out) / "distortion.txt");
  distortion << "# stem scale offset: prior = (1/depth - offset) / scale, times (1 + noise field)\n";
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const PinholeIntrinsics k = (*reader)->calibration().intrinsics;
  int64_t frames = 0;
  while (true) {
    auto next = (*reader)->Next();
    if (!next.ok()) {
      std::fprintf(stderr, "hislam_priors: %s\n", next.status().ToString().c_str());
      return 1;
    }
    if (!next->has_value()) break;
    const Frame& frame = **next;
    if (!frame.depth.has_value()) {
      std::fprintf(stderr, "hislam_priors: %s has no ground-truth depth\n", frame.source.c_str());
      return 1;
    }
    const DepthImage& depth = *frame.depth;
    const double scale =
        std::exp(std::log(scale_min) + unit(rng) * (std::log(scale_max) - std::log(scale_min)));
    std::vector<float> valid;
    for (float z : depth.meters) {
      if (z > 0) valid.push_back(1.0f / z);
    }
    if (valid.empty()) continue;
    std::nth_element(valid.begin(), valid.begin() + valid.size() / 2, valid.end());
    const double shift = (2.0 * unit(rng) - 1.0) * offset * valid[valid.size() / 2];
    const std::vector<Wave> field = RandomField(&rng, depth.width, depth.height);
    MonocularPriors priors;
    priors.width = depth.width;
    priors.height = depth.height;
    priors.inverse_depth.assign(priors.PixelCount(), 0.0f);
    for (int y = 0; y < depth.height; ++y) {
      for (int x = 0; x < depth.width; ++x) {
        const float z = depth.at(x, y);
        if (!(z > 0)) continue;
        const double value = (1.0 / z - shift) / scale * (1.0 + noise * FieldAt(field, x, y));
        if (value > 0)
          priors.inverse_depth[static_cast<size_t>(y) * depth.width + x] = static_cast<float>(value);
      }
    }
    if (normals) {
      priors.normals = NormalsFromDepth(depth, k);
      if (normal_noise_deg > 0) {
        const std::vector<Wave> ax = RandomField(&rng, depth.width, depth.height);
        const std::vector<Wave> ay = RandomField(&rng, depth.width, depth.height);
        for (int y = 0; y < depth.height; ++y) {
          for (int x = 0; x < depth.width; ++x) {
            float* n = &priors.normals[(static_cast<size_t>(y) * depth.width + x) * 3];
            if (n[0] == 0 && n[1] == 0 && n[2] == 0) continue;
            const double rad = normal_noise_deg * M_PI / 180.0;
            const Eigen::Vector3d axis_angle(rad * FieldAt(ax, x, y), rad * FieldAt(ay, x, y), 0.0);
            const Eigen::AngleAxisd turn(axis_angle.norm(), axis_angle.norm() > 0 ? axis_angle.normalized()
                                                                                  : Eigen::Vector3d::UnitZ());
            const Eigen::Vector3d turned = (turn * Eigen::Vector3d(n[0], n[1], n[2])).normalized();
            for (int c = 0; c < 3; ++c) n[c] = static_cast<float>(turned[c]);
          }
        }
      }
    }
    const std::string stem = Stem(frame.source, frame.index);
    PriorFolderOptions folder;
    folder.depth_units = 1000.0;
    // Depth files hold 1 / prior; keep them inside the 16-bit range by the unit.
    double max_depth = 0.0;
    for (float v : priors.inverse_depth) {
      if (v > 0) max_depth = std::max(max_depth, 1.0 / v);
    }
    if (max_depth * folder.depth_units > 65000.0) folder.depth_units = 65000.0 / max_depth;
    if (folder.depth_units != 1000.0) {
      std::fprintf(stderr, "hislam_priors: %s: prior depths up to %.1f; pass --depth-units %.3f to read\n",
                   stem.c_str(), max_depth, folder.depth_units);
    }
    if (const absl::Status written = WritePriorFolderFrame(out, stem, priors, folder); !written.ok()) {
      std::fprintf(stderr, "hislam_priors: %s\n", written.ToString().c_str());
      return 1;
    }
    distortion << absl::StrFormat("%s %.9g %.9g\n", stem, scale, shift);
    ++frames;
  }
  std::printf("frames %lld\nout %s\n", static_cast<long long>(frames), out.c_str());
  return 0;
}

}  // namespace
}  // namespace hislam

int main(int argc, char** argv) {
  CLI::App app("Prior folders for the JDSA (HI-SLAM Eq. 2-3) from ground-truth depth");
  app.require_subcommand(1);
  CLI::App* make = app.add_subcommand("make", "distorted depth priors and normals from a dataset's depth");
  std::string dataset, format = "auto", out;
  uint64_t seed = 1;
  double scale_min = 0.5, scale_max = 2.0, offset = 0.15, noise = 0.03, normal_noise_deg = 0.0;
  bool no_normals = false;
  make->add_option("--dataset", dataset, "dataset folder with ground-truth depth")->required();
  make->add_option("--format", format, "auto|replica|tum|scannet|folder");
  make->add_option("--out", out, "prior folder to write")->required();
  make->add_option("--seed", seed, "random seed of the distortions");
  make->add_option("--scale-min", scale_min, "smallest per-frame scale s_f")->check(CLI::PositiveNumber);
  make->add_option("--scale-max", scale_max, "largest per-frame scale s_f")->check(CLI::PositiveNumber);
  make->add_option("--offset", offset, "largest |o_f| relative to the median inverse depth")
      ->check(CLI::Range(0.0, 0.9));
  make->add_option("--noise", noise, "amplitude of the smooth relative error")->check(CLI::Range(0.0, 0.5));
  make->add_option("--normal-noise-deg", normal_noise_deg, "largest smooth normal error (degrees)")
      ->check(CLI::Range(0.0, 45.0));
  make->add_flag("--no-normals", no_normals, "write depth priors only");
  CLI11_PARSE(app, argc, argv);
  if (scale_min > scale_max) {
    std::fprintf(stderr, "hislam_priors: --scale-min exceeds --scale-max\n");
    return 2;
  }
  return hislam::Make(dataset, format, out, seed, scale_min, scale_max, offset, noise, normal_noise_deg,
                      !no_normals);
}
