// Calibrations shared by the camera tests.
#pragma once

#include "common/camera/pinhole_camera.h"

namespace hislam::testing {

// TUM RGB-D fr1 (freiburg1), the strongest distortion among the datasets we read.
inline CameraCalibration TumFr1Calibration() {
  CameraCalibration calibration;
  calibration.width = 640;
  calibration.height = 480;
  calibration.intrinsics = {517.3, 516.5, 318.6, 255.3};
  calibration.distortion = {0.2624, -0.9531, -0.0054, 0.0026, 1.1633};
  return calibration;
}

// Replica renders (iMAP / NICE-SLAM), undistorted.
inline CameraCalibration ReplicaCalibration() {
  CameraCalibration calibration;
  calibration.width = 1200;
  calibration.height = 680;
  calibration.intrinsics = {600.0, 600.0, 599.5, 339.5};
  return calibration;
}

}  // namespace hislam::testing
