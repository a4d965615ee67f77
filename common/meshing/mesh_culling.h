// Removing the faces of a reconstructed mesh that no keyframe observed.
//
// HI-SLAM evaluates its meshes (Sec. IV-B, Replica table) after discarding faces outside the region the
// keyframes saw, following NICE-SLAM: the paper speaks of a convex hull of the keyframe poses and rendered
// depth maps. This implementation tests each keyframe's frustum and depth map directly (no hull), which
// keeps the observed region without the hull's convex fill-in. A point counts as observed when, for at
// least one keyframe,
//   - it projects inside the image (pixel centres at integers, so u in [-0.5, width - 0.5)), undistorted
//     pinhole model,
//   - its depth z along the optical axis lies in [near_m, far_m], and
//   - when the keyframe has a depth map: z <= observed depth at that pixel + depth_margin_m, i.e. it is not
//     hidden behind the observed surface. Points in front of the surface (free space) stay observed: a
//     floater in front of a wall is a reconstruction error the metrics should see.
// A face is kept according to MeshCullingOptions::face_rule (by default when all three vertices are
// observed, as NICE-SLAM's evaluation does). Vertices no kept face references are removed.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera/pinhole_camera.h"
#include "common/core/image.h"
#include "common/geometry/se3.h"
#include "common/io/mesh.h"

namespace hislam {

struct CullingKeyframe {
  Se3d world_from_camera;
  // Optional observed depth (metres along z, 0 = invalid), not owned; must outlive the call. Any resolution:
  // the calibration's intrinsics are scaled by (depth width / calibration width, depth height / calibration
  // height) to look it up (nearest pixel).
  const DepthImage* depth = nullptr;
};

enum class FaceCullingRule {
  kAllVertices,  // keep a face when all three vertices are observed (NICE-SLAM's evaluation)
  kAnyVertex,    // keep a face when at least one vertex is observed
  kCentroid,     // keep a face when its centroid is observed
};

struct MeshCullingOptions {
  double near_m = 0.01;          // nearest depth along the optical axis that counts as seen, m; >= 0
  double far_m = 10.0;           // farthest depth, m; > near_m
  double depth_margin_m = 0.05;  // tolerance behind the observed depth, m; >= 0 (the protocol's 5 cm)
  // Where a keyframe's depth map has no valid value (0 or non-finite) at the projected pixel: true keeps the
  // frustum test's verdict, false (default) means that keyframe did not observe the point.
  bool keep_where_depth_invalid = false;
  FaceCullingRule face_rule = FaceCullingRule::kAllVertices;

  absl::Status Validate() const;
};

struct MeshCullingSummary {
  int64_t input_vertices = 0;
  int64_t input_faces = 0;
  int64_t kept_vertices = 0;
  int64_t kept_faces = 0;
};

// 1 for each point observed by at least one keyframe, else 0. Errors: invalid calibration (non-zero
// distortion included: keyframes are undistorted), options, non-finite poses, or depth maps whose pixel
// count does not match their size.
absl::StatusOr<std::vector<uint8_t>> ComputePointVisibility(const std::vector<Eigen::Vector3f>& points,
                                                            const std::vector<CullingKeyframe>& keyframes,
                                                            const CameraCalibration& calibration,
                                                            const MeshCullingOptions& options = {});

// The faces of `mesh` observed by the keyframes (see above), with unreferenced vertices removed; colours and
// normals follow their vertices. Errors as ComputePointVisibility, and face indices out of range.
absl::StatusOr<TriangleMesh> CullMesh(const TriangleMesh& mesh, const std::vector<CullingKeyframe>& keyframes,
                                      const CameraCalibration& calibration,
                                      const MeshCullingOptions& options = {},
                                      MeshCullingSummary* summary = nullptr);

// The faces with keep_face[f] != 0 and the vertices they reference (in their original order). keep_face
// must have one entry per face and face indices must be valid (programmer errors otherwise).
TriangleMesh KeepFaces(const TriangleMesh& mesh, const std::vector<uint8_t>& keep_face);

}  // namespace hislam
