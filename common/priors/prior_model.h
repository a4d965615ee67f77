// Monocular priors from a TorchScript model file that the user supplies (HI-SLAM uses Omnidata's depth and
// normal networks). Nothing is downloaded: the file is exported once from Python (README, "Monocular
// priors") and loaded here with torch::jit::load.
//
// The module's forward takes one float tensor [1, 3, H, W] (RGB in [0, 1], then (x - mean) / std per
// channel) and returns one of
//   - a depth tensor ([1, 1, h, w], [1, h, w] or [h, w]);
//   - a tuple (depth, normals) with normals [1, 3, h, w] (or [3, h, w]);
//   - a dict with the keys "depth" and/or "normal".
// The outputs may have any size; they are resized bilinearly to the image's size. Depth may be depth or
// inverse depth (PriorModelOptions::inverse_depth_output), with any scale (the JDSA estimates it); values
// <= 0 or non-finite mark pixels without a prior. Normals are camera-frame (x right, y down, z forward) and
// either in [-1, 1] or, like Omnidata's output, in [0, 1] (normals_in_unit_interval).
#pragma once

#include <torch/types.h>

#include <array>
#include <memory>
#include <mutex>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/core/image.h"
#include "common/priors/monocular_priors.h"

namespace torch::jit {
struct Module;
}  // namespace torch::jit

namespace hislam {

struct PriorModelOptions {
  // Network input size (pixels; both multiples of the model's stride); 0 = the image's own size. Default
  // 384 x 384, Omnidata's training resolution.
  int input_width = 384;
  int input_height = 384;
  // Per-channel normalisation of the [0, 1] RGB input. Default (0.5, 0.5): Omnidata's [-1, 1] input.
  std::array<double, 3> mean = {0.5, 0.5, 0.5};
  std::array<double, 3> stddev = {0.5, 0.5, 0.5};
  bool inverse_depth_output = false;     // the depth output is inverse depth (MiDaS-style disparity)
  bool normals_in_unit_interval = true;  // normals come as (n + 1) / 2 (Omnidata)
  torch::Device device = torch::kCPU;

  absl::Status Validate() const;
};

class PriorModel {
 public:
  // NotFound for a missing file, InvalidArgument when it is not a TorchScript module.
  static absl::StatusOr<std::unique_ptr<PriorModel>> Load(const std::string& path,
                                                          const PriorModelOptions& options);
  ~PriorModel();

  // Priors of one image at its own size. InvalidArgument for an empty image or an output the model should
  // not give (wrong rank, channel count, non-tensor); Internal for errors inside the model. Thread-safe:
  // one model serves all of a tracker service's sessions, and their forward passes take turns.
  absl::StatusOr<MonocularPriors> Predict(const RgbImage& image);

 private:
  PriorModel(std::unique_ptr<torch::jit::Module> module, const PriorModelOptions& options);

  std::unique_ptr<torch::jit::Module> module_;
  std::mutex forward_mutex_;
  PriorModelOptions options_;
};

}  // namespace hislam
