#pragma once
// CalculiX (Debian calculix-ccx) as a client of the Abaqus decks: runs ccx on a deck and reads the displacements and
// reactions it prints; shared by test_volume_solvers.cpp and the end-to-end asset test.
#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/mesh.h"
#include "support/test_support.h"
#include "support/volume_client_fixtures.h"

namespace psm::volume_test {
namespace fs = std::filesystem;

struct CcxResult {
  int exit_code = -1;
  std::string log;
  std::map<long, Vec3> u;  //!< node id -> displacement (mm), *NODE PRINT U
  Vec3 total_rf{0, 0, 0};  //!< *NODE PRINT RF TOTALS=YES (N)
  bool has_total_rf = false;
  std::map<long, std::array<double, 6>> stress;  //!< element id -> sxx syy szz sxy sxz syz (MPa), *EL PRINT S
};

//! Runs `ccx -i job` in dir (one OpenMP thread) and parses job.dat.
inline CcxResult run_ccx(const fs::path& dir, const std::string& job) {
  CcxResult r;
  std::tie(r.exit_code, r.log) =
      run("cd " + dir.string() + " && OMP_NUM_THREADS=1 CCX_NPROC_STIFFNESS=1 ccx -i " + job);
  std::ifstream dat(dir / (job + ".dat"));
  std::string line;
  enum { None, Disp, Total, Stress } mode = None;
  while (std::getline(dat, line)) {
    if (line.find("displacements") != std::string::npos) {
      mode = Disp;
      continue;
    }
    if (line.find("total force") != std::string::npos) {
      mode = Total;
      continue;
    }
    if (line.find("stresses") != std::string::npos) {
      mode = Stress;
      continue;
    }
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    std::istringstream ls(line);
    if (mode == Disp) {
      long id;
      Vec3 v;
      if (ls >> id >> v[0] >> v[1] >> v[2])
        r.u[id] = v;
      else
        mode = None;
    } else if (mode == Total) {
      if (ls >> r.total_rf[0] >> r.total_rf[1] >> r.total_rf[2]) r.has_total_rf = true;
      mode = None;
    } else if (mode == Stress) {
      long id, ip;
      std::array<double, 6> s{};
      if (ls >> id >> ip >> s[0] >> s[1] >> s[2] >> s[3] >> s[4] >> s[5])
        r.stress[id] = s;
      else
        mode = None;
    } else {
      mode = None;
    }
  }
  return r;
}

//! Total reaction the clamp must carry in ccx's RF: rho g times the tet volumes, less the quarter of each tet's
//! weight that the consistent load puts on its fixed corners (loads on constrained nodes do not enter RF).
inline double expected_reaction_n(const TetMesh& m, const std::vector<bool>& fixed, const std::vector<double>& rho,
                                  double g) {
  double f = 0;
  const auto q = tet_mesh_quality(m);
  for (std::size_t t = 0; t < m.tets.size(); ++t) {
    int nf = 0;
    for (auto v : m.tets[t]) nf += fixed[v];
    f += rho[m.region[t]] * g * q[t].volume_mm3 * (1.0 - nf / 4.0);
  }
  return f;
}

struct SagCheck {
  double max_u_mm = 0, max_fixed_u_mm = 0;
  std::size_t free_nodes = 0, moving_free_nodes = 0;
  bool finite = true;
};

inline SagCheck sag(const TetMesh& m, const std::vector<bool>& fixed, const CcxResult& r) {
  SagCheck s;
  for (const auto& [id, u] : r.u) {
    const std::size_t v = static_cast<std::size_t>(id - 1);
    for (double c : u) s.finite = s.finite && std::isfinite(c);
    if (v >= m.vertices_lps_mm.size()) continue;
    if (fixed[v]) {
      s.max_fixed_u_mm = std::max(s.max_fixed_u_mm, norm(u));
    } else {
      ++s.free_nodes;
      s.moving_free_nodes += norm(u) > 0;
      s.max_u_mm = std::max(s.max_u_mm, norm(u));
    }
  }
  return s;
}

//! Vertices with z >= zmax - frac * (zmax - zmin).
inline std::vector<bool> top_vertices(const TetMesh& m, double frac) {
  double zmin = 1e300, zmax = -1e300;
  for (const Vec3& p : m.vertices_lps_mm) zmin = std::min(zmin, p[2]), zmax = std::max(zmax, p[2]);
  std::vector<bool> f(m.vertices_lps_mm.size());
  for (std::size_t i = 0; i < f.size(); ++i) f[i] = m.vertices_lps_mm[i][2] >= zmax - frac * (zmax - zmin) - 1e-9;
  return f;
}

inline std::vector<std::int32_t> indices_of(const std::vector<bool>& f) {
  std::vector<std::int32_t> v;
  for (std::size_t i = 0; i < f.size(); ++i)
    if (f[i]) v.push_back(static_cast<std::int32_t>(i));
  return v;
}

}  // namespace psm::volume_test
