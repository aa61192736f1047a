#pragma once
// Options of the tetrahedralize stage in user terms; tetgen_mesh.cpp turns them into TetGen switches privately.
#include <cstdint>
#include <vector>

#include "pipeline/params.h"

namespace psm {

enum class MultiOrganMode : std::uint8_t {
  OneConformingMesh,  //!< all organs in one mesh: shared contact faces become region interfaces, region = organ index
  SeparateMeshes,     //!< one independent mesh per organ (region 0 each)
};

struct TetrahedralizeOptions {
  //! Quality bound on circumradius / shortest edge (TetGen -q first value); >= 1.0 (TetGen's Delaunay refinement may
  //! not terminate below ~1.1; 1.5 is a safe default).
  double max_radius_edge_ratio = 1.5;
  //! Minimum dihedral angle TetGen aims for (TetGen 1.5 -q second value), deg, in [0, 70). TetGen does not guarantee it;
  //! the result says whether it was met (measured by stages/validate/tet_quality.h). High values can make TetGen run
  //! (nearly) forever: 25 deg on a 1280-triangle icosphere with preserve_boundary did not finish in 3 minutes, 16 deg
  //! took 0.2 s (and missed).
  double min_dihedral_deg = 10.0;
  //! Maximum tet volume, mm^3 (TetGen -a); 0 = no bound.
  double max_tet_volume_mm3 = 0.0;
  //! Target edge length, mm; 0 = none. Converted to the volume of a regular tet with that edge, e^3 / (6 sqrt 2), used
  //! as a volume bound. When both bounds are set the smaller volume wins.
  double target_edge_mm = 0.0;
  //! Keep the input surface exactly (TetGen -Y: no Steiner points on the boundary), so the tet boundary is the input
  //! triangulation. Without it TetGen may split boundary triangles (the boundary still lies on the input surface).
  bool preserve_boundary = true;
  MultiOrganMode multi_organ = MultiOrganMode::OneConformingMesh;
  //! Run TetGen with -V and forward its output to stdout after the call; otherwise its output is kept only for error
  //! messages (TetGen runs in a child process whose stdout is captured).
  bool verbose = false;
  //! TetGen mesh optimisation level (-O<level>), 0..10; TetGen's default is 2.
  int optimisation_level = 2;
  //! When the measured quality misses the targets, mesh once more with optimisation level 10 and keep the better result
  //! (by min dihedral angle). Off by default: it doubles the TetGen time and on the 50k-triangle sphere benchmark it did
  //! not raise the min dihedral angle.
  bool improve_if_missed = false;
  //! With preserve_boundary, while the min dihedral target is missed: split the surface edge under every capped
  //! sliver (a bad tet with two faces on the surface, capped_slivers.h) at its midpoint and mesh again, this many
  //! times at most, keeping the best run. The surface geometry is unchanged (the midpoints lie on it); the tet
  //! boundary gains the split triangles.
  int capped_sliver_rounds = 2;
  //! Then, if the target is still missed, move the interior vertices of the remaining bad tets to raise their
  //! smallest dihedral angle (smooth_sliver_vertices; boundary and contact vertices stay where they are).
  bool smooth_slivers = true;

  std::vector<Param> params() {
    return {real("max_radius_edge_ratio", max_radius_edge_ratio, 1.0, 100.0, "",
                 "quality bound: circumradius / shortest edge (TetGen -q)"),
            real("min_dihedral_deg", min_dihedral_deg, 0.0, 30.0, "deg",
                 "minimum dihedral angle TetGen aims for (above ~18 it may not terminate)"),
            real("max_tet_volume_mm3", max_tet_volume_mm3, 0.0, 1e12, "mm^3", "largest tet volume; 0 = no bound"),
            real("target_edge_mm", target_edge_mm, 0.0, 1e6, "mm",
                 "target edge length, as the volume bound of a regular tet; 0 = none"),
            flag("preserve_boundary", preserve_boundary, "keep the input surface triangles exactly (TetGen -Y)"),
            choice("multi_organ", multi_organ,
                   {{MultiOrganMode::OneConformingMesh, "conforming"}, {MultiOrganMode::SeparateMeshes, "separate"}},
                   "several organs: one conforming mesh with a region per organ, or one mesh per organ"),
            flag("verbose", verbose, "show TetGen's own output"),
            integer("optimisation_level", optimisation_level, 0, 10, "", "TetGen mesh optimisation level (-O)"),
            flag("improve_if_missed", improve_if_missed,
                 "mesh again at optimisation level 10 when the quality target is missed"),
            integer("capped_sliver_rounds", capped_sliver_rounds, 0, 10, "",
                    "times to split surface edges under flat boundary tets and mesh again while the dihedral "
                    "target is missed"),
            flag("smooth_slivers", smooth_slivers,
                 "move interior vertices of tets under the dihedral target to raise it (boundary kept)")};
  }
};

}  // namespace psm
