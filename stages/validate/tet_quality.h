#pragma once
// Tetrahedral mesh quality and boundary conformity, computed from the vertex positions alone (independent of
// TetGen's own statistics, so the tetrahedralize stage can be checked by it). All lengths in mm, volumes in mm^3,
// angles in degrees, positions LPS mm.
//
// Per-element measures of a tet (a, b, c, d), regular tet values in brackets:
//  * signed volume V = dot(cross(b-a, c-a), d-a) / 6 (> 0 for psmesh's positive orientation);
//  * min / max dihedral angle over the 6 edges [acos(1/3) = 70.53 deg for both];
//  * radius-edge ratio R / l_min: circumradius over the shortest edge [sqrt(6)/4 = 0.612];
//  * radius ratio 3 r / R: inradius r = 3|V| / (sum of face areas) [1; 0 for a flat tet];
//  * aspect ratio l_max / (2 sqrt(6) r) [1; grows without bound for slivers];
//  * scaled Jacobian: min over the 4 corners of sqrt(2) * 6V / (|e1| |e2| |e3|) with e1..e3 the corner's edges in an
//    orientation-preserving order [1; <= 0 for flat or inverted tets; up to sqrt(2) at a corner of three orthogonal
//    edges, as in the Verdict library].
// A tet is "zero-volume" when |6V| <= 1e-12 * l_max^3 (also for repeated vertices) and "inverted" when V < 0 and it is
// not zero-volume. For a zero-volume tet R and the aspect ratio are +infinity, radius ratio 0; statistics below are over
// the finite values only (non_finite counts the rest).
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "pipeline/geometry.h"
#include "pipeline/mesh.h"

namespace psm {

struct TetElementQuality {
  double volume_mm3 = 0;  //!< signed
  double min_dihedral_deg = 0, max_dihedral_deg = 0;
  double radius_edge_ratio = 0;  //!< circumradius / shortest edge
  double radius_ratio = 0;       //!< 3 inradius / circumradius
  double aspect_ratio = 0;       //!< longest edge / (2 sqrt(6) inradius)
  double scaled_jacobian = 0;
  bool zero_volume = false, inverted = false;
};

//! Quality of one tet with corners a, b, c, d (LPS mm). Never throws; degenerate input gives the values described above.
TetElementQuality tet_element_quality(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d);

//! Per-tet quality of a mesh (#T entries). \throw psm::InvalidInput on a vertex index out of range.
std::vector<TetElementQuality> tet_mesh_quality(const TetMesh& mesh);

struct MeasureStats {
  double min = 0, p01 = 0, p05 = 0, p50 = 0, p95 = 0, p99 = 0, max = 0, mean = 0;  //!< over the finite values
  std::size_t non_finite = 0;
};

struct Histogram {
  double lo = 0, bin_width = 0;     //!< bin i covers [lo + i w, lo + (i+1) w); values past the ends go to the end bins
  std::vector<std::size_t> counts;
};

//! The worst element of one measure: its tet index, centroid and value.
struct WorstElement {
  std::int64_t tet = -1;
  Vec3 centroid_lps_mm{0, 0, 0};
  double value = 0;
};

struct TetQualityReport {
  std::size_t tet_count = 0, vertex_count = 0;
  std::size_t inverted_count = 0, zero_volume_count = 0;
  double total_volume_mm3 = 0;                //!< sum of the signed volumes
  std::vector<double> region_volume_mm3;      //!< per organ index (size = max(organs.size(), max region + 1))
  MeasureStats volume_mm3, min_dihedral_deg, max_dihedral_deg, radius_edge_ratio, radius_ratio, aspect_ratio,
      scaled_jacobian;
  Histogram dihedral_deg;   //!< all 6 dihedral angles of every tet: 18 bins of 10 deg over [0, 180]
  Histogram radius_ratio_hist;  //!< 10 bins of 0.1 over [0, 1]
  //! Worst: smallest min dihedral, largest max dihedral, largest radius-edge ratio, smallest radius ratio, smallest
  //! scaled Jacobian (zero-volume tets included: they are the worst).
  WorstElement worst_min_dihedral, worst_max_dihedral, worst_radius_edge, worst_radius_ratio, worst_scaled_jacobian;
};

//! Quality report of a whole mesh. \throw psm::InvalidInput on a vertex index out of range or a region that is
//! negative or shorter than tets.
TetQualityReport tet_quality_report(const TetMesh& mesh);

nlohmann::json to_json(const TetQualityReport& report);

//! A boundary triangle of a tet mesh: a face used by exactly one tet (other_organ = -1), or a face between tets of two
//! different regions (a contact face, listed once: organ < other_organ). Vertices ordered counter-clockwise seen from
//! outside `organ` (outward normal of the organ's tet).
struct TetBoundaryFace {
  std::array<std::int32_t, 3> vertices{};
  std::int32_t organ = -1;
  std::int32_t other_organ = -1;
};

//! The boundary and region-interface faces of a mesh, sorted by (organ, other_organ, vertices). A face used by more
//! than two tets (a broken mesh) is reported as a boundary face of each of its tets. \throw psm::InvalidInput on bad
//! indices or regions (as tet_quality_report).
std::vector<TetBoundaryFace> tet_boundary_faces(const TetMesh& mesh);

struct RegionVolumeCheck {
  std::string organ;
  double tet_volume_mm3 = 0, surface_volume_mm3 = 0;
  double rel_difference = 0;  //!< (tet - surface) / surface
};

struct BoundaryConformity {
  std::size_t boundary_faces = 0;     //!< faces used by one tet
  std::size_t interface_faces = 0;    //!< faces between two regions
  std::size_t faces_off_surface = 0;  //!< faces with a vertex or the centroid farther than tol from every input triangle
  double max_distance_mm = 0;         //!< over all vertices and centroids of those faces
  std::vector<RegionVolumeCheck> regions;  //!< one per organ of the mesh
  double max_abs_rel_volume_difference = 0;
  bool conforming = false;  //!< faces_off_surface == 0
};

//! Checks that every boundary and interface face of `mesh` lies on the input `surfaces` within tol_mm (distance of its
//! 3 vertices and centroid to the nearest input triangle, CGAL AABB tree), and compares each region's tet volume with
//! its surface's enclosed volume. Region r is matched to the surface whose organ equals mesh.organs[r]; when the names
//! do not all match, surfaces[r] is used. \throw psm::InvalidInput when a region has no surface, on bad indices, or
//! when tol_mm < 0.
BoundaryConformity check_boundary(const TetMesh& mesh, const std::vector<SurfaceMesh>& surfaces, double tol_mm);

}  // namespace psm
