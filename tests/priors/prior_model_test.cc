#include "common/priors/prior_model.h"

#include <gtest/gtest.h>
#include <torch/script.h>

#include <cmath>
#include <fstream>
#include <string>

#include "tests/test_util/scratch_dir.h"
#include "tests/test_util/stub_prior_model.h"

namespace hislam {
namespace {

std::string SaveModule(const std::string& name, const std::string& source) {
  return testing::SaveTorchScriptModule("prior_model", name, source);
}

const char* kTupleModel = testing::kStubPriorModelSource;

RgbImage GreyImage(int width, int height, uint8_t value) {
  RgbImage image(width, height);
  for (uint8_t& v : image.pixels) v = value;
  return image;
}

TEST(PriorModelTest, PredictsDepthAndNormalsAtTheImageSize) {
  const std::string path = SaveModule("tuple.pt", kTupleModel);
  PriorModelOptions options;
  options.input_width = 32;
  options.input_height = 24;
  absl::StatusOr<std::unique_ptr<PriorModel>> model = PriorModel::Load(path, options);
  ASSERT_TRUE(model.ok()) << model.status();
  // Grey 255 -> 1.0 -> normalised (1 - 0.5) / 0.5 = 1 -> depth 3 -> inverse depth 1/3.
  absl::StatusOr<MonocularPriors> priors = (*model)->Predict(GreyImage(40, 30, 255));
  ASSERT_TRUE(priors.ok()) << priors.status();
  EXPECT_EQ(priors->width, 40);
  EXPECT_EQ(priors->height, 30);
  ASSERT_TRUE(priors->has_depth());
  ASSERT_TRUE(priors->has_normals());
  EXPECT_NEAR(priors->inverse_depth[17], 1.0 / 3.0, 1e-5);
  // (0.5, 0.5, 0) in [0, 1] -> (0, 0, -1).
  EXPECT_NEAR(priors->normals[3 * 17 + 2], -1.0, 1e-5);
  EXPECT_NEAR(priors->normals[3 * 17 + 0], 0.0, 1e-5);
}

TEST(PriorModelTest, AcceptsADictAndInverseDepthOutput) {
  const std::string path = SaveModule("dict.pt", R"JIT(
def forward(self, x):
    return {"depth": 0.25 + 0.0 * x[0, 0]}
)JIT");
  PriorModelOptions options;
  options.input_width = 0;
  options.input_height = 0;
  options.inverse_depth_output = true;
  absl::StatusOr<std::unique_ptr<PriorModel>> model = PriorModel::Load(path, options);
  ASSERT_TRUE(model.ok()) << model.status();
  absl::StatusOr<MonocularPriors> priors = (*model)->Predict(GreyImage(8, 6, 10));
  ASSERT_TRUE(priors.ok()) << priors.status();
  EXPECT_FLOAT_EQ(priors->inverse_depth[5], 0.25f);
  EXPECT_FALSE(priors->has_normals());
}

TEST(PriorModelTest, RejectsMissingFilesNonModulesAndBadOutputs) {
  EXPECT_EQ(PriorModel::Load("/nonexistent/model.pt", PriorModelOptions()).status().code(),
            absl::StatusCode::kNotFound);
  const std::string junk = (testing::ScratchDir("prior_model") / "junk.pt").string();
  { std::ofstream(junk) << "not a zip archive"; }
  EXPECT_EQ(PriorModel::Load(junk, PriorModelOptions()).status().code(), absl::StatusCode::kInvalidArgument);

  const std::string path = SaveModule("bad.pt", R"JIT(
def forward(self, x):
    return x
)JIT");
  PriorModelOptions options;
  options.input_width = 0;
  options.input_height = 0;
  absl::StatusOr<std::unique_ptr<PriorModel>> model = PriorModel::Load(path, options);
  ASSERT_TRUE(model.ok()) << model.status();
  // Three channels where depth needs one.
  EXPECT_EQ((*model)->Predict(GreyImage(8, 6, 10)).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ((*model)->Predict(RgbImage()).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace hislam
