#pragma once
// Shared by the volumetric-format client tests (test_volume_clients.cpp, test_volume_solvers.cpp): the fixture family
// (a hand-built jittered two-region Kuhn grid and TetGen meshes of an icosphere, two touching boxes and two disjoint
// spheres) and helpers that run third-party clients. Header-only so that it needs no build-list entry.
#include <sys/wait.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/mesh.h"
#include "stages/tetrahedralize/tetgen_mesh.h"
#include "support/test_support.h"

namespace psm::volume_test {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------------- fixtures

//! Kuhn subdivision of every cube the same way, or mirrored in each axis from one cube to the next (still conforming;
//! the mesh then has the box's mirror symmetries, without the shear coupling of the uniform one).
enum class Kuhn { Uniform, Mirrored };

//! nx x ny x nz Kuhn-subdivided cubes of edge h (6 positive tets each) from origin; region_of(i, j, k) per cube;
//! interior vertices jittered by up to jitter * h (deterministic).
template <class RegionOf>
TetMesh kuhn_box(int nx, int ny, int nz, double h, const Vec3& origin, double jitter, RegionOf region_of,
                 Kuhn kind = Kuhn::Uniform) {
  TetMesh m;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-jitter * h, jitter * h);
  const auto id = [&](int i, int j, int k) { return (i * (ny + 1) + j) * (nz + 1) + k; };
  for (int i = 0; i <= nx; ++i)
    for (int j = 0; j <= ny; ++j)
      for (int k = 0; k <= nz; ++k) {
        Vec3 p = origin + Vec3{i * h, j * h, k * h};
        if (jitter > 0 && i > 0 && i < nx && j > 0 && j < ny && k > 0 && k < nz) p = p + Vec3{u(rng), u(rng), u(rng)};
        m.vertices_lps_mm.push_back(p);
      }
  const int orders[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k)
        for (const auto& ord : orders) {
          const std::array<int, 3> cube{i, j, k};
          std::array<int, 3> local{0, 0, 0};
          const auto corner = [&] {
            std::array<int, 3> g{};
            for (int a = 0; a < 3; ++a)
              g[a] = cube[a] + (kind == Kuhn::Mirrored && cube[a] % 2 ? 1 - local[a] : local[a]);
            return id(g[0], g[1], g[2]);
          };
          std::array<std::int32_t, 4> t{corner(), 0, 0, 0};
          for (int s = 0; s < 3; ++s) {
            local[ord[s]] = 1;
            t[s + 1] = corner();
          }
          const auto& X = m.vertices_lps_mm;
          if (dot(cross(X[t[1]] - X[t[0]], X[t[2]] - X[t[0]]), X[t[3]] - X[t[0]]) < 0) std::swap(t[2], t[3]);
          m.tets.push_back(t);
          m.region.push_back(region_of(i, j, k));
        }
  return m;
}

//! Icosahedron subdivided `level` times, projected onto the sphere; outward triangles.
inline SurfaceMesh icosphere(int level, double radius, const Vec3& centre, const std::string& organ) {
  const double t = (1 + std::sqrt(5.0)) / 2;
  std::vector<Vec3> v = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                         {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  std::vector<std::array<std::int32_t, 3>> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                                {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                                {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                                {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (auto& p : v) p = (1 / norm(p)) * p;
  for (int l = 0; l < level; ++l) {
    std::map<std::pair<int, int>, int> mid;
    const auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      Vec3 m = 0.5 * (v[a] + v[b]);
      v.push_back((1 / norm(m)) * m);
      return mid[key] = static_cast<int>(v.size() - 1);
    };
    std::vector<std::array<std::int32_t, 3>> g;
    for (const auto& tri : f) {
      const int a = midpoint(tri[0], tri[1]), b = midpoint(tri[1], tri[2]), c = midpoint(tri[2], tri[0]);
      g.push_back({tri[0], a, c});
      g.push_back({tri[1], b, a});
      g.push_back({tri[2], c, b});
      g.push_back({a, b, c});
    }
    f = std::move(g);
  }
  SurfaceMesh s{organ, {}, f};
  for (const auto& p : v) s.vertices_lps_mm.push_back(centre + radius * p);
  return s;
}

//! Closed surface of the box [lo, hi] (integer multiples of s from the origin), 2 triangles per exposed unit square,
//! split through the square's lexicographically smallest corner: two boxes sharing a face give identical triangles.
inline SurfaceMesh box_surface(const std::array<int, 3>& lo, const std::array<int, 3>& hi, double s,
                               const std::string& organ) {
  using V = std::array<int, 3>;
  SurfaceMesh out;
  out.organ = organ;
  std::map<V, std::int32_t> index;
  const auto vertex = [&](const V& p) {
    auto [it, fresh] = index.try_emplace(p, static_cast<std::int32_t>(out.vertices_lps_mm.size()));
    if (fresh) out.vertices_lps_mm.push_back(s * Vec3{double(p[0]), double(p[1]), double(p[2])});
    return it->second;
  };
  for (int a = 0; a < 3; ++a)
    for (int sign : {-1, 1}) {
      const int u = (a + 1) % 3, w = (a + 2) % 3;
      for (int i = lo[u]; i < hi[u]; ++i)
        for (int j = lo[w]; j < hi[w]; ++j) {
          V p0{};
          p0[a] = sign > 0 ? hi[a] : lo[a];
          p0[u] = i;
          p0[w] = j;
          V p1 = p0, p2 = p0, p3 = p0;
          p1[u] += 1;
          p2[u] += 1;
          p2[w] += 1;
          p3[w] += 1;
          std::array<V, 4> q = sign > 0 ? std::array<V, 4>{p0, p1, p2, p3} : std::array<V, 4>{p0, p3, p2, p1};
          int m = 0;
          for (int k = 1; k < 4; ++k)
            if (q[k] < q[m]) m = k;
          const std::int32_t i0 = vertex(q[m]), i1 = vertex(q[(m + 1) % 4]), i2 = vertex(q[(m + 2) % 4]),
                             i3 = vertex(q[(m + 3) % 4]);
          out.triangles.push_back({i0, i1, i2});
          out.triangles.push_back({i0, i2, i3});
        }
    }
  return out;
}

inline TetMesh tetgen_mesh(const std::vector<SurfaceMesh>& organs, double target_edge_mm) {
  TetrahedralizeOptions o;
  o.target_edge_mm = target_edge_mm;
  const TetrahedralizeResult r = tetrahedralize(organs, o);
  REQUIRE(r.parts.size() == 1);
  return r.parts[0].mesh;
}

struct Fixture {
  std::string name;
  TetMesh mesh;
};

//! The fixture family: every mesh has positive tets; organs touch in two of them.
inline const std::vector<Fixture>& fixtures() {
  static const std::vector<Fixture> all = [] {
    std::vector<Fixture> f;
    TetMesh grid = kuhn_box(4, 4, 4, 7.5, {0, -40, 100}, 0.15, [](int i, int, int) { return i < 2 ? 0 : 1; });
    grid.organs = {"liver", "right kidney"};
    f.push_back({"jittered Kuhn grid, 2 regions", grid});
    f.push_back({"TetGen icosphere", tetgen_mesh({icosphere(2, 30.0, {10, -5, 3}, "liver")}, 8.0)});
    f.push_back({"TetGen two touching boxes", tetgen_mesh({box_surface({0, 0, 0}, {2, 2, 2}, 10.0, "spleen"),
                                                           box_surface({2, 0, 0}, {5, 2, 2}, 10.0, "left kidney")},
                                                          0.0)});
    f.push_back({"TetGen two disjoint spheres", tetgen_mesh({icosphere(2, 15.0, {-25, 0, 0}, "left_kidney"),
                                                             icosphere(2, 12.0, {25, 4, 0}, "right_kidney")},
                                                            0.0)});
    return f;
  }();
  return all;
}

// ---------------------------------------------------------------------------------------------------- clients

//! Runs a shell command; returns (exit status, stdout). stderr goes to err_file when given, else to stdout.
inline std::pair<int, std::string> run(const std::string& cmd, const fs::path& err_file = {}) {
  return test::run_shell(cmd + (err_file.empty() ? " 2>&1" : " 2>" + err_file.string()));
}

//! tests/clients (the Python client scripts): $PSMESH_CLIENTS_DIR, else ../clients next to this file's folder.
inline fs::path clients_dir() {
  if (const char* env = std::getenv("PSMESH_CLIENTS_DIR")) return env;
  return fs::path(__FILE__).parent_path().parent_path() / "clients";
}

inline void require_client(const std::string& probe, const std::string& what, const std::string& install) {
  const auto [rc, out] = run(probe);
  INFO(out);
  if (rc != 0) FAIL(what + " not found: " + install);
}

inline void require_script(const std::string& name) {
  if (!fs::exists(clients_dir() / name))
    FAIL("client script " + (clients_dir() / name).string() + " not found (tests/clients/" + name +
         "; set PSMESH_CLIENTS_DIR to that folder when the test source is not in tests/unit)");
}
inline void require_meshio() {
  require_client("/usr/bin/python3 -c 'import meshio, numpy'", "/usr/bin/python3 with meshio and numpy",
                 "apt-get install python3-meshio python3-numpy");
  require_script("meshio_summary.py");
}
inline void require_gmsh() {
  require_client("gmsh --version", "gmsh", "apt-get install gmsh");
  require_script("gmsh_summary.py");
}
inline void require_ccx() { require_client("command -v ccx", "CalculiX ccx", "apt-get install calculix-ccx"); }

inline nlohmann::json client_json(const std::string& script, const fs::path& file, const std::string& extra = "") {
  const fs::path err = file.string() + ".stderr";
  const auto [rc, out] =
      run("/usr/bin/python3 " + (clients_dir() / script).string() + " " + file.string() + " " + extra, err);
  INFO(script << " " << file.string() << ": exit " << rc << "\nstdout: " << out
              << "\nstderr: " << test::read_file(err));
  REQUIRE(rc == 0);
  return nlohmann::json::parse(out);
}

}  // namespace psm::volume_test
