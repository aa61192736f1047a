// Geometric measures of a triangle surface; see surface_geometry.h.
#include "stages/validate/surface_geometry.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace psm {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;

K::Point_3 point(const Vec3& p) { return {p[0], p[1], p[2]}; }

double angle_deg(const Vec3& at, const Vec3& p, const Vec3& q) {
  const Vec3 u = p - at, w = q - at;
  return std::atan2(norm(cross(u, w)), dot(u, w)) * 180.0 / std::numbers::pi;
}

}  // namespace

SurfaceGeometry measure_geometry(const SurfaceMesh& mesh, const SurfaceTopology& topo, double degenerate_area_rel) {
  SurfaceGeometry g;
  const auto& V = mesh.vertices_lps_mm;
  const auto& T = mesh.triangles;
  g.component_volume_mm3.assign(topo.components.size(), 0.0);
  g.component_area_mm2.assign(topo.components.size(), 0.0);

  // Bounding box of the vertices that usable faces reference.
  Vec3 lo{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
          std::numeric_limits<double>::infinity()};
  Vec3 hi = -1.0 * lo;
  bool any = false;
  for (std::size_t f = 0; f < T.size(); ++f) {
    if (topo.face_status[f] != FaceStatus::Ok) continue;
    for (int k = 0; k < 3; ++k) {
      const Vec3& p = V[T[f][k]];
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], p[a]);
        hi[a] = std::max(hi[a], p[a]);
      }
      any = true;
    }
  }
  if (!any) return g;
  g.bbox_min_lps_mm = lo;
  g.bbox_max_lps_mm = hi;
  const Vec3 o = 0.5 * (lo + hi);

  // Edge lengths over unique edges.
  if (!topo.edges.empty()) {
    g.min_edge_mm = std::numeric_limits<double>::infinity();
    double sum = 0.0;
    for (const TopoEdge& e : topo.edges) {
      const double l = norm(V[e.v1] - V[e.v0]);
      g.min_edge_mm = std::min(g.min_edge_mm, l);
      g.max_edge_mm = std::max(g.max_edge_mm, l);
      sum += l;
    }
    g.mean_edge_mm = sum / static_cast<double>(topo.edges.size());
  }
  const double area_floor = degenerate_area_rel * g.mean_edge_mm * g.mean_edge_mm;

  g.min_angle_deg = std::numeric_limits<double>::infinity();
  for (std::size_t f = 0; f < T.size(); ++f) {
    if (topo.face_status[f] == FaceStatus::RepeatedIndex && g.first_degenerate_face < 0)
      g.first_degenerate_face = static_cast<std::int32_t>(f);
    if (topo.face_status[f] != FaceStatus::Ok) continue;
    const Vec3 &a = V[T[f][0]], &b = V[T[f][1]], &c = V[T[f][2]];
    const double area = 0.5 * norm(cross(b - a, c - a));
    const double vol = dot(a - o, cross(b - o, c - o)) / 6.0;
    g.area_mm2 += area;
    g.volume_mm3 += vol;
    g.component_area_mm2[topo.face_component[f]] += area;
    g.component_volume_mm3[topo.face_component[f]] += vol;
    if (area <= area_floor || CGAL::collinear(point(a), point(b), point(c))) {
      ++g.degenerate_area_faces;
      if (g.first_degenerate_face < 0 || static_cast<std::int32_t>(f) < g.first_degenerate_face)
        g.first_degenerate_face = static_cast<std::int32_t>(f);
    }
    const double angles[3] = {angle_deg(a, b, c), angle_deg(b, c, a), angle_deg(c, a, b)};
    const double amin = std::min({angles[0], angles[1], angles[2]});
    const double amax = std::max({angles[0], angles[1], angles[2]});
    if (amin < g.min_angle_deg) {
      g.min_angle_deg = amin;
      g.min_angle_face = static_cast<std::int32_t>(f);
      g.min_angle_centroid_lps_mm = (1.0 / 3.0) * (a + b + c);
    }
    g.max_angle_deg = std::max(g.max_angle_deg, amax);
  }
  if (g.min_angle_face < 0) g.min_angle_deg = 0.0;
  return g;
}

}  // namespace psm
