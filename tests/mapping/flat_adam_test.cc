#include "common/mapping/flat_adam.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <vector>

namespace hislam {
namespace {

// A table (as the hash grid's) and a two-layer MLP, like the mapper's parameters.
struct Model {
  torch::Tensor table;
  torch::nn::Linear hidden{nullptr}, output{nullptr};

  explicit Model(uint64_t seed, torch::Device device = torch::kCPU) {
    torch::manual_seed(seed);
    table = torch::randn({3, 16, 2}).to(device).requires_grad_(true);
    hidden = torch::nn::Linear(6, 8);
    output = torch::nn::Linear(8, 1);
    hidden->to(device);
    output->to(device);
  }
  std::vector<torch::Tensor> networks() const {
    std::vector<torch::Tensor> p = hidden->parameters();
    for (const torch::Tensor& q : output->parameters()) p.push_back(q);
    return p;
  }
  torch::Tensor Loss(const torch::Tensor& index, const torch::Tensor& target) {
    const torch::Tensor features = table.reshape({-1, 2}).index_select(0, index).reshape({-1, 6});
    return (output->forward(torch::relu(hidden->forward(features))).squeeze(-1) - target).pow(2).mean();
  }
};

void CopyInto(const Model& from, Model* to) {
  const torch::NoGradGuard no_grad;
  to->table.copy_(from.table);
  std::vector<torch::Tensor> a = from.networks(), b = to->networks();
  for (size_t k = 0; k < a.size(); ++k) b[k].copy_(a[k]);
}

void ExpectSameStepsAsTorchAdam(torch::Device device) {
  Model reference(1, device), flat(2, device);
  CopyInto(reference, &flat);
  std::vector<torch::optim::OptimizerParamGroup> groups;
  groups.emplace_back(std::vector<torch::Tensor>{reference.table},
                      std::make_unique<torch::optim::AdamOptions>(0.01));
  groups.emplace_back(reference.networks(), std::make_unique<torch::optim::AdamOptions>(0.003));
  torch::optim::Adam torch_adam(std::move(groups), torch::optim::AdamOptions(0.003));
  absl::StatusOr<FlatAdam> adam = FlatAdam::Create({{{flat.table}, 0.01}, {flat.networks(), 0.003}});
  ASSERT_TRUE(adam.ok()) << adam.status();
  EXPECT_EQ(adam->numel(), 96 + 6 * 8 + 8 + 8 + 1);

  torch::manual_seed(3);
  for (int step = 0; step < 20; ++step) {
    const torch::Tensor index = torch::randint(0, 48, {30 * 3}, torch::kLong).to(device);
    const torch::Tensor target = torch::randn({30}).to(device);
    torch_adam.zero_grad();
    reference.Loss(index, target).backward();
    torch_adam.step();
    adam->ZeroGrad();
    flat.Loss(index, target).backward();
    adam->Step();
  }
  EXPECT_EQ(adam->steps(), 20);
  EXPECT_TRUE(torch::allclose(flat.table, reference.table, 1e-5, 1e-7));
  std::vector<torch::Tensor> a = reference.networks(), b = flat.networks();
  for (size_t k = 0; k < a.size(); ++k) {
    EXPECT_TRUE(torch::allclose(b[k], a[k], 1e-5, 1e-7)) << "parameter " << k;
  }
  // The parameters moved: a learning rate of 0 for the table would have been a different result.
  Model untouched(1, device);
  EXPECT_FALSE(torch::allclose(flat.table, untouched.table, 1e-3, 1e-3));
}

TEST(FlatAdamTest, MatchesTorchAdamWithTwoLearningRates) { ExpectSameStepsAsTorchAdam(torch::kCPU); }

TEST(FlatAdamTest, MatchesTorchAdamOnCuda) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device";
  ExpectSameStepsAsTorchAdam(torch::Device(torch::kCUDA, 0));
}

TEST(FlatAdamTest, ParametersAndGradientsAreViewsOfTheBuffers) {
  Model model(4);
  absl::StatusOr<FlatAdam> adam = FlatAdam::Create({{{model.table}, 0.01}, {model.networks(), 0.01}});
  ASSERT_TRUE(adam.ok()) << adam.status();
  // The module still owns its (moved) parameter, so its forward uses the optimiser's values.
  EXPECT_EQ(model.hidden->weight.data_ptr(), model.hidden->parameters()[0].data_ptr());
  const float* buffer = adam->gradients().data_ptr<float>();
  EXPECT_EQ(model.table.grad().data_ptr<float>(), buffer);
  EXPECT_EQ(model.output->bias.grad().data_ptr<float>(), buffer + adam->numel() - 1);
  model.Loss(torch::arange(6, torch::kLong), torch::ones({2})).backward();
  EXPECT_GT(adam->gradients().abs().sum().item<float>(), 0.0f);
  EXPECT_TRUE(torch::equal(model.table.grad().reshape({-1}), adam->gradients().narrow(0, 0, 96)));
  // Dropping: only when the flag is set; then a step changes nothing but the moments' decay.
  adam->DropGradientsIf(torch::zeros({}, torch::kBool));
  EXPECT_GT(adam->gradients().abs().sum().item<float>(), 0.0f);
  adam->DropGradientsIf(torch::ones({}, torch::kBool));
  EXPECT_EQ(adam->gradients().abs().sum().item<float>(), 0.0f);
  const torch::Tensor before = model.table.detach().clone();
  adam->Step();
  EXPECT_TRUE(torch::equal(before, model.table));
}

TEST(FlatAdamTest, RejectsBadParametersAndOptions) {
  Model model(5);
  EXPECT_EQ(FlatAdam::Create({}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(FlatAdam::Create({{{model.table, model.table}, 0.01}}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(FlatAdam::Create({{{model.table}, 0.0}}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(FlatAdam::Create({{{model.table * 2}, 0.01}}).status().code(),  // not a leaf
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(FlatAdam::Create({{{torch::zeros({2}, torch::kFloat64).requires_grad_(true), model.table}, 0.01}})
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  FlatAdamOptions options;
  options.beta2 = 1.0;
  EXPECT_EQ(FlatAdam::Create({{{model.table}, 0.01}}, options).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace hislam
