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
// inverse depth, and n_f a smooth zero-mean field in [-1, 1] (common/priors/ground_truth_priors.h). Normals
// come from the ground-truth depth, optionally turned by a smooth random rotation of up to normal-noise-deg
// about each image axis.
// distortion.txt lists `stem s_f o_f` per frame so that an estimate can be checked.
#include <CLI/CLI.hpp>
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
#include "common/priors/ground_truth_priors.h"
#include "common/priors/monocular_priors.h"

namespace hislam {
namespace {

std::string Stem(const std::string& source, int64_t index) {
  const std::string stem = std::filesystem::path(source).stem().string();
  return stem.empty() ? absl::StrFormat("%06d", index) : stem;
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
  std::ofstream distortion_file(std::filesystem::path(out) / "distortion.txt");
  distortion_file << "# stem scale offset: prior = (1/depth - offset) / scale, times (1 + noise field)\n";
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
    PriorDistortion distortion;
    distortion.scale = scale;
    distortion.offset = shift;
    distortion.noise = noise;
    distortion.field = SmoothField::Random(&rng, depth.width, depth.height);
    MonocularPriors priors = DistortedDepthPrior(depth, distortion);
    if (normals) {
      priors.normals = NormalsFromDepth(depth, k);
      if (normal_noise_deg > 0) {
        const SmoothField turn_x = SmoothField::Random(&rng, depth.width, depth.height);
        const SmoothField turn_y = SmoothField::Random(&rng, depth.width, depth.height);
        PerturbNormals(&priors.normals, depth.width, depth.height, normal_noise_deg, turn_x, turn_y);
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
    distortion_file << absl::StrFormat("%s %.9g %.9g\n", stem, scale, shift);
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
  make->add_option("--normal-noise-deg", normal_noise_deg,
                   "largest smooth normal turn per image axis (degrees)")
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
