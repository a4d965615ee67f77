#include "common/core/parallel.h"

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

namespace hislam {

int NumWorkerThreads() {
  if (const char* env = std::getenv("HISLAM_NUM_THREADS")) {
    const int n = std::atoi(env);
    if (n > 0) return n;
  }
  return std::max(1u, std::thread::hardware_concurrency());
}

void ParallelFor(int64_t count, const std::function<void(int64_t, int64_t)>& body, int64_t min_chunk) {
  if (count <= 0) return;
  min_chunk = std::max<int64_t>(1, min_chunk);
  const int64_t max_threads = std::max<int64_t>(1, count / min_chunk);
  const int threads = static_cast<int>(std::min<int64_t>(NumWorkerThreads(), max_threads));
  if (threads <= 1) {
    body(0, count);
    return;
  }
  // Dynamic scheduling over small chunks balances uneven work (ray casting cost varies per row).
  const int64_t chunk = std::max<int64_t>(min_chunk, count / (threads * 8));
  std::atomic<int64_t> next{0};
  auto worker = [&]() {
    while (true) {
      const int64_t begin = next.fetch_add(chunk);
      if (begin >= count) break;
      body(begin, std::min(count, begin + chunk));
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(threads - 1);
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& thread : pool) thread.join();
}

}  // namespace hislam
