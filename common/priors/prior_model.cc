#include "common/priors/prior_model.h"

#include <torch/nn/functional/upsampling.h>
#include <torch/script.h>

#include <cmath>
#include <filesystem>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

namespace F = torch::nn::functional;

// [1, C, h, w] from the accepted output ranks; InvalidArgument otherwise.
absl::StatusOr<torch::Tensor> AsBatchedMap(const torch::Tensor& t, int64_t channels, const char* what) {
  torch::Tensor out = t;
  if (out.dim() == 2 && channels == 1) out = out.unsqueeze(0).unsqueeze(0);
  if (out.dim() == 3) out = out.unsqueeze(0);
  if (out.dim() != 4 || out.size(0) != 1 || out.size(1) != channels) {
    return absl::InvalidArgumentError(absl::StrCat("prior model: the ", what, " output has shape ",
                                                   c10::str(t.sizes()), ", expected [1, ", channels,
                                                   ", h, w]"));
  }
  return out.to(torch::kFloat32);
}

torch::Tensor ResizeTo(const torch::Tensor& map, int64_t height, int64_t width) {
  if (map.size(2) == height && map.size(3) == width) return map;
  return F::interpolate(map, F::InterpolateFuncOptions()
                                 .size(std::vector<int64_t>{height, width})
                                 .mode(torch::kBilinear)
                                 .align_corners(false));
}

}  // namespace

absl::Status PriorModelOptions::Validate() const {
  if (input_width < 0 || input_height < 0 || (input_width == 0) != (input_height == 0)) {
    return absl::InvalidArgumentError("PriorModelOptions: input_width/input_height must both be 0 or > 0");
  }
  for (int c = 0; c < 3; ++c) {
    if (!std::isfinite(mean[c]) || !(stddev[c] > 0.0) || !std::isfinite(stddev[c])) {
      return absl::InvalidArgumentError("PriorModelOptions: mean must be finite and stddev > 0");
    }
  }
  return absl::OkStatus();
}

PriorModel::PriorModel(std::unique_ptr<torch::jit::Module> module, const PriorModelOptions& options)
    : module_(std::move(module)), options_(options) {}

PriorModel::~PriorModel() = default;

absl::StatusOr<std::unique_ptr<PriorModel>> PriorModel::Load(const std::string& path,
                                                             const PriorModelOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return absl::NotFoundError(absl::StrCat("prior model ", path, " not found"));
  }
  try {
    auto module = std::make_unique<torch::jit::Module>(torch::jit::load(path, options.device));
    module->eval();
    return std::unique_ptr<PriorModel>(new PriorModel(std::move(module), options));
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(absl::StrCat(
        "prior model ", path, " is not a loadable TorchScript module: ", e.what_without_backtrace()));
  }
}

absl::StatusOr<MonocularPriors> PriorModel::Predict(const RgbImage& image) {
  if (image.empty() || image.pixels.size() != static_cast<size_t>(image.width) * image.height * 3) {
    return absl::InvalidArgumentError("prior model: empty or malformed image");
  }
  MonocularPriors priors;
  priors.width = image.width;
  priors.height = image.height;
  try {
    const torch::NoGradGuard no_grad;
    torch::Tensor x = torch::from_blob(const_cast<uint8_t*>(image.pixels.data()),
                                       {image.height, image.width, 3}, torch::kUInt8)
                          .permute({2, 0, 1})
                          .unsqueeze(0)
                          .to(options_.device, torch::kFloat32)
                          .div(255.0);
    if (options_.input_width > 0) x = ResizeTo(x, options_.input_height, options_.input_width);
    const torch::Tensor mean =
        torch::tensor({options_.mean[0], options_.mean[1], options_.mean[2]}, torch::kFloat32)
            .view({1, 3, 1, 1});
    const torch::Tensor stddev =
        torch::tensor({options_.stddev[0], options_.stddev[1], options_.stddev[2]}, torch::kFloat32)
            .view({1, 3, 1, 1});
    x = (x - mean.to(x.device())) / stddev.to(x.device());
    torch::jit::IValue output;
    {
      std::lock_guard<std::mutex> lock(forward_mutex_);
      output = module_->forward({x});
    }

    torch::Tensor depth, normal;
    if (output.isTensor()) {
      depth = output.toTensor();
    } else if (output.isTuple()) {
      const auto& elements = output.toTuple()->elements();
      if (elements.empty() || elements.size() > 2 || !elements[0].isTensor() ||
          (elements.size() == 2 && !elements[1].isTensor())) {
        return absl::InvalidArgumentError("prior model: a tuple output must be (depth) or (depth, normals)");
      }
      depth = elements[0].toTensor();
      if (elements.size() == 2) normal = elements[1].toTensor();
    } else if (output.isGenericDict()) {
      for (const auto& entry : output.toGenericDict()) {
        if (!entry.key().isString() || !entry.value().isTensor()) continue;
        if (entry.key().toStringRef() == "depth") depth = entry.value().toTensor();
        if (entry.key().toStringRef() == "normal") normal = entry.value().toTensor();
      }
      if (!depth.defined() && !normal.defined()) {
        return absl::InvalidArgumentError(
            "prior model: a dict output needs a \"depth\" or \"normal\" tensor");
      }
    } else {
      return absl::InvalidArgumentError("prior model: forward must return a tensor, a tuple or a dict");
    }

    if (depth.defined()) {
      ASSIGN_OR_RETURN(torch::Tensor d, AsBatchedMap(depth, 1, "depth"));
      d = ResizeTo(d, image.height, image.width).view({image.height, image.width});
      const torch::Tensor valid = torch::isfinite(d) & (d > 0);
      torch::Tensor inverse = options_.inverse_depth_output ? d : d.reciprocal();
      inverse = torch::where(valid & torch::isfinite(inverse), inverse, torch::zeros_like(inverse))
                    .to(torch::kCPU)
                    .contiguous();
      priors.inverse_depth.assign(inverse.data_ptr<float>(), inverse.data_ptr<float>() + inverse.numel());
    }
    if (normal.defined()) {
      ASSIGN_OR_RETURN(torch::Tensor n, AsBatchedMap(normal, 3, "normal"));
      n = ResizeTo(n, image.height, image.width)[0].permute({1, 2, 0});  // [H, W, 3]
      if (options_.normals_in_unit_interval) n = n * 2.0 - 1.0;
      const torch::Tensor norm = n.norm(2, -1, /*keepdim=*/true);
      n = torch::where(torch::isfinite(norm) & (norm > 0.1), n / norm.clamp_min(1e-6), torch::zeros_like(n))
              .to(torch::kCPU)
              .contiguous();
      priors.normals.assign(n.data_ptr<float>(), n.data_ptr<float>() + n.numel());
    }
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("prior model: ", e.what_without_backtrace()));
  }
  RETURN_IF_ERROR(priors.Validate());
  return priors;
}

}  // namespace hislam
