#include "common/meshing/mesh_culling.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "absl/strings/str_cat.h"
#include "common/core/check.h"
#include "common/core/parallel.h"
#include "common/core/status_macros.h"

namespace hislam {
namespace {

// One keyframe's projection in float (mesh vertices are float; sub-millimetre at room scale).
struct Projector {
  Eigen::Matrix3f rotation;  // camera_from_world
  Eigen::Vector3f translation;
  float fx = 0, fy = 0, cx = 0, cy = 0;
  float u_end = 0, v_end = 0;  // width - 0.5, height - 0.5
  const float* depth = nullptr;
  int depth_width = 0, depth_height = 0;
  float dfx = 0, dfy = 0, dcx = 0, dcy = 0;  // intrinsics at the depth map's resolution
};

// Is `point` observed by keyframe `kf` (see the header for the tests)?
inline bool Observes(const Projector& kf, const Eigen::Vector3f& point, float near, float far, float margin,
                     bool keep_where_depth_invalid) {
  const Eigen::Vector3f p = kf.rotation * point + kf.translation;
  const float z = p.z();
  if (!(z >= near && z <= far)) return false;
  const float x = p.x() / z;
  const float y = p.y() / z;
  const float u = kf.fx * x + kf.cx;
  const float v = kf.fy * y + kf.cy;
  if (!(u >= -0.5f && u < kf.u_end && v >= -0.5f && v < kf.v_end)) return false;
  if (kf.depth == nullptr) return true;
  // Nearest depth pixel; the clamp only catches rounding at the image border.
  const int du = std::clamp(static_cast<int>(std::floor(kf.dfx * x + kf.dcx + 0.5f)), 0, kf.depth_width - 1);
  const int dv = std::clamp(static_cast<int>(std::floor(kf.dfy * y + kf.dcy + 0.5f)), 0, kf.depth_height - 1);
  const float observed = kf.depth[static_cast<size_t>(dv) * kf.depth_width + du];
  if (!(observed > 0.0f) || !std::isfinite(observed)) return keep_where_depth_invalid;
  return z <= observed + margin;
}

absl::StatusOr<std::vector<Projector>> MakeProjectors(const std::vector<CullingKeyframe>& keyframes,
                                                      const CameraCalibration& calibration) {
  RETURN_IF_ERROR(calibration.Validate());
  if (!calibration.distortion.IsZero()) {
    return absl::InvalidArgumentError(
        "mesh culling: calibration.distortion must be zero (keyframes are undistorted images)");
  }
  std::vector<Projector> projectors;
  projectors.reserve(keyframes.size());
  for (size_t i = 0; i < keyframes.size(); ++i) {
    const CullingKeyframe& keyframe = keyframes[i];
    const Eigen::Matrix4d world_from_camera = keyframe.world_from_camera.Matrix();
    if (!world_from_camera.allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("mesh culling: keyframe ", i, " has a non-finite pose"));
    }
    const Se3d camera_from_world = keyframe.world_from_camera.Inverse();
    Projector p;
    p.rotation = camera_from_world.rotation().Matrix().cast<float>();
    p.translation = camera_from_world.translation().cast<float>();
    const PinholeIntrinsics& k = calibration.intrinsics;
    p.fx = static_cast<float>(k.fx);
    p.fy = static_cast<float>(k.fy);
    p.cx = static_cast<float>(k.cx);
    p.cy = static_cast<float>(k.cy);
    p.u_end = static_cast<float>(calibration.width - 0.5);
    p.v_end = static_cast<float>(calibration.height - 0.5);
    if (keyframe.depth != nullptr) {
      const DepthImage& depth = *keyframe.depth;
      if (depth.width <= 0 || depth.height <= 0 ||
          depth.meters.size() != static_cast<size_t>(depth.width) * depth.height) {
        return absl::InvalidArgumentError(absl::StrCat("mesh culling: keyframe ", i, " has a ", depth.width,
                                                       "x", depth.height, " depth map with ",
                                                       depth.meters.size(), " pixels"));
      }
      const PinholeIntrinsics scaled =
          ScaleIntrinsics(k, static_cast<double>(depth.width) / calibration.width,
                          static_cast<double>(depth.height) / calibration.height);
      p.depth = depth.meters.data();
      p.depth_width = depth.width;
      p.depth_height = depth.height;
      p.dfx = static_cast<float>(scaled.fx);
      p.dfy = static_cast<float>(scaled.fy);
      p.dcx = static_cast<float>(scaled.cx);
      p.dcy = static_cast<float>(scaled.cy);
    }
    projectors.push_back(p);
  }
  return projectors;
}

}  // namespace

absl::Status MeshCullingOptions::Validate() const {
  if (!std::isfinite(near_m) || near_m < 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("MeshCullingOptions.near_m must be finite and >= 0, got ", near_m));
  }
  if (!(far_m > near_m)) {
    return absl::InvalidArgumentError(
        absl::StrCat("MeshCullingOptions.far_m must be > near_m (", near_m, "), got ", far_m));
  }
  if (!std::isfinite(depth_margin_m) || depth_margin_m < 0.0) {
    return absl::InvalidArgumentError(
        absl::StrCat("MeshCullingOptions.depth_margin_m must be finite and >= 0, got ", depth_margin_m));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<uint8_t>> ComputePointVisibility(const std::vector<Eigen::Vector3f>& points,
                                                            const std::vector<CullingKeyframe>& keyframes,
                                                            const CameraCalibration& calibration,
                                                            const MeshCullingOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(const std::vector<Projector> projectors, MakeProjectors(keyframes, calibration));
  std::vector<uint8_t> visible(points.size(), 0);
  if (projectors.empty()) return visible;
  const float near = std::max(static_cast<float>(options.near_m), static_cast<float>(kMinProjectionDepth));
  const float far = static_cast<float>(options.far_m);
  const float margin = static_cast<float>(options.depth_margin_m);
  const int num_keyframes = static_cast<int>(projectors.size());
  ParallelFor(
      static_cast<int64_t>(points.size()),
      [&](int64_t begin, int64_t end) {
        // Neighbouring vertices are mostly seen by the same keyframe: try the last one that saw a point
        // first, so that a visible point usually costs one projection.
        int last = 0;
        for (int64_t i = begin; i < end; ++i) {
          for (int n = 0; n < num_keyframes; ++n) {
            const int kf = (last + n) % num_keyframes;
            if (Observes(projectors[kf], points[i], near, far, margin, options.keep_where_depth_invalid)) {
              visible[i] = 1;
              last = kf;
              break;
            }
          }
        }
      },
      1024);
  return visible;
}

TriangleMesh KeepFaces(const TriangleMesh& mesh, const std::vector<uint8_t>& keep_face) {
  HISLAM_CHECK(keep_face.size() == mesh.faces.size());
  const int num_vertices = static_cast<int>(mesh.vertices.size());
  std::vector<int> remap(mesh.vertices.size(), -1);
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    if (!keep_face[f]) continue;
    for (int k = 0; k < 3; ++k) {
      HISLAM_CHECK(mesh.faces[f][k] >= 0 && mesh.faces[f][k] < num_vertices);
      remap[mesh.faces[f][k]] = 0;
    }
  }
  TriangleMesh out;
  const bool colors = mesh.HasColors();
  const bool normals = mesh.HasNormals();
  for (int v = 0; v < num_vertices; ++v) {
    if (remap[v] < 0) continue;
    remap[v] = static_cast<int>(out.vertices.size());
    out.vertices.push_back(mesh.vertices[v]);
    if (colors) out.colors.push_back(mesh.colors[v]);
    if (normals) out.normals.push_back(mesh.normals[v]);
  }
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    if (!keep_face[f]) continue;
    const Eigen::Vector3i& face = mesh.faces[f];
    out.faces.emplace_back(remap[face[0]], remap[face[1]], remap[face[2]]);
  }
  return out;
}

absl::StatusOr<TriangleMesh> CullMesh(const TriangleMesh& mesh, const std::vector<CullingKeyframe>& keyframes,
                                      const CameraCalibration& calibration, const MeshCullingOptions& options,
                                      MeshCullingSummary* summary) {
  const int64_t num_vertices = static_cast<int64_t>(mesh.vertices.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      if (mesh.faces[f][k] < 0 || mesh.faces[f][k] >= num_vertices) {
        return absl::InvalidArgumentError(absl::StrCat("mesh culling: face ", f, " references vertex ",
                                                       mesh.faces[f][k], " of ", num_vertices));
      }
    }
  }
  std::vector<uint8_t> keep(mesh.faces.size(), 0);
  if (options.face_rule == FaceCullingRule::kCentroid) {
    std::vector<Eigen::Vector3f> centroids(mesh.faces.size());
    for (size_t f = 0; f < mesh.faces.size(); ++f) {
      const Eigen::Vector3i& face = mesh.faces[f];
      centroids[f] = (mesh.vertices[face[0]] + mesh.vertices[face[1]] + mesh.vertices[face[2]]) / 3.0f;
    }
    ASSIGN_OR_RETURN(keep, ComputePointVisibility(centroids, keyframes, calibration, options));
  } else {
    ASSIGN_OR_RETURN(const std::vector<uint8_t> visible,
                     ComputePointVisibility(mesh.vertices, keyframes, calibration, options));
    const bool all = options.face_rule == FaceCullingRule::kAllVertices;
    for (size_t f = 0; f < mesh.faces.size(); ++f) {
      const Eigen::Vector3i& face = mesh.faces[f];
      const int seen = visible[face[0]] + visible[face[1]] + visible[face[2]];
      keep[f] = all ? seen == 3 : seen > 0;
    }
  }
  TriangleMesh out = KeepFaces(mesh, keep);
  if (summary != nullptr) {
    summary->input_vertices = num_vertices;
    summary->input_faces = static_cast<int64_t>(mesh.faces.size());
    summary->kept_vertices = static_cast<int64_t>(out.vertices.size());
    summary->kept_faces = static_cast<int64_t>(out.faces.size());
  }
  return out;
}

}  // namespace hislam
