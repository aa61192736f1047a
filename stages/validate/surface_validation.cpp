// The surface validation report; see surface_validation.h.
#include "stages/validate/surface_validation.h"

#include <sstream>

#include "pipeline/errors.h"
#include "stages/validate/surface_geometry.h"
#include "stages/validate/surface_topology.h"

namespace psm {
namespace {

std::string plural(std::int64_t n, const char* one, const char* many) {
  return std::to_string(n) + " " + (n == 1 ? one : many);
}

std::string format_point(const Vec3& p) {
  std::ostringstream s;
  s.precision(4);
  s << "(" << p[0] << ", " << p[1] << ", " << p[2] << ") mm LPS";
  return s.str();
}

}  // namespace

bool SurfaceValidationReport::watertight() const {
  return closed() && manifold() && inconsistent_orientation_edges == 0 && self_intersections_checked &&
         self_intersecting_pairs == 0 && degenerate_faces == 0 && invalid_faces == 0 && duplicate_faces == 0;
}

bool SurfaceValidationReport::valid_organ_surface() const {
  return watertight() && components == 1 && outward && genus == 0 && unreferenced_vertices == 0;
}

std::vector<std::string> SurfaceValidationReport::problems() const {
  std::vector<std::string> p;
  if (triangles == 0) p.push_back("the mesh has no triangles");
  if (invalid_faces > 0)
    p.push_back(plural(invalid_faces, "face has", "faces have") + " an out-of-range index or a non-finite vertex");
  if (boundary_edges > 0)
    p.push_back(plural(boundary_edges, "boundary edge", "boundary edges") + " in " +
                plural(boundary_loops, "hole", "holes"));
  if (non_manifold_edges > 0)
    p.push_back(plural(non_manifold_edges, "non-manifold edge", "non-manifold edges") + " (more than two faces)");
  if (non_manifold_vertices > 0)
    p.push_back(plural(non_manifold_vertices, "non-manifold vertex", "non-manifold vertices") +
                " (faces meeting in more than one fan)");
  if (inconsistent_orientation_edges > 0)
    p.push_back(plural(inconsistent_orientation_edges, "edge", "edges") +
                " with inconsistent orientation (a flipped face: both faces traverse the edge the same way)");
  if (duplicate_faces > 0) p.push_back(plural(duplicate_faces, "duplicate face", "duplicate faces"));
  if (degenerate_faces > 0)
    p.push_back(plural(degenerate_faces, "degenerate face", "degenerate faces") +
                " (zero or near-zero area, or a repeated index; first: face " + std::to_string(first_degenerate_face) +
                ")");
  if (!self_intersections_checked) p.push_back("self-intersections were not checked");
  if (self_intersecting_pairs > 0)
    p.push_back(plural(self_intersecting_pairs, "self-intersecting face pair", "self-intersecting face pairs") +
                " (first at face " + std::to_string(first_intersecting_face) + " near " +
                format_point(first_intersection_lps_mm) + ")");
  if (components > 1) p.push_back(std::to_string(components) + " components (expected 1)");
  if (!component_reports.empty() && !outward) {
    std::int64_t inward = 0;
    for (const auto& c : component_reports)
      if (!c.outward) ++inward;
    std::ostringstream s;
    s.precision(6);
    s << inward << " of " << components << (components == 1 ? " component" : " components")
      << " oriented inward (signed volume " << volume_mm3 << " mm3; triangles must be CCW seen from outside)";
    p.push_back(s.str());
  }
  if (genus > 0) p.push_back("genus " + std::to_string(genus) + " (expected 0: the surface has handles)");
  if (unreferenced_vertices > 0)
    p.push_back(plural(unreferenced_vertices, "unreferenced vertex", "unreferenced vertices"));
  return p;
}

SurfaceValidationReport validate_surface(const SurfaceMesh& mesh, const SurfaceValidationOptions& options) {
  const SurfaceTopology topo = analyze_topology(mesh);
  const SurfaceGeometry geo = measure_geometry(mesh, topo, options.degenerate_area_rel);
  SurfaceValidationReport r;
  r.vertices = static_cast<std::int64_t>(mesh.vertices_lps_mm.size());
  r.triangles = static_cast<std::int64_t>(mesh.triangles.size());
  r.edges = static_cast<std::int64_t>(topo.edges.size());
  r.boundary_edges = topo.boundary_edges;
  r.boundary_loops = topo.boundary_loops;
  r.non_manifold_edges = topo.non_manifold_edges;
  r.non_manifold_vertices = topo.non_manifold_vertices;
  r.duplicate_faces = topo.duplicate_faces;
  r.unreferenced_vertices = topo.unreferenced_vertices;
  r.degenerate_faces = topo.repeated_index_faces + geo.degenerate_area_faces;
  r.invalid_faces = topo.bad_index_faces + topo.non_finite_faces;
  r.non_finite_vertices = topo.non_finite_vertices;
  r.inconsistent_orientation_edges = topo.inconsistent_orientation_edges;
  r.components = static_cast<std::int64_t>(topo.components.size());

  r.outward = !topo.components.empty();
  r.genus = topo.components.empty() || r.non_manifold_vertices > 0 ? -1 : 0;
  for (std::size_t c = 0; c < topo.components.size(); ++c) {
    const TopoComponent& t = topo.components[c];
    SurfaceComponentReport cr;
    cr.faces = t.faces;
    cr.vertices = t.vertices;
    cr.edges = t.edges;
    cr.closed = t.closed();
    cr.manifold = t.manifold();
    cr.oriented = t.oriented();
    cr.genus = t.genus();
    cr.volume_mm3 = geo.component_volume_mm3[c];
    cr.area_mm2 = geo.component_area_mm2[c];
    cr.outward = cr.volume_mm3 > 0.0;
    r.outward = r.outward && cr.outward;
    r.genus = (r.genus < 0 || cr.genus < 0) ? -1 : r.genus + cr.genus;
    r.component_reports.push_back(cr);
  }

  r.volume_mm3 = geo.volume_mm3;
  r.area_mm2 = geo.area_mm2;
  r.min_angle_deg = geo.min_angle_deg;
  r.max_angle_deg = geo.max_angle_deg;
  r.min_edge_mm = geo.min_edge_mm;
  r.mean_edge_mm = geo.mean_edge_mm;
  r.max_edge_mm = geo.max_edge_mm;
  r.worst_face = geo.min_angle_face;
  r.worst_face_lps_mm = geo.min_angle_centroid_lps_mm;
  r.first_degenerate_face = geo.first_degenerate_face;

  if (options.check_self_intersections) {
    r.self_intersections_checked = true;
    const SurfaceIntersectionResult si = find_surface_self_intersections(mesh, topo, options.self_intersection_method);
    for (const auto& [i, j] : si.pairs) {
      if (i == j) continue;  // a collinear face, counted in degenerate_faces
      ++r.self_intersecting_pairs;
      if (r.listed_pairs.size() < options.max_listed_pairs) r.listed_pairs.emplace_back(i, j);
      if (r.first_intersecting_face < 0) {
        r.first_intersecting_face = i;
        const auto& t = mesh.triangles[i];
        r.first_intersection_lps_mm =
            (1.0 / 3.0) * (mesh.vertices_lps_mm[t[0]] + mesh.vertices_lps_mm[t[1]] + mesh.vertices_lps_mm[t[2]]);
      }
    }
  }
  return r;
}

nlohmann::json to_json(const SurfaceValidationReport& r) {
  nlohmann::json comps = nlohmann::json::array();
  for (const auto& c : r.component_reports)
    comps.push_back({{"faces", c.faces},
                     {"vertices", c.vertices},
                     {"edges", c.edges},
                     {"closed", c.closed},
                     {"manifold", c.manifold},
                     {"oriented", c.oriented},
                     {"genus", c.genus},
                     {"volume_mm3", c.volume_mm3},
                     {"area_mm2", c.area_mm2},
                     {"outward", c.outward}});
  nlohmann::json pairs = nlohmann::json::array();
  for (const auto& [i, j] : r.listed_pairs) pairs.push_back({i, j});
  auto vec = [](const Vec3& v) { return nlohmann::json::array({v[0], v[1], v[2]}); };
  return {
      {"vertices", r.vertices},
      {"triangles", r.triangles},
      {"edges", r.edges},
      {"boundary_edges", r.boundary_edges},
      {"boundary_loops", r.boundary_loops},
      {"non_manifold_edges", r.non_manifold_edges},
      {"non_manifold_vertices", r.non_manifold_vertices},
      {"duplicate_faces", r.duplicate_faces},
      {"unreferenced_vertices", r.unreferenced_vertices},
      {"degenerate_faces", r.degenerate_faces},
      {"invalid_faces", r.invalid_faces},
      {"non_finite_vertices", r.non_finite_vertices},
      {"inconsistent_orientation_edges", r.inconsistent_orientation_edges},
      {"components", r.components},
      {"component_reports", comps},
      {"outward", r.outward},
      {"genus", r.genus},
      {"self_intersections_checked", r.self_intersections_checked},
      {"self_intersecting_pairs", r.self_intersecting_pairs},
      {"listed_self_intersecting_pairs", pairs},
      {"volume_mm3", r.volume_mm3},
      {"area_mm2", r.area_mm2},
      {"min_angle_deg", r.min_angle_deg},
      {"max_angle_deg", r.max_angle_deg},
      {"min_edge_mm", r.min_edge_mm},
      {"mean_edge_mm", r.mean_edge_mm},
      {"max_edge_mm", r.max_edge_mm},
      {"worst_face", r.worst_face},
      {"worst_face_lps_mm", vec(r.worst_face_lps_mm)},
      {"first_degenerate_face", r.first_degenerate_face},
      {"first_intersecting_face", r.first_intersecting_face},
      {"first_intersection_lps_mm", vec(r.first_intersection_lps_mm)},
      {"closed", r.closed()},
      {"manifold", r.manifold()},
      {"watertight", r.watertight()},
      {"valid_organ_surface", r.valid_organ_surface()},
      {"problems", r.problems()},
  };
}

void require_valid_surface(const SurfaceMesh& mesh, const std::string& what, const SurfaceValidationOptions& options) {
  const SurfaceValidationReport r = validate_surface(mesh, options);
  if (r.valid_organ_surface()) return;
  std::string msg = what + ": not a valid organ surface";
  if (!mesh.organ.empty()) msg += " (organ '" + mesh.organ + "')";
  const auto problems = r.problems();
  for (std::size_t i = 0; i < problems.size(); ++i) msg += (i == 0 ? ": " : "; ") + problems[i];
  throw TopologyError(msg);
}

}  // namespace psm
