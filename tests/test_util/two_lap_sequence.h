// The generated two-lap room of the loop-closure tests: frame k and frame k + frames / 2 show the same place.
#pragma once

#include "common/synth/synth_options.h"

namespace hislam::testing {

inline SynthOptions TwoLapSynthOptions(int width, int height, int frames) {
  SynthOptions synth;
  synth.seed = 7;
  synth.num_frames = frames;
  synth.path.num_loops = 2;
  synth.camera.width = width;
  synth.camera.height = height;
  synth.scene.texel_size_m = 0.01;
  return synth;
}

}  // namespace hislam::testing
