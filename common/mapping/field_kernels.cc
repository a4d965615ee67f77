#include "common/mapping/field_kernels.h"

#include <c10/core/GradMode.h>
#include <c10/util/Exception.h>
#include <torch/autograd.h>

#include <cstdint>
#include <string>

#include "common/mapping/field_kernels_math.h"
#include "common/mapping/hash_grid_kernels.h"
#include "common/mapping/kernel_launch.h"

namespace hislam {
namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;
namespace kernels = field_kernels;
using HashPass = hash_grid_kernels::Pass;

// The scalar configuration, kept in the autograd context between forward and backward.
struct Config {
  FusedFieldSettings settings;
  bool need_gradient = false;
  // Forward only: the backward may run, so keep what it reads (it finds them in the saved tensors).
  bool save_preactivations = false;

  void Save(AutogradContext* ctx) const {
    const FusedFieldSettings& s = settings;
    ctx->saved_data["resolutions"] = s.resolutions;
    ctx->saved_data["integers"] = std::vector<int64_t>{
        s.positional_encoding.num_frequencies, s.positional_encoding.include_input ? 1 : 0,
        static_cast<int64_t>(s.sdf_activation), static_cast<int64_t>(s.colour_activation), need_gradient ? 1 : 0};
    ctx->saved_data["reals"] = std::vector<double>{s.sdf_beta, s.colour_beta, s.inv_extent, s.outside_sdf_m};
  }
  static Config Load(AutogradContext* ctx) {
    Config c;
    FusedFieldSettings& s = c.settings;
    s.resolutions = ctx->saved_data["resolutions"].toIntVector();
    const std::vector<int64_t> i = ctx->saved_data["integers"].toIntVector();
    const std::vector<double> r = ctx->saved_data["reals"].toDoubleVector();
    s.positional_encoding.num_frequencies = i[0];
    s.positional_encoding.include_input = i[1] != 0;
    s.sdf_activation = static_cast<kernels::Activation>(i[2]);
    s.colour_activation = static_cast<kernels::Activation>(i[3]);
    c.need_gradient = i[4] != 0;
    s.sdf_beta = r[0];
    s.colour_beta = r[1];
    s.inv_extent = r[2];
    s.outside_sdf_m = r[3];
    return c;
  }
};

// The twelve weight tensors in the function's argument order: SDF W0 b0 W1 b1 W2 b2, then colour.
using Weights = std::array<torch::Tensor, 12>;

kernels::Mlp MakeMlp(const torch::Tensor* layers, kernels::Activation activation, double beta) {
  kernels::Mlp m;
  m.input_dim = static_cast<int>(layers[0].size(1));
  m.output_dim = static_cast<int>(layers[4].size(0));
  m.activation = activation;
  m.beta = static_cast<float>(beta);
  for (int layer = 0; layer < 3; ++layer) {
    m.weight[layer] = layers[2 * layer].data_ptr<float>();
    m.bias[layer] = layers[2 * layer + 1].data_ptr<float>();
  }
  return m;
}

kernels::Args MakeArgs(const FusedFieldSettings& c, const Weights& w, const torch::Tensor& unit_points,
                       const torch::Tensor& inside, const torch::Tensor& hash) {
  kernels::Args a;
  a.points = unit_points.size(0);
  a.num_frequencies = static_cast<int>(c.positional_encoding.num_frequencies);
  a.include_input = c.positional_encoding.include_input;
  a.encoding_dim = static_cast<int>(c.positional_encoding.OutputDim());
  a.hash_dim = static_cast<int>(hash.size(1));
  a.sdf = MakeMlp(w.data(), c.sdf_activation, c.sdf_beta);
  a.colour = MakeMlp(w.data() + 6, c.colour_activation, c.colour_beta);
  a.feature_dim = a.sdf.output_dim - 1;
  a.inv_extent = static_cast<float>(c.inv_extent);
  a.outside_sdf = static_cast<float>(c.outside_sdf_m);
  a.unit_points = unit_points.data_ptr<float>();
  a.inside = inside.data_ptr<bool>();
  a.hash_features = hash.data_ptr<float>();
  return a;
}

template <kernels::Pass kPass>
void HostLoop(const kernels::Args& a) {
  for (int64_t n = 0; n < a.points; ++n) kernels::RunOne<kPass>(a, n);
}

void RunFieldPass(kernels::Pass pass, const kernels::Args& args, const torch::Tensor& like) {
  if (like.is_cuda()) {
#ifdef HISLAM_WITH_CUDA
    return LaunchOnCurrentStream(like, "FusedFieldQuery",
                                 [&](void* stream) { return kernels::LaunchPass(pass, args, stream); });
#else
    return LaunchOnCurrentStream(like, "FusedFieldQuery", nullptr);  // fails: no kernels in this build
#endif
  }
  switch (pass) {
    case kernels::Pass::kForward:
      return HostLoop<kernels::Pass::kForward>(args);
    case kernels::Pass::kColourBackward:
      return HostLoop<kernels::Pass::kColourBackward>(args);
    case kernels::Pass::kSdfBackward:
      return HostLoop<kernels::Pass::kSdfBackward>(args);
  }
}

torch::Tensor FloatContiguous(const torch::Tensor& t) { return t.to(torch::kFloat32).contiguous(); }

class FieldFunction : public torch::autograd::Function<FieldFunction> {
 public:
  static variable_list forward(AutogradContext* ctx, torch::Tensor unit_points, torch::Tensor inside,
                               torch::Tensor table, torch::Tensor sw0, torch::Tensor sb0, torch::Tensor sw1,
                               torch::Tensor sb1, torch::Tensor sw2, torch::Tensor sb2, torch::Tensor cw0,
                               torch::Tensor cb0, torch::Tensor cw1, torch::Tensor cb1, torch::Tensor cw2,
                               torch::Tensor cb2, Config config) {
    const Weights w = {sw0.contiguous(), sb0.contiguous(), sw1.contiguous(), sb1.contiguous(),
                       sw2.contiguous(), sb2.contiguous(), cw0.contiguous(), cb0.contiguous(),
                       cw1.contiguous(), cb1.contiguous(), cw2.contiguous(), cb2.contiguous()};
    const int64_t n = unit_points.size(0);
    const auto floats = unit_points.options();
    const torch::Tensor hash = torch::empty({n, table.size(0) * table.size(2)}, floats);
    HashGridPassTensors encode;
    encode.features_out = hash;
    RunHashGridPass(HashPass::kEncode, config.settings.resolutions, unit_points, table, encode);
    kernels::Args a = MakeArgs(config.settings, w, unit_points, inside, hash);
    const torch::Tensor sdf = torch::empty({n}, floats);
    const torch::Tensor feature = torch::empty({n, a.feature_dim}, floats);
    const torch::Tensor rgb = torch::empty({n, 3}, floats);
    torch::Tensor gradient, hash_weights;
    if (config.need_gradient) {
      gradient = torch::empty({n, 3}, floats);
      hash_weights = torch::empty({n, a.hash_dim}, floats);
      a.gradient_out = gradient.data_ptr<float>();
      a.hash_gradient_weights = hash_weights.data_ptr<float>();
    } else {
      gradient = torch::empty({0, 3}, floats);
      hash_weights = torch::empty({0}, floats);
    }
    a.sdf_out = sdf.data_ptr<float>();
    a.feature_out = feature.data_ptr<float>();
    a.rgb_out = rgb.data_ptr<float>();
    const torch::Tensor preactivations =
        torch::empty({config.save_preactivations ? 4 * kernels::kHidden : 0, n}, floats);
    if (config.save_preactivations) a.preactivations = preactivations.data_ptr<float>();
    RunFieldPass(kernels::Pass::kForward, a, unit_points);
    if (config.need_gradient) {
      HashGridPassTensors point_gradient;
      point_gradient.grad_features = hash_weights;
      point_gradient.grad_points = gradient;  // adds the hash grid's part to the encoding's
      RunHashGridPass(HashPass::kPointGradient, config.settings.resolutions, unit_points, table, point_gradient);
    }
    std::vector<torch::Tensor> saved = {unit_points,  inside,  table, hash,
                                        hash_weights, feature, rgb,   preactivations};
    saved.insert(saved.end(), w.begin(), w.end());
    ctx->save_for_backward(saved);
    config.Save(ctx);
    return {sdf, feature, rgb, gradient};
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    TORCH_CHECK(!c10::GradMode::is_enabled(),
                "FusedFieldQuery: its backward is not differentiable (create_graph)");
    const variable_list saved = ctx->get_saved_variables();
    const Config config = Config::Load(ctx);
    const torch::Tensor& unit_points = saved[0];
    const torch::Tensor& inside = saved[1];
    const torch::Tensor& table = saved[2];
    const torch::Tensor& hash = saved[3];
    const torch::Tensor& hash_weights = saved[4];
    const torch::Tensor& feature = saved[5];
    const torch::Tensor& rgb = saved[6];
    const torch::Tensor& preactivations = saved[7];
    TORCH_CHECK(preactivations.size(0) > 0,
                "FusedFieldQuery: backward of a forward that kept no pre-activations");
    Weights w;
    for (int i = 0; i < 12; ++i) w[i] = saved[8 + i];
    const int64_t n = unit_points.size(0);
    const auto floats = unit_points.options();
    kernels::Args a = MakeArgs(config.settings, w, unit_points, inside, hash);
    const torch::Tensor grad_sdf = grads[0].defined() ? FloatContiguous(grads[0]) : torch::zeros({n}, floats);
    const torch::Tensor grad_feature = grads[1].defined() ? FloatContiguous(grads[1]) : torch::Tensor();
    const torch::Tensor grad_rgb =
        grads[2].defined() ? FloatContiguous(grads[2]) : torch::zeros({n, 3}, floats);
    const torch::Tensor grad_gradient =
        config.need_gradient && grads[3].defined() ? FloatContiguous(grads[3]) : torch::Tensor();
    const bool tangent = grad_gradient.defined();
    a.grad_sdf = grad_sdf.data_ptr<float>();
    a.grad_feature = grad_feature.defined() ? grad_feature.data_ptr<float>() : nullptr;
    a.grad_rgb = grad_rgb.data_ptr<float>();
    torch::Tensor hash_tangent;
    if (tangent) {
      hash_tangent = torch::empty({n, a.hash_dim}, floats);
      HashGridPassTensors pass;
      pass.grad_features = hash_weights;
      pass.grad_of_grad_points = grad_gradient;
      pass.out_grad_features = hash_tangent;
      RunHashGridPass(HashPass::kPointGradientBackward, config.settings.resolutions, unit_points, table, pass);
      a.grad_gradient = grad_gradient.data_ptr<float>();
      a.hash_tangent = hash_tangent.data_ptr<float>();
    }
    // The rows and adjoints of each layer (see field_kernels_launch.h).
    std::array<torch::Tensor, 3> sdf_rows, sdf_adjoints, colour_rows, colour_adjoints;
    const int64_t sdf_count = tangent ? 2 * n : n;
    // Rows a multiple of 4 floats apart (16-byte aligned rows for the outer-product kernel's copies); the
    // buffers are the first `count` columns.
    auto pitch = [](int64_t count) { return (count + 3) / 4 * 4; };
    a.sdf_pitch = pitch(sdf_count);
    a.colour_pitch = pitch(n);
    for (int layer = 0; layer < 3; ++layer) {
      const kernels::Mlp* mlps[2] = {&a.sdf, &a.colour};
      for (int k = 0; k < 2; ++k) {
        const int in = layer == 0 ? mlps[k]->input_dim : kernels::kHidden;
        const int out = layer == 2 ? mlps[k]->output_dim : kernels::kHidden;
        const int64_t count = k == 0 ? sdf_count : n;
        const int64_t row_pitch = k == 0 ? a.sdf_pitch : a.colour_pitch;
        const torch::Tensor rows = torch::empty({in + 1, row_pitch}, floats).narrow(1, 0, count);
        const torch::Tensor adjoints = torch::empty({out, row_pitch}, floats).narrow(1, 0, count);
        (k == 0 ? sdf_rows : colour_rows)[layer] = rows;
        (k == 0 ? sdf_adjoints : colour_adjoints)[layer] = adjoints;
        (k == 0 ? a.sdf_rows : a.colour_rows)[layer] = rows.data_ptr<float>();
        (k == 0 ? a.sdf_adjoints : a.colour_adjoints)[layer] = adjoints.data_ptr<float>();
      }
    }
    const torch::Tensor hash_adjoint = torch::empty({n, a.hash_dim}, floats);
    a.hash_adjoint = hash_adjoint.data_ptr<float>();
    const torch::Tensor feature_adjoint = torch::empty({n, a.feature_dim}, floats);
    a.saved_feature = feature.data_ptr<float>();
    a.saved_rgb = rgb.data_ptr<float>();
    a.preactivations = preactivations.data_ptr<float>();
    a.feature_adjoint = feature_adjoint.data_ptr<float>();
    RunFieldPass(kernels::Pass::kColourBackward, a, unit_points);
    RunFieldPass(kernels::Pass::kSdfBackward, a, unit_points);

    const torch::Tensor grad_table = torch::zeros_like(table);
    HashGridPassTensors scatter;
    scatter.grad_features = hash_adjoint;
    scatter.grad_table = grad_table;
    if (tangent) {
      scatter.grad_of_grad_points = grad_gradient;
      scatter.tangent_weights = hash_weights;
    }
    RunHashGridPass(HashPass::kCombinedTableGradient, config.settings.resolutions, unit_points, table, scatter);

    variable_list out(2 + 1 + 12);
    out[2] = grad_table;
    auto layer_gradients = [&](const std::array<torch::Tensor, 3>& rows,
                               const std::array<torch::Tensor, 3>& adjoints, int first) {
      for (int layer = 0; layer < 3; ++layer) {
        const torch::Tensor g = SumOfOuterProducts(adjoints[layer], rows[layer]);  // [out, in + 1]
        const int64_t in = rows[layer].size(0) - 1;
        out[first + 2 * layer] = g.narrow(1, 0, in);
        out[first + 2 * layer + 1] = g.select(1, in);
      }
    };
    layer_gradients(sdf_rows, sdf_adjoints, 3);
    layer_gradients(colour_rows, colour_adjoints, 9);
    out.push_back(torch::Tensor());  // config
    return out;
  }
};

bool Float32On(const torch::Tensor& t, const torch::Device& device) {
  return t.defined() && t.scalar_type() == torch::kFloat32 && t.device() == device;
}

}  // namespace

bool FieldKernelsBuilt() { return MappingKernelsBuilt(); }

torch::Tensor SumOfOuterProducts(const torch::Tensor& adjoints, const torch::Tensor& rows) {
  TORCH_CHECK(adjoints.dim() == 2 && rows.dim() == 2 && adjoints.size(1) == rows.size(1) &&
                  adjoints.device() == rows.device(),
              "SumOfOuterProducts: adjoints [out, R] and rows [in, R] on one device");
#ifdef HISLAM_WITH_CUDA
  // The kernel's 16-byte copies want rows that start 16-byte aligned.
  auto aligned_rows = [](const torch::Tensor& t) {
    return t.scalar_type() == torch::kFloat32 && t.stride(1) == 1 && t.stride(0) % 4 == 0 &&
           reinterpret_cast<uintptr_t>(t.data_ptr()) % 16 == 0;
  };
  if (adjoints.is_cuda() && aligned_rows(adjoints) && aligned_rows(rows) &&
      adjoints.size(0) <= kernels::kOuterProductMaxOut && rows.size(0) <= kernels::kOuterProductMaxIn) {
    kernels::OuterProductArgs args;
    args.adjoints = adjoints.data_ptr<float>();
    args.rows = rows.data_ptr<float>();
    args.adjoint_pitch = adjoints.stride(0);
    args.row_pitch = rows.stride(0);
    args.out = static_cast<int>(adjoints.size(0));
    args.in = static_cast<int>(rows.size(0));
    args.count = adjoints.size(1);
    const torch::Tensor result = torch::zeros({args.out, args.in}, adjoints.options());
    args.result = result.data_ptr<float>();
    LaunchOnCurrentStream(adjoints, "FusedFieldQuery",
                          [&](void* stream) { return kernels::LaunchOuterProductSum(args, stream); });
    return result;
  }
#endif
  return adjoints.mm(rows.t());
}

bool FusedFieldApplies(const FusedFieldParameters& p, const torch::Tensor& unit_points, bool cuda_kernels,
                       bool on_cpu) {
  if (!unit_points.defined() || unit_points.requires_grad()) return false;
  const torch::Device device = unit_points.device();
  const bool device_ok =
      unit_points.is_cuda() ? (cuda_kernels && FieldKernelsBuilt()) : (unit_points.is_cpu() && on_cpu);
  if (!device_ok || !Float32On(unit_points, device) || unit_points.dim() != 2 || unit_points.size(1) != 3) {
    return false;
  }
  HashGridOptions grid_options;
  grid_options.cuda_kernels = true;
  grid_options.fused_arithmetic_on_cpu = true;
  if (!FusedHashGridApplies(unit_points, p.table, grid_options)) return false;
  if (p.settings.resolutions.size() != static_cast<size_t>(p.table.size(0))) return false;
  const int64_t encoding = p.settings.positional_encoding.OutputDim();
  const int64_t hash_dim = p.table.size(0) * p.table.size(2);
  const int64_t frequencies = p.settings.positional_encoding.num_frequencies;
  if (frequencies < 0 || frequencies > 16 || encoding > kernels::kMaxEncoding) return false;
  for (int layer = 0; layer < 3; ++layer) {
    for (const torch::Tensor* t :
         {&p.sdf_weight[layer], &p.sdf_bias[layer], &p.colour_weight[layer], &p.colour_bias[layer]}) {
      if (!Float32On(*t, device)) return false;
    }
  }
  auto network_ok = [&](const std::array<torch::Tensor, 3>& weight, const std::array<torch::Tensor, 3>& bias,
                        int64_t input_dim, int64_t max_output) {
    const int64_t h = kernels::kHidden;
    const int64_t output = weight[2].dim() == 2 ? weight[2].size(0) : -1;
    return weight[0].dim() == 2 && weight[0].size(0) == h && weight[0].size(1) == input_dim &&
           weight[1].dim() == 2 && weight[1].size(0) == h && weight[1].size(1) == h && output >= 1 &&
           output <= max_output && weight[2].size(1) == h && bias[0].numel() == h && bias[1].numel() == h &&
           bias[2].numel() == output;
  };
  if (encoding + hash_dim > kernels::kMaxInput) return false;
  if (!network_ok(p.sdf_weight, p.sdf_bias, encoding + hash_dim, kernels::kMaxSdfOutput)) return false;
  const int64_t feature_dim = p.sdf_weight[2].size(0) - 1;
  if (encoding + feature_dim > kernels::kMaxInput) return false;
  return network_ok(p.colour_weight, p.colour_bias, encoding + feature_dim, 3) &&
         p.colour_weight[2].size(0) == 3;
}

FusedFieldOutputs FusedFieldQuery(const FusedFieldParameters& p, const torch::Tensor& unit_points,
                                  const torch::Tensor& inside, bool need_gradient) {
  TORCH_CHECK(FusedFieldApplies(p, unit_points, /*cuda_kernels=*/true, /*on_cpu=*/true),
              "FusedFieldQuery: parameters or points the kernels do not take");
  TORCH_CHECK(inside.defined() && inside.dim() == 1 && inside.size(0) == unit_points.size(0),
              "FusedFieldQuery: inside must be [N]");
  Config config;
  config.settings = p.settings;
  config.need_gradient = need_gradient;
  // Autograd records the function (so its backward may run) only then.
  bool any_requires_grad = p.table.requires_grad();
  for (int layer = 0; layer < 3; ++layer) {
    for (const torch::Tensor* t :
         {&p.sdf_weight[layer], &p.sdf_bias[layer], &p.colour_weight[layer], &p.colour_bias[layer]}) {
      any_requires_grad = any_requires_grad || t->requires_grad();
    }
  }
  config.save_preactivations = c10::GradMode::is_enabled() && any_requires_grad;
  const variable_list out = FieldFunction::apply(
      unit_points.contiguous(), inside.to(torch::kBool).contiguous(), p.table, p.sdf_weight[0], p.sdf_bias[0],
      p.sdf_weight[1], p.sdf_bias[1], p.sdf_weight[2], p.sdf_bias[2], p.colour_weight[0], p.colour_bias[0],
      p.colour_weight[1], p.colour_bias[1], p.colour_weight[2], p.colour_bias[2], config);
  return {out[0], out[1], out[2], out[3]};
}

}  // namespace hislam
