// Device-parameterised fixtures for the mapping tests: every test runs on the CPU and, when available, CUDA.
#pragma once

#include <gtest/gtest.h>
#include <torch/cuda.h>
#include <torch/types.h>
#include <torch/utils.h>

#include <string>

#include "common/mapping/hash_grid.h"

namespace hislam {
namespace testing_util {

class MappingDeviceTest : public ::testing::TestWithParam<torch::DeviceType> {
 protected:
  void SetUp() override {
    if (GetParam() == torch::kCUDA && !torch::cuda::is_available()) GTEST_SKIP() << "CUDA is not available";
    torch::manual_seed(7);
  }
  torch::Device device() const { return torch::Device(GetParam()); }
  torch::TensorOptions Floats() const {
    return torch::TensorOptions().dtype(torch::kFloat32).device(device());
  }
  torch::TensorOptions Doubles() const {
    return torch::TensorOptions().dtype(torch::kFloat64).device(device());
  }
};

// The box [-0.5, 0.5]^3 of the field tests.
inline AxisAlignedBox UnitBox() {
  AxisAlignedBox box;
  box.min = Eigen::Vector3d(-0.5, -0.5, -0.5);
  box.max = Eigen::Vector3d(0.5, 0.5, 0.5);
  return box;
}

inline std::string DeviceName(const ::testing::TestParamInfo<torch::DeviceType>& info) {
  return info.param == torch::kCUDA ? "Cuda" : "Cpu";
}

}  // namespace testing_util
}  // namespace hislam

#define HISLAM_INSTANTIATE_DEVICE_TESTS(Suite)                                           \
  INSTANTIATE_TEST_SUITE_P(Devices, Suite, ::testing::Values(torch::kCPU, torch::kCUDA), \
                           ::hislam::testing_util::DeviceName)
