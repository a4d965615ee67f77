#include "common/core/allocator.h"

#include <cstdlib>
#include <mutex>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace hislam {
namespace {

constexpr char kCudaAllocatorVariable[] = "PYTORCH_CUDA_ALLOC_CONF";

}  // namespace

void TuneAllocatorForLargeTensors() {
  static std::once_flag once;
  std::call_once(once, [] {
#if defined(__GLIBC__)
    // Blocks up to 32 MiB (glibc's largest allowed threshold on 64-bit) come from the heap and are reused
    // after free; the heap top is returned to the kernel only above 2 GiB free, and grows in 256 MiB steps.
    mallopt(M_MMAP_THRESHOLD, 32 << 20);
    mallopt(M_TRIM_THRESHOLD, static_cast<int>(((1LL << 31) - 1)));
    mallopt(M_TOP_PAD, 256 << 20);
#endif
  });
}

std::string ChooseCudaAllocatorSettings(const char* current_value) {
  return current_value != nullptr ? std::string(current_value) : std::string(kDefaultCudaAllocatorSettings);
}

std::string ApplyCudaAllocatorDefaults() {
#ifdef HISLAM_WITH_CUDA
  // Libtorch 1.x (Debian's, CPU only) would reject expandable_segments as an unknown option; the CUDA
  // fast paths already require the 2.x CUDA libtorch, which has it.
  if (std::getenv(kCudaAllocatorVariable) == nullptr) {
    setenv(kCudaAllocatorVariable, ChooseCudaAllocatorSettings(nullptr).c_str(), /*overwrite=*/0);
  }
#endif
  const char* value = std::getenv(kCudaAllocatorVariable);
  return value != nullptr ? std::string(value) : std::string();
}

}  // namespace hislam
