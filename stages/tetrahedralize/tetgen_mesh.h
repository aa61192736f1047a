#pragma once
// TetGen 1.5 wrapper: closed organ surfaces -> quality tetrahedral mesh(es). This header exposes psmesh types only; the
// .cpp is the only translation unit that includes tetgen.h.
#include <cstddef>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/mesh.h"
#include "stages/tetrahedralize/tetrahedralize_options.h"
#include "stages/validate/tet_quality.h"

namespace psm {

//! One output mesh with its boundary (faces used by one tet, with their organ) and the organs' contact faces.
struct TetMeshPart {
  TetMesh mesh;  //!< positive orientation; region = index into mesh.organs
  std::vector<TetBoundaryFace> boundary_faces;  //!< other_organ >= 0: a contact face shared by two organs
  std::size_t contact_faces = 0;                //!< boundary_faces with other_organ >= 0
  //! Measured by tet_quality_report (independent of TetGen's statistics).
  double min_dihedral_deg = 0, max_dihedral_deg = 0, max_radius_edge_ratio = 0;
  std::size_t inverted_tets = 0, zero_volume_tets = 0;
  std::size_t tets_below_min_dihedral = 0;  //!< tets whose smallest dihedral angle is under the options' target
  //! Tets larger than the volume bound (max_tet_volume_mm3 / target_edge_mm), 0 without one. With preserve_boundary
  //! TetGen 1.5 leaves some (it rejects refinement points that would encroach the kept surface): a warning says so.
  std::size_t tets_over_volume_bound = 0;
};

struct TetrahedralizeResult {
  std::vector<TetMeshPart> parts;  //!< 1 (OneConformingMesh) or one per organ (SeparateMeshes), in input order
  std::size_t vertex_count = 0, tet_count = 0;  //!< totals over parts
  std::vector<std::size_t> tets_per_organ;      //!< per input organ
  std::vector<Vec3> region_seeds_lps_mm;        //!< per input organ: the interior point given to TetGen
  std::size_t shared_input_triangles = 0;       //!< triangles given identically by two organs (merged into one facet)
  std::size_t unclaimed_tets_dropped = 0;       //!< tets enclosed between organs, reached by no seed, removed
  std::string switches;                         //!< TetGen switches of the kept run
  double tetgen_seconds = 0;                    //!< wall time inside tetrahedralize() calls, all runs
  int runs = 0;                                 //!< TetGen calls (improvement pass and capped-sliver rounds included)
  std::size_t capped_sliver_edges_split = 0;    //!< surface edges split under capped slivers, all rounds
  std::size_t sliver_vertices_moved = 0;        //!< interior vertices moved by smooth_sliver_vertices
  bool quality_target_met = true;               //!< every part: min dihedral >= target, radius-edge <= target
  double volume_bound_mm3 = 0;                  //!< the -a bound used, 0 = none
  std::vector<std::string> warnings;            //!< quality target or volume bound missed, with the numbers
};

//! Tetrahedralizes closed, non-intersecting organ surfaces (one SurfaceMesh per organ, name in .organ, outward
//! triangles) with TetGen 1.5. Organs may touch by sharing identical triangles (same vertex positions); those become
//! contact faces of the conforming mesh. The space between organs is not meshed. Each organ's region seed is found by
//! casting a ray inward from a large face and checked inside by ray parity (organs may be concave).
//! \throw psm::InvalidInput for empty, open (boundary or non-manifold edges), degenerate or self-intersecting input, or
//! bad options, with what is wrong and where; psm::SolverError when TetGen fails internally (out of memory, internal
//! error, a crash) or produces no tets for an organ. TetGen runs in a forked child process (TetGen 1.5.0 corrupts its
//! heap when it throws); its console output is captured there and its last lines added to error messages. One TetGen
//! process at a time (a mutex); the calling thread blocks until it ends.
TetrahedralizeResult tetrahedralize(const std::vector<SurfaceMesh>& organ_surfaces, const TetrahedralizeOptions& options);

//! The max tet volume the options give (mm^3): the smaller of max_tet_volume_mm3 and target_edge_mm^3 / (6 sqrt 2);
//! 0 = none.
double tet_volume_bound_mm3(const TetrahedralizeOptions& options);

//! The TetGen switch string the options give (documented in tetgen_mesh.cpp); for reports and tests.
//! \throw psm::InvalidInput on out-of-range options.
std::string tetgen_switches(const TetrahedralizeOptions& options);

}  // namespace psm
