// A smooth closed camera path around a synthetic room.
//
// Conventions: world z points up, the floor is z = 0. Camera frame as in OpenCV: x right, y down, z forward;
// poses are world_from_camera. With zero pitch and roll the camera's y axis is world -z.
//
// The path is a periodic function of a phase theta in [0, 2 pi num_loops): an ellipse around the room centre
// whose radius is modulated by a few random Fourier harmonics, plus a slow variation with the period of the
// whole sequence (so successive loops differ slightly but the end meets the start). Height, yaw, pitch and
// roll are smooth periodic functions of theta as well, so positions and orientations are C-infinity and close
// exactly. Frames are spaced uniformly in arc length (exact inversion of the arc-length integral), i.e.
// constant speed.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geometry/se3.h"
#include "common/io/trajectory.h"

namespace hislam {

struct CameraPathOptions {
  int num_loops = 1;                 // loops around the room; the last frame is one step before the start
  double fps = 30.0;                 // frame rate (Hz), gives the timestamps
  double speed_mps = 0.0;            // camera speed (m/s); 0: the frame count sets the speed
  double radius_fraction = 0.5;      // ellipse semi-axes as a fraction of the room's half-extents
  double shape_variation = 0.06;     // relative amplitude of the random radial harmonics (2nd, 3rd)
  double loop_variation_m = 0.1;     // amplitude (m) of the offset that differs between successive loops
  double height_m = 1.4;             // mean camera height above the floor (m)
  double height_variation_m = 0.15;  // amplitude (m) of the smooth height oscillation
  double look_inward = 0.75;  // heading mix: 1 looks at the room's centre axis, 0 along the path tangent
  double pitch_deg = -12.0;   // mean pitch (degrees), negative looks down
  double pitch_amplitude_deg = 5.0;  // amplitude of the pitch oscillation (degrees)
  double roll_amplitude_deg = 3.0;   // amplitude of the roll oscillation (degrees)
  double yaw_amplitude_deg = 8.0;    // amplitude of the extra yaw oscillation on top of the heading (degrees)
  int rotation_cycles_per_loop = 2;  // oscillations of yaw / pitch / roll per loop (rotation speed); integer
  double room_clearance_m = 0.4;     // minimum distance from the path to walls, floor and ceiling (m)

  absl::Status Validate() const;
};

class CameraPath {
 public:
  // Fails when the options are invalid or the path would come closer than room_clearance_m to the room's
  // walls.
  static absl::StatusOr<CameraPath> Create(const CameraPathOptions& options, const Eigen::AlignedBox3d& room,
                                           uint64_t seed);

  const CameraPathOptions& options() const { return options_; }
  double length_m() const { return length_; }            // all loops together
  double phase_period() const { return phase_period_; }  // 2 pi num_loops

  // Camera position and pose at phase theta (radians, periodic with phase_period()).
  Eigen::Vector3d PositionAtPhase(double theta) const;
  Se3d PoseAtPhase(double theta) const;
  // Phase at arc length s (metres, wrapped into [0, length_m())).
  double PhaseAtArcLength(double s) const;
  Se3d PoseAtArcLength(double s) const { return PoseAtPhase(PhaseAtArcLength(s)); }

  // Frame count that gives `speed_mps` at the path's frame rate (at least 2).
  int FramesForSpeed(double speed_mps) const;
  // num_frames poses spaced uniformly in arc length over all loops, timestamps i / fps.
  Trajectory FrameTrajectory(int num_frames) const;
  // Points along the whole path at most `spacing_m` apart (for clearance checks).
  std::vector<Eigen::Vector3d> SamplePositions(double spacing_m) const;

 private:
  CameraPath() = default;
  Eigen::Vector3d VelocityAtPhase(double theta) const;  // d position / d theta
  double RadialScale(double theta, double* derivative) const;
  double Height(double theta, double* derivative) const;
  double ArcLengthBetween(double theta0, double theta1) const;

  CameraPathOptions options_;
  Eigen::Vector2d center_ = Eigen::Vector2d::Zero();
  double semi_axis_x_ = 1.0, semi_axis_y_ = 1.0;
  double floor_z_ = 0.0;
  double harmonic_amplitude_[2] = {0.0, 0.0};  // radial harmonics k = 2, 3
  double harmonic_phase_[2] = {0.0, 0.0};
  double loop_phase_ = 0.0, loop_height_phase_ = 0.0, height_phase_ = 0.0;
  double yaw_phase_ = 0.0, pitch_phase_ = 0.0, roll_phase_ = 0.0;
  double phase_period_ = 0.0;
  double length_ = 0.0;
  std::vector<double> knot_arc_;  // arc length at knot k = k * phase_period / (knot_arc_.size() - 1)
};

}  // namespace hislam
