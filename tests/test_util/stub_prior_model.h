// A TorchScript prior network for tests, written with torch::jit in C++ (no Python): depth = 2 + the mean of
// the normalised input and normals facing the camera (Omnidata's [0, 1] encoding), both at half the input
// size, returned as the tuple (depth, normal).
#pragma once

namespace hislam::testing {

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
