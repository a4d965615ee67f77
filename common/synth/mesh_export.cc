#include "common/synth/mesh_export.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"

namespace hislam {
namespace {

constexpr double kPi = 3.14159265358979323846;

Color3u8 ToColor(const Eigen::Vector3f& c) {
  const auto q = [](float x) {
    return static_cast<uint8_t>(std::lround(std::clamp(x, 0.0f, 1.0f) * 255.0f));
  };
  return Color3u8(q(c.x()), q(c.y()), q(c.z()));
}

class MeshBuilder {
 public:
  explicit MeshBuilder(TriangleMesh* mesh) : mesh_(mesh) {}

  int AddVertex(const Surface& surface, double u, double v) {
    mesh_->vertices.push_back(surface.Point(u, v).cast<float>());
    mesh_->normals.push_back(surface.Normal(u, v).cast<float>());
    mesh_->colors.push_back(
        ToColor(surface.texture.SampleLevel(0, static_cast<float>(u), static_cast<float>(v))));
    return static_cast<int>(mesh_->vertices.size()) - 1;
  }

  // Adds a triangle, flipping it if needed so that it is counter-clockwise seen from the visible side.
  void AddTriangle(int a, int b, int c) {
    const Eigen::Vector3f& pa = mesh_->vertices[a];
    const Eigen::Vector3f face_normal = (mesh_->vertices[b] - pa).cross(mesh_->vertices[c] - pa);
    if (face_normal.squaredNorm() < 1e-24f) return;  // degenerate (sphere poles)
    const Eigen::Vector3f vertex_normal = mesh_->normals[a] + mesh_->normals[b] + mesh_->normals[c];
    if (face_normal.dot(vertex_normal) < 0.0f) std::swap(b, c);
    mesh_->faces.emplace_back(a, b, c);
  }

  // A (nu + 1) x (nv + 1) vertex grid over [u0, u1] x [v0, v1]; with wrap_u the last column reuses the first.
  void AddGrid(const Surface& surface, double u0, double u1, int nu, double v0, double v1, int nv,
               bool wrap_u) {
    const int columns = wrap_u ? nu : nu + 1;
    const int first = static_cast<int>(mesh_->vertices.size());
    for (int j = 0; j <= nv; ++j) {
      const double v = v0 + (v1 - v0) * j / nv;
      for (int i = 0; i < columns; ++i) AddVertex(surface, u0 + (u1 - u0) * i / nu, v);
    }
    const auto index = [&](int i, int j) { return first + j * columns + (wrap_u ? i % nu : i); };
    for (int j = 0; j < nv; ++j) {
      for (int i = 0; i < nu; ++i) {
        AddTriangle(index(i, j), index(i + 1, j), index(i + 1, j + 1));
        AddTriangle(index(i, j), index(i + 1, j + 1), index(i, j + 1));
      }
    }
  }

 private:
  TriangleMesh* mesh_;
};

// Segments around a circle of radius r so that the chord's sagitta r (1 - cos(pi / n)) stays below max_error.
int CircleSegments(double radius, double max_error, double max_edge) {
  const double ratio = std::clamp(1.0 - max_error / radius, -1.0, 1.0);
  const int by_error = static_cast<int>(std::ceil(kPi / std::acos(ratio)));
  const int by_edge = static_cast<int>(std::ceil(2.0 * kPi * radius / max_edge));
  return std::max({8, by_error, by_edge});
}

void ExportSurface(const Surface& surface, const MeshExportOptions& options, MeshBuilder* builder) {
  // Square cells with a diagonal no longer than max_edge_m.
  const double cell = options.max_edge_m / std::sqrt(2.0);
  const auto divisions = [&](double length) {
    return std::max(1, static_cast<int>(std::ceil(length / cell - 1e-9)));
  };
  switch (surface.kind) {
    case SurfaceKind::kRectangle:
      builder->AddGrid(surface, 0.0, surface.extent_u, divisions(surface.extent_u), 0.0, surface.extent_v,
                       divisions(surface.extent_v), false);
      break;
    case SurfaceKind::kCylinderSide: {
      const int segments = CircleSegments(surface.radius, options.max_surface_error_m, cell);
      builder->AddGrid(surface, 0.0, surface.extent_u, segments, 0.0, surface.extent_v,
                       divisions(surface.extent_v), true);
      break;
    }
    case SurfaceKind::kDisc: {
      // Concentric rings with the same angular segments as the cylinder side, so the rim meets it exactly.
      const double r = surface.radius;
      const int segments = CircleSegments(r, options.max_surface_error_m, cell);
      const int rings = divisions(r);
      const int center = builder->AddVertex(surface, r, r);
      int previous_first = -1;
      for (int ring = 1; ring <= rings; ++ring) {
        const double rho = r * ring / rings;
        int first = -1;
        for (int s = 0; s < segments; ++s) {
          const double angle = 2.0 * kPi * s / segments;
          const int id = builder->AddVertex(surface, r + rho * std::cos(angle), r + rho * std::sin(angle));
          if (s == 0) first = id;
        }
        for (int s = 0; s < segments; ++s) {
          const int a = first + s, b = first + (s + 1) % segments;
          if (ring == 1) {
            builder->AddTriangle(center, a, b);
          } else {
            const int pa = previous_first + s, pb = previous_first + (s + 1) % segments;
            builder->AddTriangle(pa, a, b);
            builder->AddTriangle(pa, b, pb);
          }
        }
        previous_first = first;
      }
      break;
    }
    case SurfaceKind::kSphere: {
      // For a cell of angular size delta the deviation is at most about r delta^2 / 4 (at the cell's
      // diagonal).
      const double r = surface.radius;
      const double delta = std::min(2.0 * std::sqrt(options.max_surface_error_m / r),
                                    options.max_edge_m / (std::sqrt(2.0) * r));
      const int lon = std::max(8, static_cast<int>(std::ceil(2.0 * kPi / delta)));
      const int lat = std::max(4, static_cast<int>(std::ceil(kPi / delta)));
      builder->AddGrid(surface, 0.0, surface.extent_u, lon, 0.0, surface.extent_v, lat, true);
      break;
    }
  }
}

}  // namespace

absl::Status MeshExportOptions::Validate() const {
  if (!(max_edge_m >= 0.005 && max_edge_m <= 10.0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("MeshExportOptions.max_edge_m = %g is outside [0.005, 10] m", max_edge_m));
  }
  if (!(max_surface_error_m >= 1e-5 && max_surface_error_m <= 0.1)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "MeshExportOptions.max_surface_error_m = %g is outside [1e-5, 0.1] m", max_surface_error_m));
  }
  return absl::OkStatus();
}

TriangleMesh ExportSceneMesh(const Scene& scene, const MeshExportOptions& options) {
  TriangleMesh mesh;
  MeshBuilder builder(&mesh);
  const double floor_z = scene.room.min().z();
  for (const Surface& surface : scene.surfaces) {
    // Bottoms of objects standing on the floor are never visible and coincide with the floor.
    const bool bottom = surface.object >= 0 && surface.kind != SurfaceKind::kCylinderSide &&
                        surface.kind != SurfaceKind::kSphere && surface.normal.z() < -0.5;
    if (bottom && !options.include_hidden_bottoms &&
        scene.objects[surface.object].z_min() <= floor_z + 1e-9) {
      continue;
    }
    ExportSurface(surface, options, &builder);
  }
  return mesh;
}

}  // namespace hislam
