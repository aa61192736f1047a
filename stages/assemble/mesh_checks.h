#pragma once
// Checks the assemble paths run on their candidates: the shared validation's verdict (check_surface), CGAL's
// self-intersection test for the guarded smoothing steps, and the seam's dihedral-angle statistics.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/mesh.h"

namespace psm {

//! The shared validation's verdict (stages/validate/surface_validation.h: valid_organ_surface) in the form the
//! assemble paths use.
struct SurfaceCheck {
  bool valid = false;
  std::string reasons;  //!< the problems, "; "-separated; "" when valid
  double volume_mm3 = 0.0;
  double min_angle_deg = 0.0;  //!< smallest triangle angle
  bool ok() const { return valid; }
  const std::string& problems() const { return reasons; }
};

//! validate_surface(mesh).valid_organ_surface() and its problems. Never throws for bad meshes.
SurfaceCheck check_surface(const SurfaceMesh& mesh);

//! CGAL PMP::does_self_intersect of a manifold triangle soup. \throw psm::TopologyError when the faces do not form a
//! CGAL Surface_mesh.
bool self_intersects(const std::vector<Vec3>& positions, const std::vector<std::array<std::int32_t, 3>>& triangles);

//! The lengths (mm) of every face's three edges (an inner edge twice), only edges with an end flagged in `only` when it
//! is not empty (#V).
std::vector<double> face_edge_lengths_mm(const std::vector<Vec3>& positions,
                                         const std::vector<std::array<std::int32_t, 3>>& triangles,
                                         const std::vector<std::uint8_t>& only = {});

//! The median (upper for an even count) of `values`, or `none` when empty.
double median_or(std::vector<double> values, double none);

//! Self-intersection checks of steps that move only the vertices flagged in `moved` (#V) of a fixed connectivity:
//! PMP::does_self_intersect over the faces with a moved vertex and every face whose box meets one of theirs grown by
//! `margin_mm` (recollected whenever a moved vertex has gone farther than the margin). The verdict equals
//! self_intersects(positions, triangles) whenever the faces without a moved vertex do not intersect each other (steps
//! away from an intersection-free surface). \throw psm::InvalidInput for a bad index or margin;
//! psm::TopologyError when the faces do not form a manifold surface.
class MovedFaceCheck {
 public:
  MovedFaceCheck(const std::vector<std::array<std::int32_t, 3>>& triangles, const std::vector<std::uint8_t>& moved,
                 double margin_mm);
  //! \throw psm::InvalidInput when `positions` does not have #V entries.
  bool intersects(const std::vector<Vec3>& positions);
  int rebases() const;              //!< how often the candidate faces were collected
  std::size_t candidates() const;  //!< faces checked at the last collection

 private:
  struct State;
  std::shared_ptr<State> s_;
};

//! Median and 95th percentile (degrees) of the dihedral angles (angle between the normals of the two faces of an
//! edge: 0 = flat) over the interior edges with at least one end flagged in `seam` (#V), and over the others.
struct DihedralStats {
  double seam_median_deg = 0, seam_p95_deg = 0, rest_median_deg = 0, rest_p95_deg = 0;
  std::int64_t seam_edges = 0, rest_edges = 0;
};
DihedralStats dihedral_stats(const SurfaceMesh& mesh, const std::vector<std::uint8_t>& seam);

//! Area-weighted vertex normals (unit; zero for unreferenced vertices).
std::vector<Vec3> area_weighted_normals(const std::vector<Vec3>& positions,
                                        const std::vector<std::array<std::int32_t, 3>>& triangles);

}  // namespace psm
