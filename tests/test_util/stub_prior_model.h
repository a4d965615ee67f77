// TorchScript prior networks for tests, written with torch::jit in C++ (no Python).
#pragma once

#include <torch/script.h>

#include <string>

#include "tests/test_util/scratch_dir.h"

namespace hislam::testing {

// A module with the given TorchScript source, saved as ScratchDir(folder)/name; returns the file's path.
inline std::string SaveTorchScriptModule(const std::string& folder, const std::string& name,
                                         const std::string& source) {
  torch::jit::Module module("PriorStub");
  module.define(source);
  const std::string path = (ScratchDir(folder) / name).string();
  module.save(path);
  return path;
}

// Depth = 2 + the mean of the normalised input and normals facing the camera (Omnidata's [0, 1] encoding),
// both at half the input size, returned as the tuple (depth, normal).
inline constexpr char kStubPriorModelSource[] = R"JIT(
def forward(self, x):
    small = torch.avg_pool2d(x, [2, 2])
    depth = 2.0 + small.mean(1, keepdim=True)
    normal = torch.zeros_like(small)
    normal[:, 0] = 0.5
    normal[:, 1] = 0.5
    return (depth, normal)
)JIT";

}  // namespace hislam::testing
