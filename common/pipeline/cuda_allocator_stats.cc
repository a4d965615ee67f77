#include "common/pipeline/cuda_allocator_stats.h"

#include "absl/strings/str_cat.h"

#ifdef HISLAM_WITH_CUDA
#include <c10/cuda/CUDACachingAllocator.h>
#include <torch/cuda.h>
#endif

namespace hislam {

absl::StatusOr<CudaAllocatorStats> QueryCudaAllocatorStats(int device_index) {
#ifdef HISLAM_WITH_CUDA
  if (device_index < 0 || device_index >= static_cast<int>(torch::cuda::device_count())) {
    return absl::InvalidArgumentError(absl::StrCat("QueryCudaAllocatorStats: no device cuda:", device_index));
  }
  const auto stats =
      c10::cuda::CUDACachingAllocator::getDeviceStats(static_cast<c10::DeviceIndex>(device_index));
  constexpr size_t kAggregate = 0;  // StatType::AGGREGATE: both pools, small and large blocks
  constexpr double kMib = 1024.0 * 1024.0;
  CudaAllocatorStats out;
  out.allocated_peak_mib = static_cast<double>(stats.allocated_bytes[kAggregate].peak) / kMib;
  out.reserved_peak_mib = static_cast<double>(stats.reserved_bytes[kAggregate].peak) / kMib;
  out.reserved_mib = static_cast<double>(stats.reserved_bytes[kAggregate].current) / kMib;
  out.segments = stats.segment[kAggregate].current;
  out.alloc_retries = stats.num_alloc_retries;
  return out;
#else
  return absl::UnimplementedError("QueryCudaAllocatorStats: this build has no CUDA (HISLAM_WITH_CUDA off)");
#endif
}

}  // namespace hislam
