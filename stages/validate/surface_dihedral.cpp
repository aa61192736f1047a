// Dihedral angles of a triangle surface; see surface_dihedral.h.
#include "stages/validate/surface_dihedral.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "stages/validate/surface_topology.h"

namespace psm {

std::vector<EdgeDihedral> edge_dihedral_angles(const SurfaceMesh& mesh) {
  const SurfaceTopology topo = analyze_topology(mesh);
  const auto& V = mesh.vertices_lps_mm;
  auto normal = [&](std::int32_t f) {
    const auto& t = mesh.triangles[f];
    return cross(V[t[1]] - V[t[0]], V[t[2]] - V[t[0]]);
  };
  std::vector<EdgeDihedral> out;
  out.reserve(topo.edges.size());
  for (const TopoEdge& e : topo.edges) {
    if (e.faces != 2 || e.forward != 1) continue;
    const Vec3 n0 = normal(topo.edge_faces[e.face_begin]), n1 = normal(topo.edge_faces[e.face_begin + 1]);
    const double l0 = norm(n0), l1 = norm(n1);
    if (!(l0 > 0.0 && l1 > 0.0)) continue;
    // atan2 of |n0 x n1| and n0 . n1: accurate near 0 and 180 deg, unlike acos.
    const double angle = std::atan2(norm(cross(n0, n1)), dot(n0, n1)) * 180.0 / std::numbers::pi;
    out.push_back({e.v0, e.v1, angle});
  }
  return out;
}

std::vector<double> dihedral_angles_deg(const SurfaceMesh& mesh) {
  std::vector<double> out;
  for (const EdgeDihedral& e : edge_dihedral_angles(mesh)) out.push_back(e.angle_deg);
  return out;
}

ValueSummary summarize_values(std::vector<double> values) {
  ValueSummary s;
  s.count = static_cast<std::int64_t>(values.size());
  if (values.empty()) return s;
  std::sort(values.begin(), values.end());
  auto pct = [&](double p) {
    const double x = p * static_cast<double>(values.size() - 1);
    const auto i = static_cast<std::size_t>(std::floor(x));
    const std::size_t j = std::min(i + 1, values.size() - 1);
    return values[i] + (x - static_cast<double>(i)) * (values[j] - values[i]);
  };
  double sum = 0.0;
  for (double v : values) sum += v;
  s.min = values.front();
  s.max = values.back();
  s.mean = sum / static_cast<double>(values.size());
  s.p50 = pct(0.5);
  s.p90 = pct(0.9);
  s.p99 = pct(0.99);
  return s;
}

DihedralComparison compare_dihedral_angles(const SurfaceMesh& mesh, const std::vector<bool>& vertex_in_subset) {
  auto in = [&](std::int32_t v) {
    return static_cast<std::size_t>(v) < vertex_in_subset.size() && vertex_in_subset[v];
  };
  std::vector<double> subset, rest;
  for (const EdgeDihedral& e : edge_dihedral_angles(mesh))
    (in(e.v0) && in(e.v1) ? subset : rest).push_back(e.angle_deg);
  return {summarize_values(std::move(subset)), summarize_values(std::move(rest))};
}

}  // namespace psm
