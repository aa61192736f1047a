// Surface validation; see mesh_checks.h.
#include "stages/assemble/mesh_checks.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Surface_mesh.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "pipeline/errors.h"
#include "stages/segment/rasterize.h"
#include "stages/validate/surface_validation.h"

namespace psm {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using CMesh = CGAL::Surface_mesh<K::Point_3>;

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t i = std::min(v.size() - 1, static_cast<std::size_t>(std::floor(q * static_cast<double>(v.size() - 1) + 0.5)));
  return v[i];
}

Vec3 face_normal(const std::vector<Vec3>& p, const std::array<std::int32_t, 3>& t) {
  const Vec3 n = cross(p[static_cast<std::size_t>(t[1])] - p[static_cast<std::size_t>(t[0])],
                       p[static_cast<std::size_t>(t[2])] - p[static_cast<std::size_t>(t[0])]);
  const double l = norm(n);
  return l > 0 ? (1.0 / l) * n : Vec3{0, 0, 0};
}

}  // namespace


bool self_intersects(const std::vector<Vec3>& positions, const std::vector<std::array<std::int32_t, 3>>& triangles) {
  CMesh m;
  for (const Vec3& p : positions) m.add_vertex(K::Point_3(p[0], p[1], p[2]));
  for (const auto& t : triangles)
    if (m.add_face(CMesh::Vertex_index(static_cast<std::uint32_t>(t[0])), CMesh::Vertex_index(static_cast<std::uint32_t>(t[1])),
                   CMesh::Vertex_index(static_cast<std::uint32_t>(t[2]))) == CMesh::null_face())
      throw TopologyError("self_intersects: faces do not form a manifold surface");
  return CGAL::Polygon_mesh_processing::does_self_intersect(m);
}

SurfaceCheck check_surface(const SurfaceMesh& mesh) {
  const SurfaceValidationReport v = validate_surface(mesh);
  SurfaceCheck c;
  c.valid = v.valid_organ_surface();
  for (const std::string& p : v.problems()) c.reasons += (c.reasons.empty() ? "" : "; ") + p;
  c.volume_mm3 = v.volume_mm3;
  c.min_angle_deg = v.min_angle_deg;
  return c;
}

DihedralStats dihedral_stats(const SurfaceMesh& mesh, const std::vector<std::uint8_t>& seam) {
  const auto& T = mesh.triangles;
  std::map<std::pair<std::int32_t, std::int32_t>, std::size_t> he;
  for (std::size_t f = 0; f < T.size(); ++f)
    for (int k = 0; k < 3; ++k) he[{T[f][k], T[f][(k + 1) % 3]}] = f;
  std::vector<double> s, r;
  for (const auto& [e, f] : he) {
    if (e.first > e.second) continue;
    const auto it = he.find({e.second, e.first});
    if (it == he.end()) continue;
    const Vec3 n1 = face_normal(mesh.vertices_lps_mm, T[f]), n2 = face_normal(mesh.vertices_lps_mm, T[it->second]);
    const double angle = std::acos(std::clamp(dot(n1, n2), -1.0, 1.0)) * 180.0 / M_PI;
    const bool on_seam = (static_cast<std::size_t>(e.first) < seam.size() && seam[static_cast<std::size_t>(e.first)]) ||
                         (static_cast<std::size_t>(e.second) < seam.size() && seam[static_cast<std::size_t>(e.second)]);
    (on_seam ? s : r).push_back(angle);
  }
  DihedralStats d;
  d.seam_edges = static_cast<std::int64_t>(s.size());
  d.rest_edges = static_cast<std::int64_t>(r.size());
  d.seam_median_deg = percentile(s, 0.5);
  d.seam_p95_deg = percentile(s, 0.95);
  d.rest_median_deg = percentile(r, 0.5);
  d.rest_p95_deg = percentile(r, 0.95);
  return d;
}

std::vector<Vec3> area_weighted_normals(const std::vector<Vec3>& positions,
                                        const std::vector<std::array<std::int32_t, 3>>& triangles) {
  std::vector<Vec3> n(positions.size(), Vec3{0, 0, 0});
  for (const auto& t : triangles) {
    const Vec3 a = cross(positions[static_cast<std::size_t>(t[1])] - positions[static_cast<std::size_t>(t[0])],
                         positions[static_cast<std::size_t>(t[2])] - positions[static_cast<std::size_t>(t[0])]);
    for (std::int32_t v : t) n[static_cast<std::size_t>(v)] = n[static_cast<std::size_t>(v)] + a;
  }
  for (Vec3& v : n) {
    const double l = norm(v);
    if (l > 0) v = (1.0 / l) * v;
  }
  return n;
}

}  // namespace psm
