#include "common/synth/camera_path.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/synth/random.h"

namespace hislam {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;
constexpr int kKnotsPerLoop = 1024;
constexpr uint64_t kPathStream = 2;

bool IsFinite(double x) { return std::isfinite(x); }

absl::Status RangeError(const char* field, double value, const char* expected) {
  return absl::InvalidArgumentError(
      absl::StrFormat("CameraPathOptions.%s = %g is invalid: expected %s", field, value, expected));
}

// 5-point Gauss-Legendre nodes and weights on [-1, 1]: exact to rounding for the smooth speed over a knot
// interval.
constexpr double kGaussNodes[5] = {-0.9061798459386640, -0.5384693101056831, 0.0, 0.5384693101056831,
                                   0.9061798459386640};
constexpr double kGaussWeights[5] = {0.2369268850561891, 0.4786286704993665, 0.5688888888888889,
                                     0.4786286704993665, 0.2369268850561891};

}  // namespace

absl::Status CameraPathOptions::Validate() const {
  if (num_loops < 1 || num_loops > 1000) return RangeError("num_loops", num_loops, "an integer in [1, 1000]");
  if (!IsFinite(fps) || fps <= 0.0) return RangeError("fps", fps, "> 0");
  if (!IsFinite(speed_mps) || speed_mps < 0.0)
    return RangeError("speed_mps", speed_mps, ">= 0 (0 = from frames)");
  if (!IsFinite(radius_fraction) || radius_fraction <= 0.0 || radius_fraction >= 0.95) {
    return RangeError("radius_fraction", radius_fraction, "in (0, 0.95)");
  }
  if (!IsFinite(shape_variation) || shape_variation < 0.0 || shape_variation > 0.3) {
    return RangeError("shape_variation", shape_variation, "in [0, 0.3]");
  }
  if (!IsFinite(loop_variation_m) || loop_variation_m < 0.0) {
    return RangeError("loop_variation_m", loop_variation_m, ">= 0");
  }
  if (!IsFinite(height_m) || height_m <= 0.0) return RangeError("height_m", height_m, "> 0");
  if (!IsFinite(height_variation_m) || height_variation_m < 0.0) {
    return RangeError("height_variation_m", height_variation_m, ">= 0");
  }
  if (!IsFinite(look_inward) || look_inward < 0.0 || look_inward > 1.0) {
    return RangeError("look_inward", look_inward, "in [0, 1]");
  }
  if (!IsFinite(pitch_amplitude_deg) || pitch_amplitude_deg < 0.0 || pitch_amplitude_deg > 45.0) {
    return RangeError("pitch_amplitude_deg", pitch_amplitude_deg, "in [0, 45]");
  }
  if (!IsFinite(pitch_deg) || std::abs(pitch_deg) + pitch_amplitude_deg >= 80.0) {
    return RangeError("pitch_deg", pitch_deg,
                      "|pitch_deg| + pitch_amplitude_deg < 80 (no looking straight up/down)");
  }
  if (!IsFinite(roll_amplitude_deg) || roll_amplitude_deg < 0.0 || roll_amplitude_deg > 45.0) {
    return RangeError("roll_amplitude_deg", roll_amplitude_deg, "in [0, 45]");
  }
  if (!IsFinite(yaw_amplitude_deg) || yaw_amplitude_deg < 0.0 || yaw_amplitude_deg > 90.0) {
    return RangeError("yaw_amplitude_deg", yaw_amplitude_deg, "in [0, 90]");
  }
  if (rotation_cycles_per_loop < 0 || rotation_cycles_per_loop > 50) {
    return RangeError("rotation_cycles_per_loop", rotation_cycles_per_loop, "an integer in [0, 50]");
  }
  if (!IsFinite(room_clearance_m) || room_clearance_m < 0.0) {
    return RangeError("room_clearance_m", room_clearance_m, ">= 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<CameraPath> CameraPath::Create(const CameraPathOptions& options,
                                              const Eigen::AlignedBox3d& room, uint64_t seed) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  if (room.isEmpty() || !room.min().allFinite() || !room.max().allFinite()) {
    return absl::InvalidArgumentError("CameraPath: the room box is empty or not finite");
  }
  CameraPath path;
  path.options_ = options;
  const Eigen::Vector3d size = room.sizes();
  path.center_ = room.center().head<2>();
  path.semi_axis_x_ = 0.5 * options.radius_fraction * size.x();
  path.semi_axis_y_ = 0.5 * options.radius_fraction * size.y();
  path.floor_z_ = room.min().z();
  const double mean_radius = 0.5 * (path.semi_axis_x_ + path.semi_axis_y_);
  if (2.0 * options.shape_variation + options.loop_variation_m / mean_radius >= 0.9) {
    return absl::InvalidArgumentError(
        absl::StrFormat("CameraPathOptions: shape_variation (%g) and loop_variation_m (%g m) are too large "
                        "for a path radius of "
                        "%.2f m (the loop would pass through its own centre)",
                        options.shape_variation, options.loop_variation_m, mean_radius));
  }

  Random random(StreamSeed(seed, kPathStream));
  for (int k = 0; k < 2; ++k) {
    path.harmonic_amplitude_[k] = options.shape_variation * random.Uniform(-1.0, 1.0);
    path.harmonic_phase_[k] = random.Uniform(0.0, 2.0 * kPi);
  }
  path.loop_phase_ = random.Uniform(0.0, 2.0 * kPi);
  path.loop_height_phase_ = random.Uniform(0.0, 2.0 * kPi);
  path.height_phase_ = random.Uniform(0.0, 2.0 * kPi);
  path.yaw_phase_ = random.Uniform(0.0, 2.0 * kPi);
  path.pitch_phase_ = random.Uniform(0.0, 2.0 * kPi);
  path.roll_phase_ = random.Uniform(0.0, 2.0 * kPi);
  path.phase_period_ = 2.0 * kPi * options.num_loops;

  const int knots = kKnotsPerLoop * options.num_loops;
  path.knot_arc_.assign(knots + 1, 0.0);
  const double step = path.phase_period_ / knots;
  for (int k = 0; k < knots; ++k) {
    path.knot_arc_[k + 1] = path.knot_arc_[k] + path.ArcLengthBetween(k * step, (k + 1) * step);
  }
  path.length_ = path.knot_arc_.back();
  if (!(path.length_ > 0.0)) return absl::InternalError("CameraPath: degenerate path of zero length");

  // Clearance to the room's six surfaces, checked every centimetre along the path.
  const Eigen::Vector3d inner_min = room.min().array() + options.room_clearance_m;
  const Eigen::Vector3d inner_max = room.max().array() - options.room_clearance_m;
  for (const Eigen::Vector3d& p : path.SamplePositions(0.01)) {
    if ((p.array() < inner_min.array()).any() || (p.array() > inner_max.array()).any()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "CameraPath: the path reaches (%.3f, %.3f, %.3f), closer than room_clearance_m = %g m to the room "
          "[%.2f, %.2f] x [%.2f, %.2f] x [%.2f, %.2f]; reduce radius_fraction, height_m or "
          "height_variation_m",
          p.x(), p.y(), p.z(), options.room_clearance_m, room.min().x(), room.max().x(), room.min().y(),
          room.max().y(), room.min().z(), room.max().z()));
    }
  }
  return path;
}

double CameraPath::RadialScale(double theta, double* derivative) const {
  const double loops = options_.num_loops;
  const double mean_radius = 0.5 * (semi_axis_x_ + semi_axis_y_);
  const double loop_amplitude = options_.loop_variation_m / mean_radius;
  double s = 1.0 + loop_amplitude * std::sin(theta / loops + loop_phase_);
  double ds = loop_amplitude / loops * std::cos(theta / loops + loop_phase_);
  for (int k = 0; k < 2; ++k) {
    const double order = k + 2;
    s += harmonic_amplitude_[k] * std::cos(order * theta + harmonic_phase_[k]);
    ds -= order * harmonic_amplitude_[k] * std::sin(order * theta + harmonic_phase_[k]);
  }
  if (derivative) *derivative = ds;
  return s;
}

double CameraPath::Height(double theta, double* derivative) const {
  const double loops = options_.num_loops;
  const double hv = options_.height_variation_m;
  const double lv = 0.5 * options_.loop_variation_m;
  if (derivative) {
    *derivative = 2.0 * hv * std::cos(2.0 * theta + height_phase_) -
                  lv / loops * std::sin(theta / loops + loop_height_phase_);
  }
  return floor_z_ + options_.height_m + hv * std::sin(2.0 * theta + height_phase_) +
         lv * std::cos(theta / loops + loop_height_phase_);
}

Eigen::Vector3d CameraPath::PositionAtPhase(double theta) const {
  const double s = RadialScale(theta, nullptr);
  return Eigen::Vector3d(center_.x() + s * semi_axis_x_ * std::cos(theta),
                         center_.y() + s * semi_axis_y_ * std::sin(theta), Height(theta, nullptr));
}

Eigen::Vector3d CameraPath::VelocityAtPhase(double theta) const {
  double ds = 0.0, dz = 0.0;
  const double s = RadialScale(theta, &ds);
  Height(theta, &dz);
  const double c = std::cos(theta), sn = std::sin(theta);
  return Eigen::Vector3d(semi_axis_x_ * (ds * c - s * sn), semi_axis_y_ * (ds * sn + s * c), dz);
}

Se3d CameraPath::PoseAtPhase(double theta) const {
  const Eigen::Vector3d position = PositionAtPhase(theta);
  const Eigen::Vector3d velocity = VelocityAtPhase(theta);
  Eigen::Vector2d inward = center_ - position.head<2>();
  Eigen::Vector2d tangent = velocity.head<2>();
  inward = inward.norm() > 1e-9 ? Eigen::Vector2d(inward.normalized()) : Eigen::Vector2d(1.0, 0.0);
  tangent = tangent.norm() > 1e-12 ? Eigen::Vector2d(tangent.normalized()) : inward;
  Eigen::Vector2d heading = options_.look_inward * inward + (1.0 - options_.look_inward) * tangent;
  heading = heading.norm() > 1e-9 ? Eigen::Vector2d(heading.normalized()) : inward;

  const int cycles = options_.rotation_cycles_per_loop;
  double yaw = 0.0, pitch = options_.pitch_deg * kDegToRad, roll = 0.0;
  if (cycles > 0) {
    yaw = options_.yaw_amplitude_deg * kDegToRad * std::sin(cycles * theta + yaw_phase_);
    pitch += options_.pitch_amplitude_deg * kDegToRad * std::sin(cycles * theta + pitch_phase_);
    roll = options_.roll_amplitude_deg * kDegToRad * std::sin(cycles * theta + roll_phase_);
  }
  const double cy = std::cos(yaw), sy = std::sin(yaw);
  heading = Eigen::Vector2d(cy * heading.x() - sy * heading.y(), sy * heading.x() + cy * heading.y());
  const Eigen::Vector3d forward(std::cos(pitch) * heading.x(), std::cos(pitch) * heading.y(),
                                std::sin(pitch));
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  Eigen::Matrix3d world_from_level;
  world_from_level.col(0) = right;
  world_from_level.col(1) = down;
  world_from_level.col(2) = forward;
  // Roll turns the image about the optical axis.
  const Eigen::Matrix3d roll_rotation = Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return Se3d(So3d::FromMatrix(world_from_level * roll_rotation), position);
}

double CameraPath::ArcLengthBetween(double theta0, double theta1) const {
  const double half = 0.5 * (theta1 - theta0), mid = 0.5 * (theta1 + theta0);
  double sum = 0.0;
  for (int k = 0; k < 5; ++k) sum += kGaussWeights[k] * VelocityAtPhase(mid + half * kGaussNodes[k]).norm();
  return half * sum;
}

double CameraPath::PhaseAtArcLength(double s) const {
  s = std::fmod(s, length_);
  if (s < 0.0) s += length_;
  const int knots = static_cast<int>(knot_arc_.size()) - 1;
  const double step = phase_period_ / knots;
  int k = static_cast<int>(std::upper_bound(knot_arc_.begin(), knot_arc_.end(), s) - knot_arc_.begin()) - 1;
  k = std::clamp(k, 0, knots - 1);
  const double theta_k = k * step;
  double theta = theta_k + (s - knot_arc_[k]) / std::max(VelocityAtPhase(theta_k).norm(), 1e-12);
  // Newton on S(theta) - s with S' = |velocity|; converges to rounding in a few steps inside one knot
  // interval.
  for (int iteration = 0; iteration < 5; ++iteration) {
    const double residual = knot_arc_[k] + ArcLengthBetween(theta_k, theta) - s;
    theta -= residual / std::max(VelocityAtPhase(theta).norm(), 1e-12);
  }
  return theta;
}

int CameraPath::FramesForSpeed(double speed_mps) const {
  const double step = speed_mps / options_.fps;
  if (!(step > 0.0)) return 2;
  return std::max(2, static_cast<int>(std::lround(length_ / step)));
}

Trajectory CameraPath::FrameTrajectory(int num_frames) const {
  Trajectory trajectory;
  trajectory.reserve(std::max(0, num_frames));
  for (int i = 0; i < num_frames; ++i) {
    StampedPose pose;
    pose.timestamp_ns = std::llround(static_cast<double>(i) * 1e9 / options_.fps);
    pose.world_from_camera = PoseAtArcLength(length_ * static_cast<double>(i) / num_frames);
    trajectory.push_back(pose);
  }
  return trajectory;
}

std::vector<Eigen::Vector3d> CameraPath::SamplePositions(double spacing_m) const {
  const int n = std::max(8, static_cast<int>(std::ceil(length_ / std::max(spacing_m, 1e-4))));
  std::vector<Eigen::Vector3d> points;
  points.reserve(n);
  for (int i = 0; i < n; ++i) points.push_back(PositionAtPhase(PhaseAtArcLength(length_ * i / n)));
  return points;
}

}  // namespace hislam
