// CUDA fast path of the neural field after the hash-grid encoding (neural_field.cc and sdf_network.cc are
// the reference): one thread per point runs the positional encoding and both networks, and the backward
// passes write the per-point rows of every weight gradient. Why: through autograd the field's query with
// its SDF gradient and the double backward of the normal loss are some four hundred small kernels per
// iteration, each launched by the host; here they are three launches besides the hash grid's passes and one
// outer-product sum per layer. The weights of both networks (about 7,000 floats at the paper's sizes) are
// staged in shared memory once per block: every thread reads the same weight at the same time (a broadcast).
#include <cuda_pipeline.h>
#include <cuda_runtime.h>

#include "common/mapping/field_kernels_math.h"

namespace hislam {
namespace field_kernels {
namespace {

constexpr int kThreads = 128;
// Blocks of kThreads an SM must hold (__launch_bounds__), i.e. a register cap of 128 for the forward and the
// colour backward and 168 for the SDF backward. Left alone, the compiler took 220 registers for the SDF
// backward; capped, it spills about 150 bytes but runs with more warps (88,064 points on an H100, 2026-12-22,
// with both networks recomputed in the backward: SDF backward 0.574 -> 0.437 ms, forward 0.300 -> 0.244 ms).
// At a cap of 128 the SDF backward spilled a kilobyte and was slower; blocks of 64 or 256 threads were too.
template <Pass kPass>
constexpr int MinBlocks() {
  return kPass == Pass::kSdfBackward ? 3 : 4;
}

__host__ __device__ inline int LayerIn(const Mlp& m, int layer) { return layer == 0 ? m.input_dim : kHidden; }
__host__ __device__ inline int LayerOut(const Mlp& m, int layer) {
  return layer == 2 ? m.output_dim : kHidden;
}

// The networks a pass reads: the forward both, each backward pass its own (shared memory bounds how many
// blocks an SM holds, so a pass stages no more than it uses).
__host__ __device__ inline bool StagesSdf(Pass pass) { return pass != Pass::kColourBackward; }
__host__ __device__ inline bool StagesColour(Pass pass) { return pass != Pass::kSdfBackward; }

int NetworkFloats(const Mlp& m) {
  int total = 0;
  for (int layer = 0; layer < 3; ++layer) total += LayerOut(m, layer) * (LayerIn(m, layer) + 1);
  return total;
}

int SharedFloats(Pass pass, const Args& a) {
  return (StagesSdf(pass) ? NetworkFloats(a.sdf) : 0) + (StagesColour(pass) ? NetworkFloats(a.colour) : 0);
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
__global__ void __launch_bounds__(kThreads, MinBlocks<kPass>()) FieldKernel(Args a) {
  extern __shared__ float shared[];
  Args local = a;
  float* next = shared;
  if (StagesSdf(kPass)) next = Stage(a.sdf, &local.sdf, next);
  if (StagesColour(kPass)) Stage(a.colour, &local.colour, next);
  __syncthreads();
  const int64_t n = static_cast<int64_t>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (n < a.points) RunOne<kPass>(local, n);
}

// OuterProductKernel: one block per chunk of rows. Per stage of kTileK rows the block copies both operands
// into shared memory as they lie ([o][t], [i][t]) with 16-byte asynchronous copies (cp.async) into one
// buffer while it multiplies the other: loading and then multiplying each stage in turn left it
// latency-bound (60 us per layer, slower than cuBLAS). Each thread accumulates a 4 x 4 tile of the [out, in]
// product whose outputs and inputs are strided (o0 + u * tiles_out, i0 + w * tiles_in), so that the threads
// of a warp read consecutive shared-memory rows: with rows kTileK + 4 floats apart (an odd number of
// 16-byte units) those float4 reads are free of bank conflicts. Per four rows r a thread reads eight float4
// for 64 multiply-adds. The chunk's sums are added to the result with atomics.
constexpr int kTileK = 32;
constexpr int kStride = kTileK + 4;
constexpr int kMicro = 4;
constexpr int kPaddedOut = (kOuterProductMaxOut + kMicro - 1) / kMicro * kMicro;
constexpr int kPaddedIn = (kOuterProductMaxIn + kMicro - 1) / kMicro * kMicro;
constexpr int kOuterThreads = (kPaddedOut / kMicro) * (kPaddedIn / kMicro);  // one tile per thread
static_assert(kOuterProductChunk % kTileK == 0, "stages must start 16-byte aligned");
static_assert((kStride / 4) % 2 == 1, "an odd number of 16-byte units per shared-memory row");

__global__ void __launch_bounds__(kOuterThreads) OuterProductKernel(OuterProductArgs a) {
  __shared__ __align__(16) float adjoints[2][kPaddedOut][kStride];
  __shared__ __align__(16) float rows[2][kPaddedIn][kStride];
  const int tiles_out = (a.out + kMicro - 1) / kMicro;
  const int tiles_in = (a.in + kMicro - 1) / kMicro;
  const int adjoint_rows = tiles_out * kMicro, all_rows = adjoint_rows + tiles_in * kMicro;
  constexpr int kQuads = kTileK / 4;  // 16-byte units per row and stage
  const int64_t begin = static_cast<int64_t>(blockIdx.x) * kOuterProductChunk;
  const int64_t end = begin + kOuterProductChunk < a.count ? begin + kOuterProductChunk : a.count;
  // Queues the copies of the stage at row `first` into buffer b; zeros beyond the operands' ends.
  auto issue = [&](int b, int64_t first) {
    for (int e = threadIdx.x; e < all_rows * kQuads; e += kOuterThreads) {
      const int j = e / kQuads, q = e % kQuads;
      const bool adjoint = j < adjoint_rows;
      const int row = adjoint ? j : j - adjoint_rows;
      float* target = adjoint ? &adjoints[b][row][4 * q] : &rows[b][row][4 * q];
      const int64_t r = first + 4 * q;
      const int64_t valid = row < (adjoint ? a.out : a.in) && r < end ? (end - r < 4 ? end - r : 4) : 0;
      if (valid > 0) {
        const float* source =
            adjoint ? a.adjoints + row * a.adjoint_pitch + r : a.rows + row * a.row_pitch + r;
        __pipeline_memcpy_async(target, source, 16, static_cast<size_t>(4 * (4 - valid)));
      } else {
        *reinterpret_cast<float4*>(target) = make_float4(0.0f, 0.0f, 0.0f, 0.0f);
      }
    }
    __pipeline_commit();
  };
  const bool active = static_cast<int>(threadIdx.x) < tiles_out * tiles_in;
  const int o0 = active ? threadIdx.x / tiles_in : 0;
  const int i0 = active ? threadIdx.x % tiles_in : 0;
  float sum[kMicro][kMicro] = {};
  issue(0, begin);
  int b = 0;
  for (int64_t first = begin; first < end; first += kTileK, b ^= 1) {
    if (first + kTileK < end) {
      issue(b ^ 1, first + kTileK);
      __pipeline_wait_prior(1);
    } else {
      __pipeline_wait_prior(0);
    }
    __syncthreads();
    if (active) {
#pragma unroll 2
      for (int q = 0; q < kQuads; ++q) {
        float4 x[kMicro], y[kMicro];
#pragma unroll
        for (int u = 0; u < kMicro; ++u) {
          x[u] = *reinterpret_cast<const float4*>(&adjoints[b][o0 + u * tiles_out][4 * q]);
          y[u] = *reinterpret_cast<const float4*>(&rows[b][i0 + u * tiles_in][4 * q]);
        }
#pragma unroll
        for (int u = 0; u < kMicro; ++u) {
#pragma unroll
          for (int w = 0; w < kMicro; ++w) {
            sum[u][w] += x[u].x * y[w].x + x[u].y * y[w].y + x[u].z * y[w].z + x[u].w * y[w].w;
          }
        }
      }
    }
    __syncthreads();  // before the next stage's copies overwrite this buffer
  }
  if (!active) return;
#pragma unroll
  for (int u = 0; u < kMicro; ++u) {
#pragma unroll
    for (int w = 0; w < kMicro; ++w) {
      const int o = o0 + u * tiles_out, i = i0 + w * tiles_in;
      if (o < a.out && i < a.in) atomicAdd(&a.result[o * a.in + i], sum[u][w]);
    }
  }
}

}  // namespace

std::string LaunchOuterProductSum(const OuterProductArgs& args, void* stream) {
  if (args.count == 0) return {};
  if (args.out < 1 || args.out > kOuterProductMaxOut || args.in < 1 || args.in > kOuterProductMaxIn) {
    return "LaunchOuterProductSum: layer size out of range";
  }
  const int blocks = static_cast<int>((args.count + kOuterProductChunk - 1) / kOuterProductChunk);
  OuterProductKernel<<<blocks, kOuterThreads, 0, static_cast<cudaStream_t>(stream)>>>(args);
  const cudaError_t error = cudaGetLastError();
  return error == cudaSuccess ? std::string() : std::string(cudaGetErrorString(error));
}

std::string LaunchPass(Pass pass, const Args& args, void* stream) {
  if (args.points == 0) return {};
  const int blocks = static_cast<int>((args.points + kThreads - 1) / kThreads);
  const size_t shared_bytes = static_cast<size_t>(SharedFloats(pass, args)) * sizeof(float);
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
  cudaError_t error = cudaSuccess;
  switch (pass) {
    case Pass::kForward:
      error = launch(FieldKernel<Pass::kForward>);
      break;
    case Pass::kColourBackward:
      error = launch(FieldKernel<Pass::kColourBackward>);
      break;
    case Pass::kSdfBackward:
      error = launch(FieldKernel<Pass::kSdfBackward>);
      break;
  }
  return error == cudaSuccess ? std::string() : std::string(cudaGetErrorString(error));
}

}  // namespace field_kernels
}  // namespace hislam
