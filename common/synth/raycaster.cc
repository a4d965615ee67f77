#include "common/synth/raycaster.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_format.h"
#include "common/core/check.h"
#include "common/core/parallel.h"
#include "common/synth/random.h"

namespace hislam {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTwoPi = 2.0 * kPi;
constexpr double kMinT = 1e-9;

absl::Status FieldError(const char* field, double value, const char* expected) {
  return absl::InvalidArgumentError(
      absl::StrFormat("RenderOptions.%s = %g is invalid: expected %s", field, value, expected));
}

double WrapAngle(double angle) { return angle < 0.0 ? angle + kTwoPi : angle; }

// Separable Gaussian blur of an interleaved 3-channel float image, clamped at the borders.
void GaussianBlur(int width, int height, double sigma, bool parallel, std::vector<float>* image) {
  const int radius = std::max(1, static_cast<int>(std::ceil(3.0 * sigma)));
  std::vector<float> kernel(2 * radius + 1);
  double sum = 0.0;
  for (int k = -radius; k <= radius; ++k)
    sum += kernel[k + radius] = static_cast<float>(std::exp(-0.5 * k * k / (sigma * sigma)));
  for (float& w : kernel) w = static_cast<float>(w / sum);
  std::vector<float> tmp(image->size());
  const auto run = [&](int64_t count, const std::function<void(int64_t, int64_t)>& body) {
    if (parallel) {
      ParallelFor(count, body, 8);
    } else {
      body(0, count);
    }
  };
  const float* src = image->data();
  float* mid = tmp.data();
  run(height, [&](int64_t begin, int64_t end) {
    for (int64_t y = begin; y < end; ++y) {
      const float* row = src + y * width * 3;
      float* out = mid + y * width * 3;
      for (int x = 0; x < width; ++x) {
        float acc[3] = {0.0f, 0.0f, 0.0f};
        for (int k = -radius; k <= radius; ++k) {
          const int xx = std::clamp(x + k, 0, width - 1);
          const float w = kernel[k + radius];
          for (int c = 0; c < 3; ++c) acc[c] += w * row[xx * 3 + c];
        }
        for (int c = 0; c < 3; ++c) out[x * 3 + c] = acc[c];
      }
    }
  });
  float* dst = image->data();
  run(height, [&](int64_t begin, int64_t end) {
    for (int64_t y = begin; y < end; ++y) {
      float* out = dst + y * width * 3;
      for (int x = 0; x < width * 3; ++x) {
        float acc = 0.0f;
        for (int k = -radius; k <= radius; ++k) {
          const int yy = std::clamp(static_cast<int>(y) + k, 0, height - 1);
          acc += kernel[k + radius] * mid[static_cast<size_t>(yy) * width * 3 + x];
        }
        out[x] = acc;
      }
    }
  });
}

}  // namespace

absl::Status RenderOptions::Validate() const {
  if (!(noise_sigma >= 0.0 && noise_sigma <= 100.0))
    return FieldError("noise_sigma", noise_sigma, "in [0, 100]");
  if (!(blur_sigma_px >= 0.0 && blur_sigma_px <= 20.0)) {
    return FieldError("blur_sigma_px", blur_sigma_px, "in [0, 20] pixels");
  }
  if (!(exposure_amplitude >= 0.0 && exposure_amplitude < 1.0)) {
    return FieldError("exposure_amplitude", exposure_amplitude, "in [0, 1)");
  }
  if (!(exposure_period_s > 0.0) || !std::isfinite(exposure_period_s)) {
    return FieldError("exposure_period_s", exposure_period_s, "> 0");
  }
  if (!(brightness > 0.0 && brightness <= 10.0)) return FieldError("brightness", brightness, "in (0, 10]");
  if (!(ambient >= 0.0 && ambient <= 2.0)) return FieldError("ambient", ambient, "in [0, 2]");
  if (!(light_intensity >= 0.0 && light_intensity <= 10.0)) {
    return FieldError("light_intensity", light_intensity, "in [0, 10]");
  }
  if (!(light_falloff_m > 0.0) || !std::isfinite(light_falloff_m)) {
    return FieldError("light_falloff_m", light_falloff_m, "> 0");
  }
  if (ambient + light_intensity <= 0.0)
    return FieldError("ambient", ambient, "ambient + light_intensity > 0");
  return absl::OkStatus();
}

double ExposureGain(const RenderOptions& options, double time_s, double phase) {
  return options.brightness *
         (1.0 + options.exposure_amplitude * std::sin(kTwoPi * time_s / options.exposure_period_s + phase));
}

Raycaster::Raycaster(const Scene& scene, const RenderOptions& options) : scene_(scene), options_(options) {
  const Eigen::Vector3d lo = scene.room.min(), size = scene.room.sizes();
  const double z = scene.room.max().z() - std::min(0.3, 0.2 * size.z());
  lights_[0] = Eigen::Vector3d(lo.x() + 0.3 * size.x(), lo.y() + 0.35 * size.y(), z);
  lights_[1] = Eigen::Vector3d(lo.x() + 0.7 * size.x(), lo.y() + 0.65 * size.y(), z);
}

Raycaster::Prepared Raycaster::Prepare(const Eigen::Vector3d& origin) const {
  Prepared prepared;
  prepared.origin = origin;
  prepared.objects.reserve(scene_.objects.size());
  for (const SceneObject& object : scene_.objects) {
    PreparedObject p;
    p.type = object.type;
    p.first_surface = object.first_surface;
    const Eigen::Vector3d rel = origin - object.center;
    p.cos_yaw = std::cos(object.yaw);
    p.sin_yaw = std::sin(object.yaw);
    p.hx = object.half_extents.x();
    p.hy = object.half_extents.y();
    p.hz = object.half_extents.z();
    if (object.type == ObjectType::kBox) {
      p.ox = p.cos_yaw * rel.x() + p.sin_yaw * rel.y();
      p.oy = -p.sin_yaw * rel.x() + p.cos_yaw * rel.y();
    } else {
      p.ox = rel.x();
      p.oy = rel.y();
    }
    p.oz = rel.z();
    const double r2 = p.hx * p.hx;
    p.c = object.type == ObjectType::kSphere ? rel.squaredNorm() - r2 : p.ox * p.ox + p.oy * p.oy - r2;
    prepared.objects.push_back(p);
  }
  return prepared;
}

bool Raycaster::IntersectPrepared(const Prepared& prepared, const Eigen::Vector3d& d, RayHit* hit) const {
  const Eigen::Vector3d& o = prepared.origin;
  const Eigen::Vector3d& lo = scene_.room.min();
  const Eigen::Vector3d& hi = scene_.room.max();
  double best = std::numeric_limits<double>::infinity();
  int best_surface = -1;
  double best_u = 0.0, best_v = 0.0;
  Eigen::Vector3d best_normal = Eigen::Vector3d::Zero();

  // Room box from inside: the exit through the nearest of the three faces the ray heads for.
  {
    int axis = -1;
    bool positive = false;
    for (int k = 0; k < 3; ++k) {
      if (d[k] == 0.0) continue;
      const double t = ((d[k] > 0.0 ? hi[k] : lo[k]) - o[k]) / d[k];
      if (t > kMinT && t < best) {
        best = t;
        axis = k;
        positive = d[k] > 0.0;
      }
    }
    if (axis >= 0) {
      const Eigen::Vector3d p = o + best * d;
      if (axis == 2) {
        best_surface = positive ? 1 : 0;  // ceiling : floor
        best_u = p.x() - lo.x();
        best_v = p.y() - lo.y();
      } else if (axis == 0) {
        best_surface = positive ? 3 : 2;
        best_u = p.y() - lo.y();
        best_v = p.z() - lo.z();
      } else {
        best_surface = positive ? 5 : 4;
        best_u = p.x() - lo.x();
        best_v = p.z() - lo.z();
      }
      best_normal = Eigen::Vector3d::Zero();
      best_normal[axis] = positive ? -1.0 : 1.0;
    }
  }

  for (const PreparedObject& ob : prepared.objects) {
    switch (ob.type) {
      case ObjectType::kBox: {
        const double l[3] = {ob.cos_yaw * d.x() + ob.sin_yaw * d.y(),
                             -ob.sin_yaw * d.x() + ob.cos_yaw * d.y(), d.z()};
        const double lo_[3] = {ob.ox, ob.oy, ob.oz};
        const double h[3] = {ob.hx, ob.hy, ob.hz};
        double t_near = -std::numeric_limits<double>::infinity();
        double t_far = std::numeric_limits<double>::infinity();
        int axis = 0;
        for (int k = 0; k < 3; ++k) {
          const double inv = 1.0 / l[k];  // +-inf for axis-parallel rays: the slab test still works
          double t1 = (-h[k] - lo_[k]) * inv, t2 = (h[k] - lo_[k]) * inv;
          if (t1 > t2) std::swap(t1, t2);
          if (t1 > t_near) {
            t_near = t1;
            axis = k;
          }
          t_far = std::min(t_far, t2);
        }
        if (t_near <= t_far && t_near > kMinT && t_near < best) {
          best = t_near;
          const int sign = l[axis] > 0.0 ? -1 : 1;  // the face turned towards the ray
          best_surface = ob.first_surface + 2 * axis + (sign > 0 ? 1 : 0);
          const int i = axis == 0 ? 1 : 0, j = axis == 2 ? 1 : 2;
          best_u = lo_[i] + t_near * l[i] + h[i];
          best_v = lo_[j] + t_near * l[j] + h[j];
          if (axis == 0) {
            best_normal = Eigen::Vector3d(sign * ob.cos_yaw, sign * ob.sin_yaw, 0.0);
          } else if (axis == 1) {
            best_normal = Eigen::Vector3d(-sign * ob.sin_yaw, sign * ob.cos_yaw, 0.0);
          } else {
            best_normal = Eigen::Vector3d(0.0, 0.0, sign);
          }
        }
        break;
      }
      case ObjectType::kCylinder: {
        const double r = ob.hx;
        // Side: entering root of |o_xy + t d_xy|^2 = r^2, written as c / q to avoid cancellation.
        const double a = d.x() * d.x() + d.y() * d.y();
        const double b = ob.ox * d.x() + ob.oy * d.y();
        if (ob.c > 0.0 && b < 0.0 && a > 0.0) {
          const double disc = b * b - a * ob.c;
          if (disc >= 0.0) {
            const double t = ob.c / (-b + std::sqrt(disc));
            const double z = ob.oz + t * d.z();
            if (t > kMinT && t < best && std::abs(z) <= ob.hz) {
              best = t;
              const double x = ob.ox + t * d.x(), y = ob.oy + t * d.y();
              best_surface = ob.first_surface;
              best_u = WrapAngle(std::atan2(y, x)) * r;
              best_v = z + ob.hz;
              best_normal = Eigen::Vector3d(x / r, y / r, 0.0);
            }
          }
        }
        // Caps: the one facing the ray origin.
        const bool above = ob.oz > ob.hz;
        if ((above && d.z() < 0.0) || (ob.oz < -ob.hz && d.z() > 0.0)) {
          const double t = ((above ? ob.hz : -ob.hz) - ob.oz) / d.z();
          const double x = ob.ox + t * d.x(), y = ob.oy + t * d.y();
          if (t > kMinT && t < best && x * x + y * y <= r * r) {
            best = t;
            best_surface = ob.first_surface + (above ? 1 : 2);
            best_u = x + r;
            best_v = y + r;
            best_normal = Eigen::Vector3d(0.0, 0.0, above ? 1.0 : -1.0);
          }
        }
        break;
      }
      case ObjectType::kSphere: {
        const double b = ob.ox * d.x() + ob.oy * d.y() + ob.oz * d.z();
        if (b >= 0.0 || ob.c <= 0.0) break;
        const double a = d.squaredNorm();
        const double disc = b * b - a * ob.c;
        if (disc < 0.0) break;
        const double t = ob.c / (-b + std::sqrt(disc));
        if (t > kMinT && t < best) {
          best = t;
          const double r = ob.hx;
          const Eigen::Vector3d q(ob.ox + t * d.x(), ob.oy + t * d.y(), ob.oz + t * d.z());
          best_surface = ob.first_surface;
          best_u = WrapAngle(std::atan2(q.y(), q.x())) * r;
          best_v = (std::asin(std::clamp(q.z() / r, -1.0, 1.0)) + 0.5 * kPi) * r;
          best_normal = q / r;
        }
        break;
      }
    }
  }
  if (best_surface < 0) return false;
  hit->t = best;
  hit->surface = best_surface;
  hit->u = best_u;
  hit->v = best_v;
  hit->normal = best_normal;
  return true;
}

bool Raycaster::Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                          RayHit* hit) const {
  return IntersectPrepared(Prepare(origin), direction, hit);
}

Eigen::Vector3f Raycaster::Shade(const Eigen::Vector3d& point, const RayHit& hit, float footprint_m) const {
  const Surface& surface = scene_.surfaces[hit.surface];
  const float u = static_cast<float>(hit.u), v = static_cast<float>(hit.v);
  const Eigen::Vector3f albedo =
      options_.mip_mapping ? surface.texture.Sample(u, v, footprint_m) : surface.texture.SampleLevel(0, u, v);
  double light = options_.ambient;
  for (const Eigen::Vector3d& position : lights_) {
    const Eigen::Vector3d to_light = position - point;
    const double distance_sq = to_light.squaredNorm();
    const double cosine = hit.normal.dot(to_light) / std::sqrt(distance_sq);
    if (cosine <= 0.0) continue;
    const double falloff_sq = options_.light_falloff_m * options_.light_falloff_m;
    light += options_.light_intensity * cosine / (1.0 + distance_sq / falloff_sq);
  }
  return albedo * static_cast<float>(light);
}

void Raycaster::Render(const CameraCalibration& calibration, const Se3d& world_from_camera, double gain,
                       uint64_t noise_key, bool parallel, RgbImage* rgb, DepthImage* depth) const {
  HISLAM_CHECK(rgb != nullptr && depth != nullptr);
  HISLAM_CHECK(calibration.width > 0 && calibration.height > 0);
  HISLAM_CHECK_MSG(calibration.distortion.IsZero(), "the ray caster renders undistorted pinhole images");
  const int width = calibration.width, height = calibration.height;
  if (rgb->width != width || rgb->height != height) *rgb = RgbImage(width, height);
  if (depth->width != width || depth->height != height) *depth = DepthImage(width, height);
  const PinholeIntrinsics& k = calibration.intrinsics;
  const Eigen::Matrix3d rotation = world_from_camera.rotation().Matrix();
  const Prepared prepared = Prepare(world_from_camera.translation());
  // d(x, y) = R (x - cx) / fx + R (y - cy) / fy + R e_z: the camera-frame z of d is 1, so t is the depth.
  const Eigen::Vector3d step_x = rotation.col(0) / k.fx;
  const Eigen::Vector3d step_y = rotation.col(1) / k.fy;
  const Eigen::Vector3d corner = rotation.col(2) - k.cx * step_x - k.cy * step_y;
  const float inv_fx = static_cast<float>(1.0 / k.fx);
  std::vector<float> color(static_cast<size_t>(width) * height * 3);
  const auto run = [&](int64_t count, const std::function<void(int64_t, int64_t)>& body, int64_t chunk) {
    if (parallel) {
      ParallelFor(count, body, chunk);
    } else {
      body(0, count);
    }
  };

  run(
      height,
      [&](int64_t begin, int64_t end) {
        RayHit hit;
        for (int64_t y = begin; y < end; ++y) {
          const Eigen::Vector3d row = corner + static_cast<double>(y) * step_y;
          float* out = color.data() + y * width * 3;
          float* z = depth->meters.data() + y * width;
          for (int x = 0; x < width; ++x) {
            const Eigen::Vector3d d = row + static_cast<double>(x) * step_x;
            if (!IntersectPrepared(prepared, d, &hit)) {
              z[x] = 0.0f;
              out[3 * x] = out[3 * x + 1] = out[3 * x + 2] = 0.0f;
              continue;
            }
            z[x] = static_cast<float>(hit.t);
            const Eigen::Vector3d point = prepared.origin + hit.t * d;
            // Pixel footprint on the surface: depth / f, stretched by the obliquity (geometric mean of both
            // axes).
            const double cosine = std::max(std::abs(hit.normal.dot(d)) / d.norm(), 0.05);
            const float footprint =
                static_cast<float>(hit.t) * inv_fx / static_cast<float>(std::sqrt(cosine));
            const Eigen::Vector3f c = Shade(point, hit, footprint) * static_cast<float>(gain);
            out[3 * x] = c.x();
            out[3 * x + 1] = c.y();
            out[3 * x + 2] = c.z();
          }
        }
      },
      4);

  if (options_.blur_sigma_px > 0.0) GaussianBlur(width, height, options_.blur_sigma_px, parallel, &color);

  const bool noisy = options_.noise_sigma > 0.0;
  const float sigma = static_cast<float>(options_.noise_sigma);
  const uint64_t key = Mix64(noise_key);
  run(
      height,
      [&](int64_t begin, int64_t end) {
        for (int64_t y = begin; y < end; ++y) {
          const float* in = color.data() + y * width * 3;
          uint8_t* out = rgb->pixels.data() + y * width * 3;
          for (int i = 0; i < width * 3; ++i) {
            float value = in[i] * 255.0f;
            if (noisy) {
              const uint64_t index = static_cast<uint64_t>(y * width * 3 + i);
              value += sigma * static_cast<float>(HashToNormal(key ^ (index * 0x9E3779B97F4A7C15ull)));
            }
            out[i] = static_cast<uint8_t>(std::lround(std::clamp(value, 0.0f, 255.0f)));
          }
        }
      },
      8);
}

}  // namespace hislam
