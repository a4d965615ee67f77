// CUDA fast path of the neural field after the hash-grid encoding (neural_field.cc and sdf_network.cc are
// the reference): one thread per point runs the positional encoding and both networks, and the backward
// pass writes the per-point GEMM rows of every weight gradient. Why: through autograd the field's query with
// its SDF gradient and the double backward of the normal loss are some four hundred small kernels per
// iteration, each launched by the host; here they are two launches besides the hash grid's passes and one
// GEMM per layer. The weights of both networks (about 7,000 floats at the paper's sizes) are staged in
// shared memory once per block: every thread reads the same weight at the same time (a broadcast).
#include <cuda_runtime.h>

#include "common/mapping/field_kernels_math.h"

namespace hislam {
namespace field_kernels {
namespace {

constexpr int kThreads = 128;

__host__ __device__ inline int LayerIn(const Mlp& m, int layer) { return layer == 0 ? m.input_dim : kHidden; }
__host__ __device__ inline int LayerOut(const Mlp& m, int layer) {
  return layer == 2 ? m.output_dim : kHidden;
}

int SharedFloats(const Args& a) {
  int total = 0;
  for (const Mlp* m : {&a.sdf, &a.colour}) {
    for (int layer = 0; layer < 3; ++layer) total += LayerOut(*m, layer) * (LayerIn(*m, layer) + 1);
  }
  return total;
}

// Copies one network's weights into shared memory and points `staged` at them.
__device__ float* Stage(const Mlp& global, Mlp* staged, float* shared) {
  *staged = global;
  for (int layer = 0; layer < 3; ++layer) {
    const int weights = LayerOut(global, layer) * LayerIn(global, layer);
    for (int i = threadIdx.x; i < weights; i += blockDim.x) shared[i] = global.weight[layer][i];
    staged->weight[layer] = shared;
    shared += weights;
    const int biases = LayerOut(global, layer);
    for (int i = threadIdx.x; i < biases; i += blockDim.x) shared[i] = global.bias[layer][i];
    staged->bias[layer] = shared;
    shared += biases;
  }
  return shared;
}

template <Pass kPass>
__global__ void FieldKernel(Args a) {
  extern __shared__ float shared[];
  Args local = a;
  float* next = Stage(a.sdf, &local.sdf, shared);
  Stage(a.colour, &local.colour, next);
  __syncthreads();
  const int64_t n = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (n < a.points) RunOne<kPass>(local, n);
}

}  // namespace

std::string LaunchPass(Pass pass, const Args& args, void* stream) {
  if (args.points == 0) return {};
  const int blocks = static_cast<int>((args.points + kThreads - 1) / kThreads);
  const size_t shared_bytes = static_cast<size_t>(SharedFloats(args)) * sizeof(float);
  const cudaStream_t cuda_stream = static_cast<cudaStream_t>(stream);
  auto launch = [&](auto kernel) -> cudaError_t {
    if (shared_bytes > 48 * 1024) {
      const cudaError_t error = cudaFuncSetAttribute(kernel, cudaFuncAttributeMaxDynamicSharedMemorySize,
                                                     static_cast<int>(shared_bytes));
      if (error != cudaSuccess) return error;
    }
    kernel<<<blocks, kThreads, shared_bytes, cuda_stream>>>(args);
    return cudaGetLastError();
  };
  const cudaError_t error =
      pass == Pass::kForward ? launch(FieldKernel<Pass::kForward>) : launch(FieldKernel<Pass::kBackward>);
  return error == cudaSuccess ? std::string() : std::string(cudaGetErrorString(error));
}

}  // namespace field_kernels
}  // namespace hislam
