// Minimal data-parallel loop over an index range on all hardware threads.
#pragma once

#include <cstdint>
#include <functional>

namespace hislam {

// Number of worker threads ParallelFor uses: HISLAM_NUM_THREADS from the environment if set, else the hardware
// concurrency (at least 1).
int NumWorkerThreads();

// Calls body(begin, end) on disjoint chunks covering [0, count). Chunks are at least `min_chunk` long. Runs
// inline when count is small or only one thread is available. body must be thread-safe across chunks.
void ParallelFor(int64_t count, const std::function<void(int64_t begin, int64_t end)>& body,
                 int64_t min_chunk = 1);

}  // namespace hislam
