#include "common/synth/writer.h"

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/core/parallel.h"
#include "common/core/status_macros.h"
#include "common/core/timer.h"
#include "common/io/image_codec.h"
#include "common/io/ply_io.h"
#include "common/io/trajectory_io.h"

namespace hislam {
namespace {

absl::Status WriteText(const std::string& path, const std::string& text) {
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) return absl::PermissionDeniedError(absl::StrCat("cannot open ", path, " for writing"));
  file << text;
  file.close();
  if (!file) return absl::DataLossError(absl::StrCat("failed to write ", path));
  return absl::OkStatus();
}

std::string ReplicaTrajectoryText(const Trajectory& trajectory) {
  std::string text;
  for (const StampedPose& pose : trajectory) {
    const Eigen::Matrix4d m = pose.world_from_camera.Matrix();
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c)
        absl::StrAppendFormat(&text, (r == 0 && c == 0) ? "%.12g" : " %.12g", m(r, c));
    }
    text += "\n";
  }
  return text;
}

}  // namespace

std::string ReplicaRgbPath(const std::string& out_dir, int index) {
  return absl::StrFormat("%s/results/frame%06d.jpg", out_dir, index);
}

std::string ReplicaDepthPath(const std::string& out_dir, int index) {
  return absl::StrFormat("%s/results/depth%06d.png", out_dir, index);
}

absl::Status WriteSequence(const SyntheticSequence& sequence, const std::string& out_dir,
                           SynthSummary* summary) {
  Timer timer;
  std::error_code error;
  std::filesystem::create_directories(std::filesystem::path(out_dir) / "results", error);
  if (error) {
    return absl::PermissionDeniedError(
        absl::StrCat("cannot create ", out_dir, "/results: ", error.message()));
  }
  const int n = sequence.num_frames();
  // A longer sequence left in out_dir would leave stale frames beside the new traj.txt; refuse rather than
  // delete.
  if (std::filesystem::exists(ReplicaRgbPath(out_dir, n), error)) {
    return absl::FailedPreconditionError(absl::StrCat(out_dir, " already holds a longer sequence (",
                                                      ReplicaRgbPath(out_dir, n),
                                                      " exists); use an empty directory"));
  }
  const int quality = sequence.options().jpeg_quality;
  std::mutex mutex;
  absl::Status first_error;
  std::atomic<bool> failed{false};
  // One frame per worker: rendering and encoding both run in parallel, and results do not depend on the
  // order.
  ParallelFor(n, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end && !failed.load(); ++i) {
      absl::Status status;
      absl::StatusOr<SynthFrame> frame = sequence.RenderFrame(static_cast<int>(i), /*parallel=*/false);
      if (!frame.ok()) {
        status = frame.status();
      } else {
        status = WriteRgb(ReplicaRgbPath(out_dir, static_cast<int>(i)), frame->rgb, quality);
        if (status.ok()) {
          status = WriteDepthPng(ReplicaDepthPath(out_dir, static_cast<int>(i)), frame->depth,
                                 kReplicaDepthUnitsPerMeter);
        }
      }
      if (!status.ok()) {
        std::lock_guard<std::mutex> lock(mutex);
        if (first_error.ok()) first_error = status;
        failed = true;
      }
    }
  });
  RETURN_IF_ERROR(first_error);
  const double frames_seconds = timer.ElapsedSeconds();

  RETURN_IF_ERROR(WriteText(out_dir + "/traj.txt", ReplicaTrajectoryText(sequence.trajectory())));
  RETURN_IF_ERROR(WriteTumTrajectory(out_dir + "/groundtruth.txt", sequence.trajectory()));
  const PinholeIntrinsics& k = sequence.calibration().intrinsics;
  RETURN_IF_ERROR(WriteText(out_dir + "/calib.txt",
                            absl::StrFormat("%.10g %.10g %.10g %.10g\n", k.fx, k.fy, k.cx, k.cy)));
  RETURN_IF_ERROR(WritePly(out_dir + "/mesh.ply", sequence.GroundTruthMesh()));

  const Scene& scene = sequence.scene();
  int textureless = 0;
  for (const Surface& surface : scene.surfaces) textureless += surface.textureless;
  const std::vector<std::pair<std::string, std::string>> effective = {
      {"fx", absl::StrFormat("%.10g", k.fx)},
      {"fy", absl::StrFormat("%.10g", k.fy)},
      {"cx", absl::StrFormat("%.10g", k.cx)},
      {"cy", absl::StrFormat("%.10g", k.cy)},
      {"room_size", absl::StrFormat("[%.4f, %.4f, %.4f]", scene.room.sizes().x(), scene.room.sizes().y(),
                                    scene.room.sizes().z())},
      {"num_boxes", absl::StrCat(scene.CountObjects(ObjectType::kBox))},
      {"num_cylinders", absl::StrCat(scene.CountObjects(ObjectType::kCylinder))},
      {"num_spheres", absl::StrCat(scene.CountObjects(ObjectType::kSphere))},
      {"textureless_objects", absl::StrCat(scene.CountTexturelessObjects())},
      {"textureless_room_surfaces", absl::StrCat(scene.CountTexturelessRoomSurfaces())},
      {"path_length_m", absl::StrFormat("%.4f", sequence.path().length_m())},
      {"speed_mps", absl::StrFormat("%.4f", sequence.speed_mps())},
      {"frame_spacing_m", absl::StrFormat("%.5f", sequence.frame_spacing_m())},
      {"depth_units_per_meter", "6553.5"},
  };
  RETURN_IF_ERROR(WriteText(out_dir + "/scene.yaml", SynthOptionsToYaml(sequence.options(), effective)));

  if (summary != nullptr) {
    summary->num_frames = n;
    summary->width = sequence.calibration().width;
    summary->height = sequence.calibration().height;
    summary->num_objects = static_cast<int>(scene.objects.size());
    summary->num_textureless_surfaces = textureless;
    summary->path_length_m = sequence.path().length_m();
    summary->speed_mps = sequence.speed_mps();
    summary->frames_seconds = frames_seconds;
    summary->total_seconds = timer.ElapsedSeconds();
    summary->frames_per_second = summary->total_seconds > 0.0 ? n / summary->total_seconds : 0.0;
    summary->out_dir = out_dir;
  }
  return absl::OkStatus();
}

absl::Status GenerateSequence(const SynthOptions& options, const std::string& out_dir,
                              SynthSummary* summary) {
  Timer timer;
  ASSIGN_OR_RETURN(std::unique_ptr<SyntheticSequence> sequence, SyntheticSequence::Create(options));
  const double scene_seconds = timer.ElapsedSeconds();
  SynthSummary local;
  RETURN_IF_ERROR(WriteSequence(*sequence, out_dir, &local));
  local.scene_seconds = scene_seconds;
  local.total_seconds = timer.ElapsedSeconds();
  local.frames_per_second = local.total_seconds > 0.0 ? local.num_frames / local.total_seconds : 0.0;
  if (summary != nullptr) *summary = local;
  return absl::OkStatus();
}

}  // namespace hislam
