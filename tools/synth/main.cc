// hislam_synth: renders a synthetic room sequence in the Replica layout (see common/synth/writer.h).
//
//   hislam_synth --out DIR [--config deploy/config/synth_default.yaml] [--frames 300] [--width 640]
//                [--height 480] [--seed 1] [--loops 1] [--speed M_PER_S] [--noise SIGMA] [--blur SIGMA_PX]
//                [--exposure AMPLITUDE] [--fps HZ] [--print-config]
//
// Flags override the YAML config, which overrides the built-in defaults. The last line of the output is
// machine-readable: `synth_frames <n> synth_seconds <t> fps <f> out <dir>`.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <string>

#include "common/synth/synth_options.h"
#include "common/synth/writer.h"

namespace {

int Fail(const std::string& message) {
  std::fprintf(stderr, "hislam_synth: %s\n", message.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Render a synthetic room sequence (RGB, depth, poses, mesh) in the Replica layout"};
  std::string out_dir, config_path;
  int frames = 0, width = 0, height = 0, loops = 0;
  uint64_t seed = 0;
  double speed = 0.0, noise = 0.0, blur = 0.0, exposure = 0.0, fps = 0.0;
  bool print_config = false;
  app.add_option("--out", out_dir, "output directory (created if missing)");
  app.add_option("--config", config_path, "YAML options (e.g. deploy/config/synth_default.yaml)")
      ->check(CLI::ExistingFile);
  CLI::Option* frames_flag = app.add_option("--frames", frames, "number of frames (0 = from --speed)");
  CLI::Option* width_flag = app.add_option("--width", width, "image width (pixels)");
  CLI::Option* height_flag = app.add_option("--height", height, "image height (pixels)");
  CLI::Option* seed_flag = app.add_option("--seed", seed, "random seed");
  CLI::Option* loops_flag = app.add_option("--loops", loops, "loops around the room");
  CLI::Option* speed_flag =
      app.add_option("--speed", speed, "camera speed (m/s); sets the frame count unless --frames");
  CLI::Option* noise_flag = app.add_option("--noise", noise, "Gaussian pixel noise std-dev (8-bit units)");
  CLI::Option* blur_flag = app.add_option("--blur", blur, "Gaussian blur std-dev (pixels)");
  CLI::Option* exposure_flag =
      app.add_option("--exposure", exposure, "relative exposure change amplitude (0-1)");
  CLI::Option* fps_flag = app.add_option("--fps", fps, "frame rate (Hz) of the timestamps");
  app.add_flag("--print-config", print_config, "print the effective options as YAML and exit");
  CLI11_PARSE(app, argc, argv);

  hislam::SynthOptions options;
  if (!config_path.empty()) {
    if (absl::Status status = hislam::LoadSynthOptionsYaml(config_path, &options); !status.ok()) {
      return Fail(std::string(status.message()));
    }
  }
  if (frames_flag->count()) options.num_frames = frames;
  if (width_flag->count()) options.camera.width = width;
  if (height_flag->count()) options.camera.height = height;
  if (seed_flag->count()) options.seed = seed;
  if (loops_flag->count()) options.path.num_loops = loops;
  if (speed_flag->count()) {
    options.path.speed_mps = speed;
    // A speed on the command line decides the frame count unless --frames is given as well.
    if (!frames_flag->count()) options.num_frames = 0;
  }
  if (noise_flag->count()) options.render.noise_sigma = noise;
  if (blur_flag->count()) options.render.blur_sigma_px = blur;
  if (exposure_flag->count()) options.render.exposure_amplitude = exposure;
  if (fps_flag->count()) options.path.fps = fps;

  if (absl::Status status = options.Validate(); !status.ok()) return Fail(std::string(status.message()));
  if (print_config) {
    std::fputs(hislam::SynthOptionsToYaml(options).c_str(), stdout);
    return 0;
  }
  if (out_dir.empty()) return Fail("--out DIR is required");

  hislam::SynthSummary summary;
  if (absl::Status status = hislam::GenerateSequence(options, out_dir, &summary); !status.ok()) {
    return Fail(std::string(status.message()));
  }
  std::printf(
      "scene %.2f s, frames %.2f s (render + encode), %d objects, %d texture-less surfaces, path %.2f m at "
      "%.3f m/s\n",
      summary.scene_seconds, summary.frames_seconds, summary.num_objects, summary.num_textureless_surfaces,
      summary.path_length_m, summary.speed_mps);
  std::printf("synth_frames %d synth_seconds %.3f fps %.2f out %s\n", summary.num_frames,
              summary.total_seconds, summary.frames_per_second, summary.out_dir.c_str());
  return 0;
}
