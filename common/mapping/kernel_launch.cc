#include "common/mapping/kernel_launch.h"

#include <c10/util/Exception.h>

#ifdef HISLAM_WITH_CUDA
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>
#endif

namespace hislam {

#ifdef HISLAM_WITH_CUDA
bool MappingKernelsBuilt() { return true; }

void LaunchOnCurrentStream(const torch::Tensor& like, const char* caller,
                           const std::function<std::string(void* stream)>& launch) {
  const c10::cuda::CUDAGuard guard(like.device());
  const std::string error =
      launch(static_cast<void*>(c10::cuda::getCurrentCUDAStream(like.device().index()).stream()));
  TORCH_CHECK(error.empty(), caller, ": ", error);
}
#else
bool MappingKernelsBuilt() { return false; }

void LaunchOnCurrentStream(const torch::Tensor&, const char* caller,
                           const std::function<std::string(void* stream)>&) {
  TORCH_CHECK(false, caller, ": this build has no CUDA kernels (HISLAM_WITH_CUDA off)");
}
#endif

}  // namespace hislam
