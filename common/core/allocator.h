// Process-wide allocator settings for tensor-heavy code.
#pragma once

#include <string>

namespace hislam {

// glibc serves every allocation above 128 KiB (its default mmap threshold) with a fresh mmap and returns it
// to the kernel on free, so each temporary tensor of the matcher and the BA (megabytes, hundreds per frame)
// pays page faults on first touch: measured 7x slower matching on CPU (511 ms vs 75 ms per edge at
// 320x240). This raises the mmap and trim thresholds so freed blocks are reused. Idempotent and thread-safe;
// a no-op where glibc's mallopt is not available. Called by Frontend::Create and the tools.
void TuneAllocatorForLargeTensors();

// The CUDA caching allocator's settings this project runs with unless the user sets
// PYTORCH_CUDA_ALLOC_CONF. libtorch's default allocator carves fixed segments that it never returns; the
// tensors whose size follows the keyframe count (the frontend's and the map's keyframe state, the BA and
// PGBA systems, the per-iteration ray batches) fragment them, so reserved memory ran far above what was in
// use: two laps of hislam_bench_pipeline peaked at 9296 MiB device-wide on an H100, and at 1702 MiB with
// expandable segments (2026-12-22). Expandable segments grow one mapping per stream instead.
inline constexpr char kDefaultCudaAllocatorSettings[] = "expandable_segments:True";

// The value PYTORCH_CUDA_ALLOC_CONF should have given its current value (null when unset): the user's
// value when set, even when empty (an empty value keeps libtorch's own default), else
// kDefaultCudaAllocatorSettings.
std::string ChooseCudaAllocatorSettings(const char* current_value);

// In builds with the CUDA fast paths (HISLAM_WITH_CUDA, which need libtorch 2.x), sets
// PYTORCH_CUDA_ALLOC_CONF to ChooseCudaAllocatorSettings(its value); elsewhere leaves it alone. libtorch
// reads the variable when it first allocates CUDA memory, so this must run before any CUDA tensor exists, and
// before other threads start (setenv is not thread-safe): the programs call it first thing in main(). Returns
// the value in effect afterwards ("" when unset).
std::string ApplyCudaAllocatorDefaults();

}  // namespace hislam
