// The CUDA caching allocator's own counters, for the benchmarks: they separate the memory live tensors
// need from what the allocator holds cached, which the device-wide figure (cudaMemGetInfo, nvidia-smi)
// lumps together. Torch-free header; implemented in hislam_sessions.
#pragma once

#include <cstdint>

#include "absl/status/statusor.h"

namespace hislam {

struct CudaAllocatorStats {
  double allocated_peak_mib = 0.0;  // most memory held by live tensors at once since the process started
  double reserved_peak_mib = 0.0;   // most memory the allocator held from the driver at once
  double reserved_mib = 0.0;        // what it holds now
  int64_t segments = 0;             // segments (driver allocations or expandable mappings) held now
  int64_t alloc_retries = 0;        // allocations that failed, freed the cache and tried again
};

// Counters of cuda:device_index. Unimplemented in builds without HISLAM_WITH_CUDA, InvalidArgument for a
// device this process cannot see.
absl::StatusOr<CudaAllocatorStats> QueryCudaAllocatorStats(int device_index);

}  // namespace hislam
