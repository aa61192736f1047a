#pragma once
// Bullet soft bodies (Debian libbullet-dev) as a client of the TetGen files: shared by test_volume_solvers.cpp and
// the end-to-end asset test.
#include <filesystem>
#include <vector>

#include "pipeline/mesh.h"

namespace psm::volume_test {

struct BulletRun {
  int nodes = 0, tetras = 0, links = 0, faces = 0, fixed = 0;
  double max_initial_offset_mm = 0;  //!< Bullet's parsed positions vs the mesh (float precision)
  bool finite = true;
  int inverted = 0;  //!< tets with non-positive volume after the run (from Bullet's node positions)
  std::vector<std::size_t> inverted_tets;  //!< their indices
  double seconds = 0;                      //!< wall time of the simulation steps
  double max_displacement_mm = 0, max_fixed_displacement_mm = 0, mean_free_dz_mm = 0, min_volume_ratio = 0;
};

//! A soft body from the written .ele/.face/.node text (Bullet: zero-based, header on the first line, no comments
//! before the points; its 3.x parser ignores the .face text), scaled to metres, density 1060 kg/m^3, nodes in the top
//! 10 % of the S (LPS z) extent fixed (mass 0), gravity -S 9.81 m/s^2, `steps` steps of `dt_s` with `piterations`
//! position iterations. Bullet's position-based solver inverts the smallest tets of a fine organ mesh (0.03-0.1 mm^3
//! on the phantom liver) at 1/240 s steps (a free node falls 0.17 mm in the first step); 1 ms steps do not.
BulletRun run_bullet(const TetMesh& m, const std::filesystem::path& base, int steps, double dt_s = 1.0 / 240,
                     int piterations = 20);

}  // namespace psm::volume_test
