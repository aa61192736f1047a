#pragma once
// The surface validation report: every later stage and test checks its triangle surfaces (psm::SurfaceMesh,
// CCW-from-outside, LPS mm) with validate_surface. It reports problems and never throws on them: holes, flipped
// faces, non-manifold edges and vertices, duplicate or degenerate faces, unreferenced vertices, out-of-range indices,
// non-finite coordinates and self-intersections all end up as counts in the report and sentences in problems().
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/mesh.h"
#include "stages/validate/surface_intersections.h"

namespace psm {

struct SurfaceValidationOptions {
  //! Search for self-intersecting triangle pairs (CGAL exact predicates); the costliest check (~0.5 s / 100k faces).
  bool check_self_intersections = true;
  SelfIntersectionMethod self_intersection_method = SelfIntersectionMethod::Automatic;
  //! A face is degenerate when exactly collinear or its area is below degenerate_area_rel * (mean edge length)^2
  //! (an equilateral triangle has 0.433). Default 1e-8.
  double degenerate_area_rel = 1e-8;
  //! At most this many self-intersecting pairs are kept in the report's list (the count is always complete).
  std::size_t max_listed_pairs = 100;
};

//! Per face-connected component.
struct SurfaceComponentReport {
  std::int64_t faces = 0, vertices = 0, edges = 0;
  bool closed = false, manifold = false, oriented = false;
  int genus = -1;           //!< from chi = V - E + F when closed, manifold and oriented; -1 otherwise
  double volume_mm3 = 0.0;  //!< signed
  double area_mm2 = 0.0;
  bool outward = false;  //!< volume_mm3 > 0
};

struct SurfaceValidationReport {
  std::int64_t vertices = 0, triangles = 0, edges = 0;
  std::int64_t boundary_edges = 0, boundary_loops = 0;
  std::int64_t non_manifold_edges = 0;     //!< edges with more than two faces
  std::int64_t non_manifold_vertices = 0;  //!< vertices whose faces form more than one fan
  std::int64_t duplicate_faces = 0;        //!< faces repeating another's vertex set (any order)
  std::int64_t unreferenced_vertices = 0;
  std::int64_t degenerate_faces = 0;  //!< repeated index, collinear or near-zero area
  std::int64_t invalid_faces = 0;     //!< index out of range or a non-finite vertex (ignored otherwise)
  std::int64_t non_finite_vertices = 0;
  std::int64_t inconsistent_orientation_edges = 0;        //!< two-face edges used twice in the same direction
  std::int64_t components = 0;                            //!< face-connected
  std::vector<SurfaceComponentReport> component_reports;  //!< largest first
  bool outward = false;                                   //!< every component has a positive signed volume
  int genus = -1;  //!< sum over components when all have one (closed & manifold & oriented), else -1
  bool self_intersections_checked = false;
  std::int64_t self_intersecting_pairs = 0;  //!< pairs of distinct faces (degenerate faces are counted above)
  std::vector<std::pair<std::int32_t, std::int32_t>> listed_pairs;  //!< the first max_listed_pairs, i < j
  double volume_mm3 = 0.0, area_mm2 = 0.0;
  double min_angle_deg = 0.0, max_angle_deg = 0.0;
  double min_edge_mm = 0.0, mean_edge_mm = 0.0, max_edge_mm = 0.0;
  std::int32_t worst_face = -1;     //!< the smallest-angle face
  Vec3 worst_face_lps_mm{0, 0, 0};  //!< its centroid
  std::int32_t first_degenerate_face = -1;
  std::int32_t first_intersecting_face = -1;
  Vec3 first_intersection_lps_mm{0, 0, 0};  //!< centroid of first_intersecting_face

  bool closed() const { return boundary_edges == 0 && edges > 0; }  //!< no boundary edge (and not empty)
  bool manifold() const { return non_manifold_edges == 0 && non_manifold_vertices == 0; }
  //! Closed, manifold, consistently oriented, no self-intersection (checked), no degenerate or invalid face.
  bool watertight() const;
  //! Watertight, one component, outward, genus 0 and no unreferenced vertex (TetGen would keep them as points).
  bool valid_organ_surface() const;
  //! One sentence per reason valid_organ_surface() is false ("3 boundary edges in 1 hole"); empty iff it is true.
  std::vector<std::string> problems() const;
};

//! Validates `mesh`. O(F log F) plus the self-intersection search. Never throws on a bad mesh (only std::bad_alloc).
SurfaceValidationReport validate_surface(const SurfaceMesh& mesh, const SurfaceValidationOptions& options = {});

//! The report as report.json carries it: the counts, the verdicts, problems and the measures.
nlohmann::json to_json(const SurfaceValidationReport& report);

//! \throw psm::TopologyError unless validate_surface(mesh, options).valid_organ_surface(); the message starts with
//! `what` and lists the problems.
void require_valid_surface(const SurfaceMesh& mesh, const std::string& what,
                           const SurfaceValidationOptions& options = {});

}  // namespace psm
