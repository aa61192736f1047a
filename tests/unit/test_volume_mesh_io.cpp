// Volumetric writers (export/volume_mesh_io.h) read back by independent tools: meshio (Debian python3-meshio, run with
// /usr/bin/python3, computing volume and dihedral angles with numpy) and gmsh (its own reader, MeshVolume and
// AnalyseMeshQuality plugins). A missing tool fails the test with the Debian package to install.
#include <sys/wait.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <regex>

#include "export/volume_mesh_io.h"
#include "support/test_support.h"
#include "pipeline/errors.h"
#include "stages/validate/tet_quality.h"

using namespace psm;
namespace fs = std::filesystem;

namespace {

fs::path tmp_dir(const std::string& name) {
  const fs::path d = fs::path(PSMESH_TEST_TMP) / ("tetio_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

//! n^3 Kuhn-subdivided cubes of edge h (6 tets each), interior vertices jittered by up to 0.15 h (deterministic),
//! region 0 for x < n h / 2, else 1: a mesh with varied angles and an organ interface.
TetMesh kuhn_grid(int n, double h) {
  TetMesh m;
  m.organs = {"liver", "right kidney"};
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-0.15 * h, 0.15 * h);
  const auto id = [&](int i, int j, int k) { return (i * (n + 1) + j) * (n + 1) + k; };
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j)
      for (int k = 0; k <= n; ++k) {
        Vec3 p{i * h, j * h - 40.0, k * h + 100.0};
        const bool interior = i > 0 && i < n && j > 0 && j < n && k > 0 && k < n;
        if (interior) p = p + Vec3{jitter(rng), jitter(rng), jitter(rng)};
        m.vertices_lps_mm.push_back(p);
      }
  const int orders[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < n; ++k)
        for (const auto& ord : orders) {
          std::array<int, 3> c{i, j, k};
          std::array<std::int32_t, 4> t{id(i, j, k), 0, 0, 0};
          for (int s = 0; s < 3; ++s) {
            c[ord[s]] += 1;
            t[s + 1] = id(c[0], c[1], c[2]);
          }
          const auto& X = m.vertices_lps_mm;
          if (dot(cross(X[t[1]] - X[t[0]], X[t[2]] - X[t[0]]), X[t[3]] - X[t[0]]) < 0) std::swap(t[2], t[3]);
          m.tets.push_back(t);
          m.region.push_back(2 * i < n ? 0 : 1);
        }
  return m;
}

//! Runs a shell command, returns (exit status, stdout).
std::pair<int, std::string> run(const std::string& cmd) { return psm::test::run_shell(cmd); }

bool have_meshio() { return run("/usr/bin/python3 -c 'import meshio, numpy' >/dev/null 2>&1").first == 0; }
bool have_gmsh() { return run("gmsh --version >/dev/null 2>&1").first == 0; }

//! meshio + numpy: tet count, signed total volume, per-region counts, min dihedral angle (from face normals, a
//! different formula from tet_quality.cpp's), min signed volume.
const char* kMeshioScript = R"PY(
import sys, json
import numpy as np, meshio
m = meshio.read(sys.argv[1])
blocks = [i for i, c in enumerate(m.cells) if c.type == "tetra"]
T = np.concatenate([m.cells[i].data for i in blocks])
key = "gmsh:physical" if "gmsh:physical" in m.cell_data else "region"
reg = np.concatenate([np.asarray(m.cell_data[key][i]).ravel() for i in blocks]) if key in m.cell_data else np.zeros(len(T))
P = np.asarray(m.points, dtype=float)
V = [P[T[:, i]] for i in range(4)]
vol = np.einsum("ij,ij->i", np.cross(V[1] - V[0], V[2] - V[0]), V[3] - V[0]) / 6.0
opp = {0: (1, 2, 3), 1: (0, 2, 3), 2: (0, 1, 3), 3: (0, 1, 2)}
N = {}
for o, (i, j, k) in opp.items():
    n = np.cross(V[j] - V[i], V[k] - V[i])
    s = np.sign(np.einsum("ij,ij->i", n, V[o] - V[i]))
    n = -s[:, None] * n
    N[o] = n / np.linalg.norm(n, axis=1)[:, None]
ang = np.array([np.degrees(np.pi - np.arccos(np.clip(np.einsum("ij,ij->i", N[a], N[b]), -1, 1)))
                for a in range(4) for b in range(a + 1, 4)])
vals, counts = np.unique(reg.astype(int), return_counts=True)
print(json.dumps({"tets": int(len(T)), "points": int(len(P)), "volume": float(vol.sum()),
                  "min_volume": float(vol.min()), "min_dihedral": float(ang.min()), "max_dihedral": float(ang.max()),
                  "regions": {str(int(v)): int(c) for v, c in zip(vals, counts)}}))
)PY";

nlohmann::json meshio_summary(const fs::path& file, const fs::path& dir) {
  const fs::path script = dir / "summary.py";
  std::ofstream(script) << kMeshioScript;
  const auto [rc, out] = run("/usr/bin/python3 " + script.string() + " " + file.string() + " 2>&1");
  INFO(out);
  REQUIRE(rc == 0);
  return nlohmann::json::parse(out);
}

void compare_with_meshio(const TetMesh& m, const fs::path& file, const fs::path& dir, const char* region_key) {
  const TetQualityReport q = tet_quality_report(m);
  const nlohmann::json j = meshio_summary(file, dir);
  INFO(file.string() << ": " << j.dump());
  CHECK(j["tets"] == m.tets.size());
  CHECK(j["points"] == m.vertices_lps_mm.size());
  CHECK(j["volume"].get<double>() == Approx(q.total_volume_mm3).epsilon(1e-12));
  CHECK(j["min_volume"].get<double>() > 0);
  CHECK(j["min_dihedral"].get<double>() == Approx(q.min_dihedral_deg.min).margin(1e-6));
  CHECK(j["max_dihedral"].get<double>() == Approx(q.max_dihedral_deg.max).margin(1e-6));
  std::size_t r0 = 0, r1 = 0;
  for (std::int32_t r : m.region) (r == 0 ? r0 : r1)++;
  CHECK(j["regions"][std::string(region_key) == "gmsh" ? "1" : "0"] == r0);
  CHECK(j["regions"][std::string(region_key) == "gmsh" ? "2" : "1"] == r1);
}

}  // namespace

TEST_CASE("MSH 2.2 and TetGen files round-trip through psmesh's readers", "[tetio]") {
  const TetMesh m = kuhn_grid(3, 10.0);
  const fs::path d = tmp_dir("roundtrip");
  write_msh22(m, d / "m.msh");
  const TetMesh a = read_msh22(d / "m.msh");
  CHECK(a.vertices_lps_mm == m.vertices_lps_mm);  // %.17g round-trips doubles exactly
  CHECK(a.tets == m.tets);
  CHECK(a.region == m.region);
  CHECK(a.organs == m.organs);
  write_tetgen(m, d / "m");
  const TetMesh b = read_tetgen(d / "m");
  CHECK(b.vertices_lps_mm == m.vertices_lps_mm);
  CHECK(b.tets == m.tets);
  CHECK(b.region == m.region);
  // .face: 6 sides x 9 squares x 2 triangles outside + 9 x 2 on the x = 20 interface (markers 1, 2 and 0).
  std::ifstream face(d / "m.face");
  std::size_t nf = 0;
  int attr = 0;
  face >> nf >> attr;
  CHECK(nf == 6 * 9 * 2 + 18);
  std::map<int, std::size_t> markers;
  for (std::size_t i = 0; i < nf; ++i) {
    long id, x, y, z;
    int mk;
    face >> id >> x >> y >> z >> mk;
    markers[mk]++;
  }
  CHECK(markers[0] == 18);
  CHECK(markers[1] + markers[2] == 108);
  CHECK_THROWS_AS(read_msh22(d / "missing.msh"), InputNotFound);
  std::ofstream(d / "bad.msh") << "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n3\n1 0 0 0\n";
  CHECK_THROWS_AS(read_msh22(d / "bad.msh"), IoError);
}

TEST_CASE("writers reject bad meshes and unwritable paths", "[tetio]") {
  TetMesh m = kuhn_grid(1, 1.0);
  const fs::path d = tmp_dir("errors");
  CHECK_THROWS_AS(write_vtk(m, d / "no_such_dir" / "m.vtk"), OutputError);
  CHECK_THROWS_AS(write_msh22(m, d / "no_such_dir" / "m.msh"), OutputError);
  CHECK_THROWS_AS(write_vtu(m, d / "no_such_dir" / "m.vtu"), OutputError);
  CHECK_THROWS_AS(write_tetgen(m, d / "no_such_dir" / "m"), OutputError);
  m.region.pop_back();
  CHECK_THROWS_AS(write_vtk(m, d / "m.vtk"), InvalidInput);
  m.region.push_back(0);
  m.tets[0][1] = 1000;
  CHECK_THROWS_AS(write_msh22(m, d / "m.msh"), InvalidInput);
}

TEST_CASE("meshio reads .msh, .vtk and .vtu with the C++ counts, volume and dihedral extremes", "[tetio]") {
  if (!have_meshio()) FAIL("/usr/bin/python3 with meshio and numpy not found: apt-get install python3-meshio");
  const TetMesh m = kuhn_grid(4, 7.5);
  const fs::path d = tmp_dir("meshio");
  write_msh22(m, d / "m.msh");
  write_vtk(m, d / "m.vtk");
  write_vtu(m, d / "m.vtu");
  compare_with_meshio(m, d / "m.msh", d, "gmsh");
  compare_with_meshio(m, d / "m.vtk", d, "region");
  compare_with_meshio(m, d / "m.vtu", d, "region");
  // The cell array min_dihedral_deg as meshio sees it equals the quality module's per-tet value.
  const fs::path s = d / "cells.py";
  std::ofstream(s)
      << "import sys, meshio\nm = meshio.read(sys.argv[1])\nprint('%.12g' % min(m.cell_data['min_dihedral_deg'][0]))\n";
  for (const char* f : {"m.vtk", "m.vtu"}) {
    const auto [rc, out] = run("/usr/bin/python3 " + s.string() + " " + (d / f).string() + " 2>&1");
    INFO(out);
    REQUIRE(rc == 0);
    CHECK(std::stod(out) == Approx(tet_quality_report(m).min_dihedral_deg.min).margin(1e-9));
  }
}

TEST_CASE("gmsh reads the .msh: element count, volume per physical group, positive Jacobians", "[tetio]") {
  if (!have_gmsh()) FAIL("gmsh not found: apt-get install gmsh");
  const TetMesh m = kuhn_grid(4, 7.5);
  const TetQualityReport q = tet_quality_report(m);
  const fs::path d = tmp_dir("gmsh");
  write_msh22(m, d / "m.msh");
  std::ofstream(d / "check.geo") << "Merge \"m.msh\";\n"
                                    "Printf(\"psm_tets %.0f\", Mesh.NbTetrahedra);\n"
                                    "Plugin(MeshVolume).Dimension = 3;\n"
                                    "Plugin(MeshVolume).PhysicalGroup = -1;\nPlugin(MeshVolume).Run;\n"
                                    "Plugin(MeshVolume).PhysicalGroup = 1;\nPlugin(MeshVolume).Run;\n"
                                    "Plugin(MeshVolume).PhysicalGroup = 2;\nPlugin(MeshVolume).Run;\n"
                                    "Plugin(AnalyseMeshQuality).JacobianDeterminant = 1;\n"
                                    "Plugin(AnalyseMeshQuality).DimensionOfElements = 3;\n"
                                    "Plugin(AnalyseMeshQuality).Run;\n"
                                    "Mesh.Format = 16;\nSave \"gmsh_out.vtk\";\n";
  const auto [rc, out] = run("cd " + d.string() + " && gmsh check.geo -0 -nopopup 2>&1");
  INFO(out);
  REQUIRE(rc == 0);
  std::smatch mt;
  REQUIRE(std::regex_search(out, mt, std::regex("psm_tets (\\d+)")));
  CHECK(std::stoul(mt[1]) == m.tets.size());
  std::vector<double> vols;
  const std::regex vol_re("Mesh volume \\(physical (-?\\d+) \\| dimension 3\\): ([-0-9.eE+]+)");
  for (auto it = std::sregex_iterator(out.begin(), out.end(), vol_re); it != std::sregex_iterator(); ++it)
    vols.push_back(std::stod((*it)[2]));
  REQUIRE(vols.size() == 3);
  CHECK(vols[0] == Approx(q.total_volume_mm3).epsilon(1e-6));  // gmsh prints 6 significant digits
  CHECK(vols[1] == Approx(q.region_volume_mm3[0]).epsilon(1e-5));
  CHECK(vols[2] == Approx(q.region_volume_mm3[1]).epsilon(1e-5));
  // minJ of a linear tet is 6 V: gmsh's minimum equals 6 x the smallest volume, and is positive.
  REQUIRE(std::regex_search(out, mt, std::regex("minJ\\s+=\\s+([-0-9.eE+]+),")));
  CHECK(std::stod(mt[1]) == Approx(6 * q.volume_mm3.min).epsilon(5e-3));  // printed with 3 significant digits
  CHECK(std::stod(mt[1]) > 0);
  // gmsh's own VTK of the mesh it read, measured by meshio + numpy: the same worst dihedral angle.
  {
    if (!have_meshio()) FAIL("/usr/bin/python3 with meshio and numpy not found: apt-get install python3-meshio");
    const nlohmann::json j = meshio_summary(d / "gmsh_out.vtk", d);
    CHECK(j["tets"] == m.tets.size());
    CHECK(j["min_dihedral"].get<double>() == Approx(q.min_dihedral_deg.min).margin(1e-6));
    CHECK(j["volume"].get<double>() == Approx(q.total_volume_mm3).epsilon(1e-9));
  }
}
