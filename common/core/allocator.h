// Process-wide allocator settings for tensor-heavy code.
#pragma once

namespace hislam {

// glibc serves every allocation above 128 KiB (its default mmap threshold) with a fresh mmap and returns it
// to the kernel on free, so each temporary tensor of the matcher and the BA (megabytes, hundreds per frame)
// pays page faults on first touch: measured 7x slower matching on CPU (511 ms vs 75 ms per edge at
// 320x240). This raises the mmap and trim thresholds so freed blocks are reused. Idempotent and thread-safe;
// a no-op where glibc's mallopt is not available. Called by Frontend::Create and the tools.
void TuneAllocatorForLargeTensors();

}  // namespace hislam
