#include "common/core/allocator.h"

#include <mutex>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace hislam {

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

}  // namespace hislam
