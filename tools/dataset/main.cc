// hislam_dataset: reads any supported dataset through the common reader interface and exports what it holds
// in the project's own formats, so that a dataset can be checked before it is tracked:
//   trajectory.txt   ground-truth world-from-camera poses (TUM format) as the reader parsed them;
//   depth_cloud.ply  ground-truth depth back-projected with the ground-truth poses (voxel-downsampled),
//                    which `hislam_eval mesh` can score against a ground-truth mesh;
//   info.json        format, size, intrinsics, counts.
// It prints one machine-readable line `dataset_frames <n> with_depth <n> with_pose <n> seconds <t>`.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <filesystem>
#include <string>
#include <unordered_map>

#include <CLI/CLI.hpp>

#include "absl/strings/str_format.h"
#include "common/camera/distortion.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/timer.h"
#include "common/datasets/dataset_factory.h"
#include "common/io/ply_io.h"
#include "common/io/trajectory_io.h"

namespace hislam {
namespace {

struct VoxelKeyHash {
  size_t operator()(const Eigen::Vector3i& key) const {
    return (static_cast<size_t>(key.x()) * 73856093u) ^ (static_cast<size_t>(key.y()) * 19349663u) ^
           (static_cast<size_t>(key.z()) * 83492791u);
  }
};
struct VoxelKeyEqual {
  bool operator()(const Eigen::Vector3i& a, const Eigen::Vector3i& b) const { return a == b; }
};

// Running mean of the points and colours that fall into one voxel.
struct VoxelAccumulator {
  Eigen::Vector3d position_sum = Eigen::Vector3d::Zero();
  Eigen::Vector3d color_sum = Eigen::Vector3d::Zero();
  int count = 0;
};

struct ExportOptions {
  int frame_stride = 10;       // fuse every n-th frame's depth
  int pixel_stride = 2;        // and every n-th pixel in x and y
  double voxel_size_m = 0.01;  // one output point per voxel
};

int Run(const std::string& dataset, const std::string& format, const std::string& calib,
        const std::string& out_dir, int64_t max_frames, const ExportOptions& options) {
  Timer timer;
  DatasetOptions dataset_options;
  dataset_options.calibration_path = calib;
  dataset_options.max_frames = max_frames;
  auto reader_or = CreateDatasetReader(format, dataset, dataset_options);
  if (!reader_or.ok()) {
    std::fprintf(stderr, "hislam_dataset: %s\n", reader_or.status().ToString().c_str());
    return 1;
  }
  DatasetReader& reader = **reader_or;
  std::printf("%s\n", reader.Describe().c_str());
  const CameraCalibration& calibration = reader.calibration();

  // Undistorted normalised coordinates of the sampled pixels, computed once (the calibration is fixed).
  const int width = calibration.width, height = calibration.height;
  std::vector<Eigen::Vector2d> rays;
  std::vector<Eigen::Vector2i> ray_pixels;
  for (int y = 0; y < height; y += options.pixel_stride) {
    for (int x = 0; x < width; x += options.pixel_stride) {
      const Eigen::Vector2d normalized = PixelToNormalized(Eigen::Vector2d(x, y), calibration.intrinsics);
      if (calibration.distortion.IsZero()) {
        rays.push_back(normalized);
      } else {
        const UndistortResult undistorted = Undistort(normalized, calibration.distortion);
        if (!undistorted.converged) continue;
        rays.push_back(undistorted.undistorted);
      }
      ray_pixels.emplace_back(x, y);
    }
  }

  Trajectory trajectory;
  std::unordered_map<Eigen::Vector3i, VoxelAccumulator, VoxelKeyHash, VoxelKeyEqual> voxels;
  int64_t frames = 0, with_depth = 0, with_pose = 0;
  while (true) {
    auto next = reader.Next();
    if (!next.ok()) {
      std::fprintf(stderr, "hislam_dataset: %s\n", next.status().ToString().c_str());
      return 1;
    }
    if (!next->has_value()) break;
    const Frame& frame = **next;
    ++frames;
    if (frame.depth) ++with_depth;
    if (!frame.world_from_camera) continue;
    ++with_pose;
    trajectory.push_back({frame.timestamp_ns, *frame.world_from_camera});
    if (!frame.depth || frame.index % options.frame_stride != 0) continue;
    const Se3d& world_from_camera = *frame.world_from_camera;
    for (size_t r = 0; r < rays.size(); ++r) {
      const Eigen::Vector2i& pixel = ray_pixels[r];
      const float depth = frame.depth->at(pixel.x(), pixel.y());
      if (!(depth > 0.0f) || !std::isfinite(depth)) continue;
      const Eigen::Vector3d point_in_camera(rays[r].x() * depth, rays[r].y() * depth, depth);
      const Eigen::Vector3d point_in_world = world_from_camera * point_in_camera;
      const Eigen::Vector3i key = (point_in_world / options.voxel_size_m).array().floor().cast<int>();
      VoxelAccumulator& voxel = voxels[key];
      voxel.position_sum += point_in_world;
      const uint8_t* rgb = frame.rgb.at(pixel.x(), pixel.y());
      voxel.color_sum += Eigen::Vector3d(rgb[0], rgb[1], rgb[2]);
      ++voxel.count;
    }
  }

  std::filesystem::create_directories(out_dir);
  if (!trajectory.empty()) {
    const absl::Status status = WriteTumTrajectory(out_dir + "/trajectory.txt", trajectory);
    if (!status.ok()) {
      std::fprintf(stderr, "hislam_dataset: %s\n", status.ToString().c_str());
      return 1;
    }
  }
  if (!voxels.empty()) {
    PointCloud cloud;
    cloud.vertices.reserve(voxels.size());
    cloud.colors.reserve(voxels.size());
    for (const auto& [key, voxel] : voxels) {
      cloud.vertices.push_back((voxel.position_sum / voxel.count).cast<float>());
      cloud.colors.push_back((voxel.color_sum / voxel.count).array().round().cast<uint8_t>());
    }
    const absl::Status status = WritePly(out_dir + "/depth_cloud.ply", cloud);
    if (!status.ok()) {
      std::fprintf(stderr, "hislam_dataset: %s\n", status.ToString().c_str());
      return 1;
    }
  }
  const PinholeIntrinsics& k = calibration.intrinsics;
  std::ofstream info(out_dir + "/info.json");
  info << absl::StrFormat(
      "{\"dataset\": \"%s\", \"width\": %d, \"height\": %d, \"fx\": %.6f, \"fy\": %.6f, \"cx\": %.6f, "
      "\"cy\": %.6f, \"frames\": %d, \"with_depth\": %d, \"with_pose\": %d, \"cloud_points\": %d}\n",
      dataset, width, height, k.fx, k.fy, k.cx, k.cy, frames, with_depth, with_pose, voxels.size());
  std::printf("dataset_frames %lld with_depth %lld with_pose %lld cloud_points %zu seconds %.3f\n",
              static_cast<long long>(frames), static_cast<long long>(with_depth),
              static_cast<long long>(with_pose), voxels.size(), timer.ElapsedSeconds());
  if (frames == 0) {
    std::fprintf(stderr, "hislam_dataset: the dataset yielded no frames\n");
    return 1;
  }
  return 0;
}

}  // namespace
}  // namespace hislam

int main(int argc, char** argv) {
  CLI::App app{"Reads a dataset and exports its ground truth (trajectory, fused depth cloud) for checking"};
  std::string dataset, format = "auto", calib, out_dir;
  int64_t max_frames = -1;
  hislam::ExportOptions options;
  app.add_option("--dataset", dataset, "dataset folder or video file")->required();
  app.add_option("--format", format, "auto|tum|replica|scannet|folder|video")->capture_default_str();
  app.add_option("--calib", calib, "calib.txt overriding the dataset's intrinsics");
  app.add_option("--out", out_dir, "output folder")->required();
  app.add_option("--max-frames", max_frames, "stop after this many frames (-1: all)")->capture_default_str();
  app.add_option("--frame-stride", options.frame_stride, "fuse every n-th frame's depth")
      ->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--pixel-stride", options.pixel_stride, "sample every n-th pixel")
      ->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--voxel", options.voxel_size_m, "voxel size of the fused cloud in metres")
      ->check(CLI::PositiveNumber)->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  return hislam::Run(dataset, format, calib, out_dir, max_frames, options);
}
