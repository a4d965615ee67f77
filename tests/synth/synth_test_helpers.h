// Shared fixtures for the synth tests: small, fast option sets.
#pragma once

#include <string>

#include "common/synth/synth_options.h"

namespace hislam {

// 160 x 120 pixels, 1 cm texels and few frames: a scene builds in a fraction of a second.
inline SynthOptions SmallSynthOptions(uint64_t seed = 1, int num_frames = 40) {
  SynthOptions options;
  options.seed = seed;
  options.num_frames = num_frames;
  options.camera.width = 160;
  options.camera.height = 120;
  options.scene.texel_size_m = 0.01;
  return options;
}

}  // namespace hislam
