// Positional encoding: layout, values, options.
#include "common/mapping/positional_encoding.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <cmath>

#include "tests/mapping/mapping_test_util.h"

namespace hislam {
namespace {

using testing_util::MappingDeviceTest;

class PositionalEncodingTest : public MappingDeviceTest {};

TEST_P(PositionalEncodingTest, InterleavesSinCosPerFrequencyAfterTheRawInput) {
  PositionalEncodingOptions options;  // 6 frequencies + input
  ASSERT_EQ(options.OutputDim(), 39);
  const torch::Tensor u = torch::tensor({{0.5f, 0.75f, 0.1f}, {0.0f, 1.0f, 0.3f}}, Floats());
  const torch::Tensor e = PositionalEncode(options, u);
  ASSERT_EQ(e.sizes(), (std::vector<int64_t>{2, 39}));
  EXPECT_EQ(e.device().type(), device().type());
  const torch::Tensor cpu = e.cpu();
  const float v[2][3] = {{0.0f, 0.5f, -0.8f}, {-1.0f, 1.0f, -0.4f}};  // 2u - 1
  for (int n = 0; n < 2; ++n) {
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(cpu[n][a].item<float>(), v[n][a], 1e-6f);
      for (int k = 0; k < 6; ++k) {
        const double arg = std::ldexp(M_PI, k) * v[n][a];
        EXPECT_NEAR(cpu[n][3 + 6 * k + a].item<float>(), std::sin(arg), 1e-4) << n << " " << a << " " << k;
        EXPECT_NEAR(cpu[n][3 + 6 * k + 3 + a].item<float>(), std::cos(arg), 1e-4)
            << n << " " << a << " " << k;
      }
    }
  }
}

TEST_P(PositionalEncodingTest, OptionsChangeTheWidth) {
  PositionalEncodingOptions options;
  options.num_frequencies = 0;
  EXPECT_EQ(PositionalEncode(options, torch::rand({4, 3}, Floats())).size(1), 3);
  options.include_input = false;
  EXPECT_EQ(PositionalEncode(options, torch::rand({4, 3}, Floats())).size(1), 0);
  options.num_frequencies = 2;
  EXPECT_EQ(PositionalEncode(options, torch::rand({4, 3}, Floats())).size(1), 12);
  options.num_frequencies = -1;
  EXPECT_NE(options.Validate().message().find("num_frequencies"), std::string::npos);
}

HISLAM_INSTANTIATE_DEVICE_TESTS(PositionalEncodingTest);

}  // namespace
}  // namespace hislam
