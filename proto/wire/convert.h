// Conversions between the core types (common/) and the hislam.v1 wire messages.
//
// ToProto never loses information except where the caller asks for lossy image encoding (JPEG) or quantised
// depth (UINT16 / PNG16); Frame::source (a local file path) is not sent. FromProto is the trust boundary:
// it validates everything a peer could get wrong (array sizes, non-finite numbers, quaternion norm, scale,
// intrinsics, image byte counts and decoded sizes) and returns InvalidArgument with a message naming the
// field, e.g. "KeyframeState(id=4).inverse_depth: 3000 bytes, expected 3072 ...". Quaternions within 1e-3 of
// unit norm are renormalised. ToProto returns an error only where the core value is itself inconsistent
// (array sizes that do not match the declared image size) or an encoder fails.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/backend/global_update.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"
#include "common/geometry/se3.h"
#include "common/geometry/sim3.h"
#include "common/io/frame.h"
#include "common/io/trajectory.h"
#include "common/tracking/keyframe_state.h"
#include "hislam/v1/camera.pb.h"
#include "hislam/v1/events.pb.h"
#include "hislam/v1/frame.pb.h"
#include "hislam/v1/geometry.pb.h"
#include "hislam/v1/keyframe.pb.h"

namespace hislam::wire {

// Largest accepted image / depth side in pixels: bounds the memory a malformed message can make us allocate.
inline constexpr int kMaxImageSide = 1 << 15;
// Accepted deviation of a quaternion's norm from 1 before it is renormalised.
inline constexpr double kQuaternionNormTolerance = 1e-3;
// Accepted deviation of a normal prior's length from 1 (network outputs are normalised in float32).
inline constexpr double kNormalLengthTolerance = 1e-2;

struct ImageEncodeOptions {
  // RAW_RGB8 (default) is exact and costs no CPU, for processes on one host; JPEG is about 10x smaller for
  // client streams; PNG is exact and about 2x smaller than raw.
  v1::ImageFormat format = v1::IMAGE_FORMAT_RAW_RGB8;
  int jpeg_quality = 95;  // [1, 100], JPEG only

  absl::Status Validate() const;
};

struct DepthEncodeOptions {
  // FLOAT32 (default) is exact; UINT16 and PNG16 round to 1 / units_per_meter metres and store depths that
  // overflow 16 bits (or are not positive and finite) as 0 = invalid, as depth PNG files do.
  v1::DepthFormat format = v1::DEPTH_FORMAT_FLOAT32;
  double units_per_meter = 5000.0;  // UINT16 / PNG16: 0.2 mm steps, up to 13.1 m (TUM's convention)

  absl::Status Validate() const;
};

struct FrameEncodeOptions {
  ImageEncodeOptions image;
  DepthEncodeOptions depth;
};

// ---- Geometry ------------------------------------------------------------------------------------------
v1::Vector3 ToProto(const Eigen::Vector3d& vector);
absl::StatusOr<Eigen::Vector3d> FromProto(const v1::Vector3& vector);  // finite components
v1::Quaternion ToProto(const Eigen::Quaterniond& quaternion);
absl::StatusOr<Eigen::Quaterniond> FromProto(const v1::Quaternion& quaternion);  // normalised

v1::Se3 ToProto(const Se3d& pose);
absl::StatusOr<Se3d> FromProto(const v1::Se3& pose);
v1::Sim3 ToProto(const Sim3d& pose);
absl::StatusOr<Sim3d> FromProto(const v1::Sim3& pose);  // scale finite and > 0

v1::StampedPose ToProto(const StampedPose& pose);
absl::StatusOr<StampedPose> FromProto(const v1::StampedPose& pose);
v1::Trajectory ToProto(const Trajectory& trajectory);
absl::StatusOr<Trajectory> FromProto(const v1::Trajectory& trajectory);

// ---- Camera
// ------------------------------------------------------------------------------------------------
v1::CameraCalibration ToProto(const CameraCalibration& calibration);
absl::StatusOr<CameraCalibration> FromProto(
    const v1::CameraCalibration& calibration);  // CameraCalibration::Validate

// ---- Images and frames ---------------------------------------------------------------------------------
absl::StatusOr<v1::EncodedImage> ToProto(const RgbImage& image, const ImageEncodeOptions& options = {});
// Decodes JPEG / PNG (the format field must match the bytes) and checks the size against width / height.
absl::StatusOr<RgbImage> FromProto(const v1::EncodedImage& image);

absl::StatusOr<v1::EncodedDepth> ToProto(const DepthImage& depth, const DepthEncodeOptions& options = {});
absl::StatusOr<DepthImage> FromProto(const v1::EncodedDepth& depth);  // depths finite and >= 0

absl::StatusOr<v1::Frame> ToProto(const Frame& frame, const FrameEncodeOptions& options = {});
absl::StatusOr<Frame> FromProto(const v1::Frame& frame);  // Frame::source is set to "<wire>"

// ---- Keyframes and backend events ----------------------------------------------------------------------
// The keyframe image is encoded with `image_options` (raw by default); the float arrays are sent exactly.
absl::StatusOr<v1::KeyframeState> ToProto(const KeyframeState& keyframe,
                                          const ImageEncodeOptions& image_options = {});
// Checks depth_width * 8 == calibration.width (likewise heights), every array's size, finite values,
// inverse depth, variance and depth prior >= 0, normals of unit length (or zero), and the image size.
absl::StatusOr<KeyframeState> FromProto(const v1::KeyframeState& keyframe);
// A prior alignment (KeyframeState.prior_alignment): empty or G * G + 1 finite values, G in [1, 8].
absl::Status CheckPriorAlignment(const google::protobuf::RepeatedField<float>& alignment,
                                 const std::string& field);

v1::GlobalUpdate ToProto(const GlobalUpdate& update);
// version > previous_version, unique keyframe ids, depth_scale finite and > 0.
absl::StatusOr<GlobalUpdate> FromProto(const v1::GlobalUpdate& update);

}  // namespace hislam::wire
