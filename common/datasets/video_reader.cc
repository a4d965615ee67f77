#include "common/datasets/video_reader.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <optional>
#include <string_view>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/status_macros.h"
#include "common/datasets/dataset_files.h"

namespace hislam {
namespace {

constexpr absl::string_view kCameraPrefix = "camera:";

class VideoReader final : public DatasetReader {
 public:
  VideoReader(std::string path, DatasetOptions options)
      : path_(std::move(path)), options_(std::move(options)) {}

  absl::Status Open(const CalibrationLine& intrinsics, std::string calibration_source);

  const CameraCalibration& calibration() const override { return calibration_; }
  std::optional<int64_t> NumFrames() const override { return num_frames_; }
  absl::StatusOr<std::optional<Frame>> Next() override;
  std::string Describe() const override;

 private:
  // Decodes the next frame of the stream into RGB with its timestamp; nullopt at the end of the stream.
  absl::StatusOr<std::optional<Frame>> Decode();
  absl::StatusOr<std::optional<Frame>> NextImpl();

  std::string path_;
  DatasetOptions options_;
  std::string calibration_source_;
  cv::VideoCapture capture_;
  CameraCalibration calibration_;
  std::optional<int64_t> num_frames_;
  double fps_ = 30.0;
  bool container_fps_ = false;
  int64_t stream_position_ = 0;  // index of the next frame in the stream
  int64_t yielded_ = 0;
  std::optional<int64_t> last_timestamp_ns_;
  std::optional<Frame> first_frame_;  // decoded by Open for the image size
  bool ended_ = false;
};

absl::Status VideoReader::Open(const CalibrationLine& intrinsics, std::string calibration_source) {
  calibration_source_ = std::move(calibration_source);
  int camera_index = -1;
  if (absl::StartsWith(path_, kCameraPrefix) &&
      !absl::SimpleAtoi(absl::string_view(path_).substr(kCameraPrefix.size()), &camera_index)) {
    return absl::InvalidArgumentError(absl::StrCat(path_, ": expected camera:<index>"));
  }
  const bool opened =
      camera_index >= 0 ? capture_.open(camera_index, cv::CAP_ANY) : capture_.open(path_, cv::CAP_ANY);
  if (!opened || !capture_.isOpened()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path_, ": OpenCV cannot open the video (unsupported container or codec?)"));
  }
  const double fps = capture_.get(cv::CAP_PROP_FPS);
  if (std::isfinite(fps) && fps > 0.0) {
    fps_ = fps;
    container_fps_ = true;
  } else {
    fps_ = options_.fps;
  }
  const double count = capture_.get(cv::CAP_PROP_FRAME_COUNT);
  ASSIGN_OR_RETURN(first_frame_, Decode());
  if (!first_frame_.has_value())
    return absl::InvalidArgumentError(absl::StrCat(path_, ": video has no frames"));
  ASSIGN_OR_RETURN(calibration_, intrinsics.WithImageSize(first_frame_->rgb.width, first_frame_->rgb.height));
  if (std::isfinite(count) && count > 0.0) {
    const int64_t n = static_cast<int64_t>(std::llround(count));
    int64_t selected = (n + options_.stride - 1) / options_.stride;
    if (options_.max_frames >= 0) selected = std::min(selected, options_.max_frames);
    num_frames_ = selected;
  }
  return absl::OkStatus();
}

absl::StatusOr<std::optional<Frame>> VideoReader::Decode() {
  cv::Mat bgr;
  if (!capture_.read(bgr) || bgr.empty()) {
    ended_ = true;
    return std::optional<Frame>();
  }
  const int64_t index = stream_position_++;
  const std::string source = absl::StrCat(path_, "#", index);
  if (bgr.depth() != CV_8U || (bgr.channels() != 3 && bgr.channels() != 1 && bgr.channels() != 4)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: decoded frame has %d channels of depth code %d, expected 8-bit", source,
                        bgr.channels(), bgr.depth()));
  }
  cv::Mat rgb;
  const int conversion = bgr.channels() == 3   ? cv::COLOR_BGR2RGB
                         : bgr.channels() == 4 ? cv::COLOR_BGRA2RGB
                                               : cv::COLOR_GRAY2RGB;
  cv::cvtColor(bgr, rgb, conversion);
  if (!rgb.isContinuous()) rgb = rgb.clone();

  Frame frame;
  frame.index = index;
  frame.source = source;
  frame.rgb = RgbImage(rgb.cols, rgb.rows);
  std::memcpy(frame.rgb.pixels.data(), rgb.data, frame.rgb.pixels.size());

  // The container's time for the frame just decoded; index / fps where it has none or goes backwards.
  const double msec = capture_.get(cv::CAP_PROP_POS_MSEC);
  std::optional<int64_t> timestamp;
  if (std::isfinite(msec) && msec >= 0.0) timestamp = std::llround(msec * 1e6);
  if (!timestamp.has_value() || (last_timestamp_ns_.has_value() && *timestamp <= *last_timestamp_ns_)) {
    timestamp = TimestampFromIndex(index, fps_);
    if (last_timestamp_ns_.has_value() && *timestamp <= *last_timestamp_ns_)
      timestamp = *last_timestamp_ns_ + 1;
  }
  frame.timestamp_ns = *timestamp;
  last_timestamp_ns_ = timestamp;
  return std::optional<Frame>(std::move(frame));
}

absl::StatusOr<std::optional<Frame>> VideoReader::NextImpl() {
  if (ended_ && !first_frame_.has_value()) return std::optional<Frame>();
  if (options_.max_frames >= 0 && yielded_ >= options_.max_frames) return std::optional<Frame>();
  std::optional<Frame> frame;
  if (first_frame_.has_value()) {
    frame = std::move(first_frame_);
    first_frame_.reset();
  } else {
    // Skip stride - 1 frames without decoding them; grab() still advances the container's clock.
    for (int skip = 1; skip < options_.stride; ++skip) {
      if (!capture_.grab()) {
        ended_ = true;
        return std::optional<Frame>();
      }
      ++stream_position_;
    }
    ASSIGN_OR_RETURN(frame, Decode());
    if (!frame.has_value()) return frame;
  }
  ++yielded_;
  if (frame->rgb.width != calibration_.width || frame->rgb.height != calibration_.height) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: frame is %dx%d but the video started at %dx%d",
                                                      frame->source, frame->rgb.width, frame->rgb.height,
                                                      calibration_.width, calibration_.height));
  }
  return frame;
}

absl::StatusOr<std::optional<Frame>> VideoReader::Next() {
  // OpenCV reports some decoder failures by throwing; they are bad input, not programmer errors.
  try {
    return NextImpl();
  } catch (const cv::Exception& e) {
    return absl::DataLossError(absl::StrCat(path_, "#", stream_position_, ": OpenCV error: ", e.what()));
  }
}

std::string VideoReader::Describe() const {
  return absl::StrFormat("video %s: %s frames, %s (intrinsics from %s), %g fps%s, stride %d", path_,
                         num_frames_.has_value() ? absl::StrCat(*num_frames_) : std::string("unknown"),
                         DescribeCalibration(calibration_), calibration_source_, fps_,
                         container_fps_ ? "" : " (assumed)", options_.stride);
}

}  // namespace

absl::StatusOr<std::unique_ptr<DatasetReader>> OpenVideoDataset(const std::string& path,
                                                                const DatasetOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  if (absl::StartsWith(path, kCameraPrefix)) {
    // A live camera: no folder to look for calib.txt in, and no end (NumFrames unknown).
    if (options.calibration_path.empty()) {
      return absl::InvalidArgumentError(path + ": a camera needs a calibration file (--calib)");
    }
    ASSIGN_OR_RETURN(std::optional<CalibrationLine> calibration, ResolveCalibration(options, ""));
    auto reader = std::make_unique<VideoReader>(path, options);
    try {
      RETURN_IF_ERROR(reader->Open(*calibration, options.calibration_path));
    } catch (const cv::Exception& e) {
      return absl::DataLossError(absl::StrCat(path, ": OpenCV error: ", e.what()));
    }
    return std::unique_ptr<DatasetReader>(std::move(reader));
  }
  RETURN_IF_ERROR(RequireFile(path, "video file"));
  std::string folder = std::filesystem::path(path).parent_path().string();
  if (folder.empty()) folder = ".";
  const std::string calib_path = JoinPath(folder, "calib.txt");
  ASSIGN_OR_RETURN(std::optional<CalibrationLine> calibration, ResolveCalibration(options, calib_path));
  if (!calibration.has_value()) {
    return absl::NotFoundError(
        absl::StrCat(path, ": no calibration for the video: no ", calib_path,
                     "; pass a calibration file `fx fy cx cy [k1 k2 p1 p2 [k3]]` (--calib)"));
  }
  auto reader = std::make_unique<VideoReader>(path, options);
  try {
    RETURN_IF_ERROR(
        reader->Open(*calibration, options.calibration_path.empty() ? calib_path : options.calibration_path));
  } catch (const cv::Exception& e) {
    return absl::DataLossError(absl::StrCat(path, ": OpenCV error: ", e.what()));
  }
  return std::unique_ptr<DatasetReader>(std::move(reader));
}

}  // namespace hislam
