// Exact CPU ray casting of a synthetic Scene: RGB, depth (z in the camera frame) for a pinhole camera.
//
// One ray per pixel through the pixel centre (pixel centres at integer coordinates, as in CameraCalibration),
// analytic nearest-hit intersection with the room box (from inside), rotated boxes, capped cylinders and
// spheres. Colour = baked albedo (trilinear mip-mapped) x (ambient + two point lights below the ceiling with
// Lambertian shading, no shadows), so a surface point has the same colour from every view (brightness
// constancy) up to the optional exposure change. Optional Gaussian blur and Gaussian pixel noise are applied
// to the image afterwards; depth stays exact. Everything is deterministic; per-pixel noise is a hash of
// (key, pixel), so results do not depend on the thread count.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"
#include "common/geometry/se3.h"
#include "common/synth/scene.h"

namespace hislam {

struct RenderOptions {
  double noise_sigma = 0.0;    // std-dev of additive Gaussian pixel noise (8-bit intensity units); 0 = off
  double blur_sigma_px = 0.0;  // std-dev of the Gaussian blur (pixels); 0 = off
  double exposure_amplitude =
      0.0;  // relative amplitude of the smooth per-frame gain change (0.2 = +-20%); 0 = off
  double exposure_period_s = 4.0;  // period of the gain oscillation (s)
  double brightness = 1.0;         // base gain applied to every frame
  double ambient = 0.35;           // ambient light (fraction of the albedo)
  double light_intensity = 0.55;   // intensity of each of the two point lights
  double light_falloff_m = 3.0;  // distance (m) at which a light's intensity has halved: I / (1 + (d / f)^2)
  bool mip_mapping = true;       // filter textures by the pixel footprint (no aliasing of fine texture)

  absl::Status Validate() const;
};

// Per-frame gain: brightness * (1 + exposure_amplitude * sin(2 pi time / period + phase)).
double ExposureGain(const RenderOptions& options, double time_s, double phase);

struct RayHit {
  double t = 0.0;    // hit point = origin + t * direction (t in units of the direction's length)
  int surface = -1;  // index into Scene::surfaces
  double u = 0.0;    // surface coordinates (m), see SurfaceKind
  double v = 0.0;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  // unit normal on the visible side
};

class Raycaster {
 public:
  // Keeps a reference: `scene` must outlive the ray caster. Options must be valid.
  Raycaster(const Scene& scene, const RenderOptions& options);

  // Nearest hit with t > 0 along origin + t * direction (direction need not be unit). False when nothing is
  // hit, which only happens for origins outside the room.
  bool Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, RayHit* hit) const;

  // Lit colour (linear, about [0, 1]) at a hit; footprint_m = pixel size on the surface (m) for mip-mapping.
  Eigen::Vector3f Shade(const Eigen::Vector3d& point, const RayHit& hit, float footprint_m) const;

  // Renders one view. The calibration must be valid and undistorted; outputs are resized to its size. Depth
  // is z in the camera frame (m); gain scales the colour; noise_key selects the pixel noise (when enabled).
  // `parallel` runs rows on all cores (ParallelFor); false renders on the calling thread.
  void Render(const CameraCalibration& calibration, const Se3d& world_from_camera, double gain,
              uint64_t noise_key, bool parallel, RgbImage* rgb, DepthImage* depth) const;

  const Scene& scene() const { return scene_; }
  const RenderOptions& options() const { return options_; }

 private:
  // Object parameters in a frame centred on the ray origin, computed once per view.
  struct PreparedObject {
    ObjectType type;
    int first_surface;
    double ox, oy, oz;  // ray origin in the object frame (box: rotated by -yaw; others: minus the centre)
    double cos_yaw, sin_yaw;
    double hx, hy, hz;  // half extents
    double c;           // cylinder: ox^2 + oy^2 - r^2; sphere: |o|^2 - r^2
  };
  struct Prepared {
    Eigen::Vector3d origin;
    std::vector<PreparedObject> objects;
  };
  Prepared Prepare(const Eigen::Vector3d& origin) const;
  bool IntersectPrepared(const Prepared& prepared, const Eigen::Vector3d& direction, RayHit* hit) const;

  const Scene& scene_;
  RenderOptions options_;
  Eigen::Vector3d lights_[2];
};

}  // namespace hislam
