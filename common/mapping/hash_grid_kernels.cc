#include "common/mapping/hash_grid_kernels.h"

#include <c10/util/Exception.h>
#include <torch/autograd.h>

#include <string>

#include "common/mapping/hash_grid_kernels_math.h"
#include "common/mapping/kernel_launch.h"

namespace hislam {
namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;
namespace kernels = hash_grid_kernels;

// The per-level row layout, as CornerMajorCorners in hash_grid.cc derives it on the device.
kernels::Levels MakeLevels(const std::vector<int64_t>& resolutions, int64_t rows) {
  TORCH_CHECK(!resolutions.empty() && resolutions.size() <= static_cast<size_t>(kernels::kMaxLevels),
              "FusedHashGridEncode: 1 to ", kernels::kMaxLevels, " levels");
  kernels::Levels levels;
  levels.count = static_cast<int>(resolutions.size());
  for (int l = 0; l < levels.count; ++l) {
    const int64_t side = resolutions[l] + 1;
    const int64_t lattice_rows = side * side * side;
    const bool dense = lattice_rows <= rows;
    // Hashed vertices of a dense level go to the top 2^k rows the lattice leaves free (2^k <= T - lattice).
    int64_t spare = 0;
    if (dense && lattice_rows < rows) {
      spare = 1;
      while (spare * 2 <= rows - lattice_rows) spare *= 2;
    }
    levels.resolution[l] = resolutions[l];
    levels.side[l] = side;
    levels.dense[l] = dense;
    levels.hash_offset[l] = spare > 0 ? rows - spare : 0;
    levels.hash_mask[l] = spare > 0 ? spare - 1 : rows - 1;
  }
  return levels;
}

kernels::Args MakeArgs(const std::vector<int64_t>& resolutions, const torch::Tensor& unit_points,
                       const torch::Tensor& table) {
  TORCH_CHECK(unit_points.is_contiguous() && table.is_contiguous(), "FusedHashGridEncode: contiguous inputs");
  kernels::Args args;
  args.levels = MakeLevels(resolutions, table.size(1));
  TORCH_CHECK(table.size(0) == args.levels.count, "FusedHashGridEncode: one resolution per table level");
  args.points = unit_points.size(0);
  args.rows = table.size(1);
  args.features = static_cast<int>(table.size(2));
  args.unit_points = unit_points.data_ptr<float>();
  args.table = table.data_ptr<float>();
  return args;
}

using kernels::Pass;

template <Pass kPass>
void HostLoop(const kernels::Args& args) {
  const int64_t work = args.points * args.levels.count;
  for (int64_t index = 0; index < work; ++index) kernels::RunOne<kPass>(args, index);
}

// Runs a pass over all (point, level) pairs: the CUDA launch on the inputs' device, or the host loop.
void Run(Pass pass, const kernels::Args& args, const torch::Tensor& like) {
  if (like.is_cuda()) {
#ifdef HISLAM_WITH_CUDA
    return LaunchOnCurrentStream(like, "FusedHashGridEncode",
                                 [&](void* stream) { return kernels::LaunchPass(pass, args, stream); });
#else
    return LaunchOnCurrentStream(like, "FusedHashGridEncode", nullptr);  // fails: no kernels in this build
#endif
  }
  switch (pass) {
    case Pass::kEncode:
      return HostLoop<Pass::kEncode>(args);
    case Pass::kTableGradient:
      return HostLoop<Pass::kTableGradient>(args);
    case Pass::kPointGradient:
      return HostLoop<Pass::kPointGradient>(args);
    case Pass::kPointGradientBackward:
      return HostLoop<Pass::kPointGradientBackward>(args);
    case Pass::kCombinedTableGradient:
      return HostLoop<Pass::kCombinedTableGradient>(args);
  }
}

// grad_points = d <grad_features, encode(u)> / d u, differentiable in turn (the normal loss).
class PointGradientFunction : public torch::autograd::Function<PointGradientFunction> {
 public:
  static torch::Tensor forward(AutogradContext* ctx, torch::Tensor grad_features, torch::Tensor unit_points,
                               torch::Tensor table, std::vector<int64_t> resolutions) {
    grad_features = grad_features.contiguous();
    ctx->save_for_backward({grad_features, unit_points, table});
    ctx->saved_data["resolutions"] = resolutions;
    kernels::Args args = MakeArgs(resolutions, unit_points, table);
    torch::Tensor grad_points = torch::zeros_like(unit_points);
    args.grad_features = grad_features.data_ptr<float>();
    args.grad_points = grad_points.data_ptr<float>();
    Run(Pass::kPointGradient, args, unit_points);
    return grad_points;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    const variable_list saved = ctx->get_saved_variables();
    const torch::Tensor& grad_features = saved[0];
    const torch::Tensor& unit_points = saved[1];
    const torch::Tensor& table = saved[2];
    const torch::Tensor v = grads[0].to(torch::kFloat32).contiguous();
    kernels::Args args = MakeArgs(ctx->saved_data["resolutions"].toIntVector(), unit_points, table);
    args.grad_features = grad_features.data_ptr<float>();
    args.grad_of_grad_points = v.data_ptr<float>();
    torch::Tensor out_grad_features, grad_points, grad_table;
    if (ctx->needs_input_grad(0)) {
      out_grad_features = torch::empty_like(grad_features);
      args.out_grad_features = out_grad_features.data_ptr<float>();
    }
    if (ctx->needs_input_grad(1)) {
      grad_points = torch::zeros_like(unit_points);
      args.grad_points = grad_points.data_ptr<float>();
    }
    if (ctx->needs_input_grad(2)) {
      grad_table = torch::zeros_like(table);
      args.grad_table = grad_table.data_ptr<float>();
    }
    if (out_grad_features.defined() || grad_points.defined() || grad_table.defined()) {
      Run(Pass::kPointGradientBackward, args, unit_points);
    }
    return {out_grad_features, grad_points, grad_table, torch::Tensor()};
  }
};

class EncodeFunction;

// grad_table = d <grad_features, encode(u)> / d table, a scatter of the weighted incoming gradient.
// Differentiable in turn (a loss on the table gradient, with create_graph): for the incoming W,
// <W, grad_table> = <grad_features, encode_W(u)>, so its derivatives are the encoding with W as the table
// (w.r.t. grad_features) and the point gradient with W as the table (w.r.t. the points); it does not depend
// on the table's values.
class TableGradientFunction : public torch::autograd::Function<TableGradientFunction> {
 public:
  static torch::Tensor forward(AutogradContext* ctx, torch::Tensor grad_features, torch::Tensor unit_points,
                               torch::Tensor table, std::vector<int64_t> resolutions) {
    grad_features = grad_features.contiguous();
    ctx->save_for_backward({grad_features, unit_points});
    ctx->saved_data["resolutions"] = resolutions;
    torch::Tensor grad_table = torch::zeros_like(table);
    kernels::Args args = MakeArgs(resolutions, unit_points, table);
    args.grad_features = grad_features.data_ptr<float>();
    args.grad_table = grad_table.data_ptr<float>();
    Run(Pass::kTableGradient, args, unit_points);
    return grad_table;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads);
};

class EncodeFunction : public torch::autograd::Function<EncodeFunction> {
 public:
  static torch::Tensor forward(AutogradContext* ctx, torch::Tensor unit_points, torch::Tensor table,
                               std::vector<int64_t> resolutions) {
    ctx->save_for_backward({unit_points, table});
    ctx->saved_data["resolutions"] = resolutions;
    kernels::Args args = MakeArgs(resolutions, unit_points, table);
    torch::Tensor features =
        torch::empty({unit_points.size(0), table.size(0) * table.size(2)}, table.options());
    args.features_out = features.data_ptr<float>();
    Run(Pass::kEncode, args, unit_points);
    return features;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    const variable_list saved = ctx->get_saved_variables();
    const torch::Tensor& unit_points = saved[0];
    const torch::Tensor& table = saved[1];
    const std::vector<int64_t> resolutions = ctx->saved_data["resolutions"].toIntVector();
    const torch::Tensor grad_features = grads[0].to(torch::kFloat32).contiguous();
    torch::Tensor grad_points, grad_table;
    if (ctx->needs_input_grad(0)) {
      // Through a function of its own, so that a graph built here (create_graph) can be differentiated.
      grad_points = PointGradientFunction::apply(grad_features, unit_points, table, resolutions);
    }
    if (ctx->needs_input_grad(1)) {
      grad_table = TableGradientFunction::apply(grad_features, unit_points, table, resolutions);
    }
    return {grad_points, grad_table, torch::Tensor()};
  }
};

variable_list TableGradientFunction::backward(AutogradContext* ctx, variable_list grads) {
  const variable_list saved = ctx->get_saved_variables();
  const torch::Tensor& grad_features = saved[0];
  const torch::Tensor& unit_points = saved[1];
  const std::vector<int64_t> resolutions = ctx->saved_data["resolutions"].toIntVector();
  const torch::Tensor w = grads[0].to(torch::kFloat32).contiguous();
  torch::Tensor out_grad_features, grad_points;
  if (ctx->needs_input_grad(0)) out_grad_features = EncodeFunction::apply(unit_points, w, resolutions);
  if (ctx->needs_input_grad(1)) {
    grad_points = PointGradientFunction::apply(grad_features, unit_points, w, resolutions);
  }
  return {out_grad_features, grad_points, torch::Tensor(), torch::Tensor()};
}

}  // namespace

bool HashGridKernelsBuilt() { return MappingKernelsBuilt(); }

bool FusedHashGridApplies(const torch::Tensor& unit_points, const torch::Tensor& table,
                          const HashGridOptions& options) {
  if (!unit_points.defined() || !table.defined()) return false;
  const bool device_ok = table.is_cuda() ? (options.cuda_kernels && HashGridKernelsBuilt())
                                         : (table.is_cpu() && options.fused_arithmetic_on_cpu);
  if (!device_ok || unit_points.device() != table.device()) return false;
  if (unit_points.scalar_type() != torch::kFloat32 || table.scalar_type() != torch::kFloat32) return false;
  if (unit_points.dim() != 2 || unit_points.size(1) != 3 || table.dim() != 3) return false;
  const int64_t rows = table.size(1);
  return table.size(0) >= 1 && table.size(0) <= kernels::kMaxLevels && table.size(2) >= 1 &&
         table.size(2) <= kernels::kMaxFeatures && rows >= 1 && (rows & (rows - 1)) == 0;
}

namespace {

const float* ConstData(const torch::Tensor& t) { return t.defined() ? t.data_ptr<float>() : nullptr; }
float* MutableData(const torch::Tensor& t) { return t.defined() ? t.data_ptr<float>() : nullptr; }

}  // namespace

void RunHashGridPass(hash_grid_kernels::Pass pass, const std::vector<int64_t>& resolutions,
                     const torch::Tensor& unit_points, const torch::Tensor& table,
                     const HashGridPassTensors& io) {
  kernels::Args args = MakeArgs(resolutions, unit_points, table);
  for (const torch::Tensor* t : {&io.features_out, &io.grad_features, &io.grad_table, &io.grad_points,
                                 &io.grad_of_grad_points, &io.out_grad_features, &io.tangent_weights}) {
    TORCH_CHECK(!t->defined() || (t->is_contiguous() && t->scalar_type() == torch::kFloat32 &&
                                  t->device() == unit_points.device()),
                "RunHashGridPass: contiguous float32 tensors on the points' device");
  }
  TORCH_CHECK(!io.tangent_weights.defined() || io.grad_of_grad_points.defined(),
              "RunHashGridPass: tangent_weights need grad_of_grad_points");
  args.features_out = MutableData(io.features_out);
  args.grad_features = ConstData(io.grad_features);
  args.grad_table = MutableData(io.grad_table);
  args.grad_points = MutableData(io.grad_points);
  args.grad_of_grad_points = ConstData(io.grad_of_grad_points);
  args.out_grad_features = MutableData(io.out_grad_features);
  args.tangent_weights = ConstData(io.tangent_weights);
  Run(pass, args, unit_points);
}

torch::Tensor FusedHashGridEncode(const torch::Tensor& unit_points, const torch::Tensor& table,
                                  const std::vector<int64_t>& resolutions) {
  TORCH_CHECK(unit_points.dim() == 2 && unit_points.size(1) == 3,
              "FusedHashGridEncode: points must be [N, 3]");
  TORCH_CHECK(table.dim() == 3 && static_cast<size_t>(table.size(0)) == resolutions.size(),
              "FusedHashGridEncode: table must be [L, T, F] with one resolution per level");
  TORCH_CHECK(unit_points.device() == table.device(), "FusedHashGridEncode: points and table on one device");
  TORCH_CHECK(unit_points.scalar_type() == torch::kFloat32 && table.scalar_type() == torch::kFloat32,
              "FusedHashGridEncode: float32 points and table");
  const int64_t rows = table.size(1);
  TORCH_CHECK(rows >= 1 && (rows & (rows - 1)) == 0,
              "FusedHashGridEncode: the table size must be a power of two");
  TORCH_CHECK(table.size(2) >= 1 && table.size(2) <= kernels::kMaxFeatures, "FusedHashGridEncode: 1 to ",
              kernels::kMaxFeatures, " features per level");
  return EncodeFunction::apply(unit_points.contiguous(), table, resolutions);
}

}  // namespace hislam
