// Pinhole intrinsics with optional radial-tangential (Brown-Conrady / OpenCV "plumb bob") distortion.
#pragma once

#include <string>

#include <Eigen/Core>

#include "absl/status/status.h"

namespace hislam {

struct PinholeIntrinsics {
  double fx = 0.0;  // focal length in pixels
  double fy = 0.0;
  double cx = 0.0;  // principal point in pixels (pixel centres at integer coordinates)
  double cy = 0.0;

  Eigen::Matrix3d K() const {
    Eigen::Matrix3d k;
    k << fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0;
    return k;
  }
};

// x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2), y likewise (OpenCV's order k1 k2 p1 p2 k3).
struct RadialTangentialDistortion {
  double k1 = 0.0, k2 = 0.0, p1 = 0.0, p2 = 0.0, k3 = 0.0;
  bool IsZero() const { return k1 == 0.0 && k2 == 0.0 && p1 == 0.0 && p2 == 0.0 && k3 == 0.0; }
};

struct CameraCalibration {
  int width = 0;   // image size in pixels
  int height = 0;
  PinholeIntrinsics intrinsics;
  RadialTangentialDistortion distortion;

  // OK when the size is positive and every parameter is finite with positive focal lengths.
  absl::Status Validate() const;
};

}  // namespace hislam
