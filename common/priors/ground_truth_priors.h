// Priors made from ground-truth depth, for testing the JDSA (HI-SLAM Eq. (2)-(3)) without a network: what a
// monocular network's output looks like to the JDSA, with a known distortion so an estimate can be checked.
//
//   prior(p) = (1 / depth(p) - offset) / scale * (1 + noise * field(p)),
//
// an unknown scale and offset in inverse depth per frame and a smooth relative error, field(p) in [-1, 1].
// The `hislam_priors make` tool writes prior folders with these, and the frontend's JDSA test feeds them
// directly.
#pragma once

#include <random>
#include <vector>

#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"
#include "common/priors/monocular_priors.h"

namespace hislam {

// A smooth zero-mean field over an image: four plane waves of 0.5-3 periods across the image's longer side,
// in random directions and phases, amplitude 1/4 each (so the sum lies in [-1, 1]).
class SmoothField {
 public:
  SmoothField() = default;  // zero everywhere
  static SmoothField Random(std::mt19937_64* rng, int width, int height);
  double At(int x, int y) const;

 private:
  struct Wave {
    double kx, ky, phase, amplitude;
  };
  std::vector<Wave> waves_;
};

struct PriorDistortion {
  double scale = 1.0;   // s: prior = (1 / depth - offset) / s
  double offset = 0.0;  // o, in inverse depth
  double noise = 0.0;   // amplitude of the relative error
  SmoothField field;    // its shape
};

// The distorted inverse-depth prior of `depth` (same size; 0 where depth is invalid or the distorted value
// is not positive). No normals.
MonocularPriors DistortedDepthPrior(const DepthImage& depth, const PriorDistortion& distortion);

// Camera-frame unit normals (x right, y down, z forward; facing the camera) from depth by the cross product
// of the back-projected neighbours; zero where a neighbour is missing or across a depth edge of more than
// 5 %. width * height * 3 values, the MonocularPriors::normals layout.
std::vector<float> NormalsFromDepth(const DepthImage& depth, const PinholeIntrinsics& intrinsics);

// Turns every non-zero normal by a smooth rotation about the image-plane axes, angles max_degrees *
// field_x(p) about x and max_degrees * field_y(p) about y (so up to sqrt(2) max_degrees in all), keeping
// unit length.
void PerturbNormals(std::vector<float>* normals, int width, int height, double max_degrees,
                    const SmoothField& field_x, const SmoothField& field_y);

}  // namespace hislam
