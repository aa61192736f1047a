#pragma once
// Shared by test_adapters_*.cpp: shell and Python client runners (a missing Python module is a FAIL naming the Debian
// package) and small mesh fixtures.
#include <sys/wait.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>

#include "export/surface_io.h"
#include "export/volume_mesh_io.h"
#include "pipeline/errors.h"
#include "pipeline/sha256.h"
#include "psmesh/version.h"
#include "simulator_adapters/asset_manifest.h"
#include "simulator_adapters/materials.h"
#include "simulator_adapters/sofa_scene.h"
#include "stages/validate/surface_validation.h"
#include "stages/validate/tet_quality.h"
#include "support/test_support.h"

namespace psm::adapter_test {
namespace fs = std::filesystem;
using nlohmann::json;

//! Runs a shell command, returns (exit status, stdout).
inline std::pair<int, std::string> run(const std::string& cmd) { return test::run_shell(cmd); }

//! FAILs (REQUIRE) unless /usr/bin/python3 can import `modules`; the message names the Debian package.
inline void require_python(const std::string& modules, const std::string& debian_package) {
  const auto [rc, out] = run("/usr/bin/python3 -c 'import " + modules + "' 2>&1");
  INFO("/usr/bin/python3 cannot import " << modules << ": " << out << "\nInstall it with: apt-get install -y "
                                         << debian_package);
  REQUIRE(rc == 0);
}

//! Runs `script` (written to dir/name) with args; REQUIREs exit 0 and returns its stdout parsed as JSON.
inline json run_python(const fs::path& dir, const std::string& name, const std::string& script,
                       const std::string& args) {
  const fs::path file = dir / name;
  std::ofstream(file) << script;
  const auto [rc, out] = run("/usr/bin/python3 " + file.string() + " " + args + " 2>&1");
  INFO(name << " " << args << " printed: " << out.substr(0, 4000));
  REQUIRE(rc == 0);
  return json::parse(out);
}

using test::shell_quote;

//! Icosphere (CCW from outside) of `levels` subdivisions.
inline SurfaceMesh icosphere(const Vec3& centre, double radius, int levels, const std::string& organ) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Vec3> v = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                         {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  std::vector<std::array<std::int32_t, 3>> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                                {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                                {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                                {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, std::int32_t> mid;
    const auto midpoint = [&](std::int32_t a, std::int32_t b) {
      const auto key = std::minmax(a, b);
      if (auto it = mid.find(key); it != mid.end()) return it->second;
      v.push_back(0.5 * (v[a] + v[b]));
      return mid[key] = static_cast<std::int32_t>(v.size() - 1);
    };
    std::vector<std::array<std::int32_t, 3>> g;
    for (const auto& tri : f) {
      const std::int32_t ab = midpoint(tri[0], tri[1]), bc = midpoint(tri[1], tri[2]), ca = midpoint(tri[2], tri[0]);
      g.insert(g.end(), {{tri[0], ab, ca}, {tri[1], bc, ab}, {tri[2], ca, bc}, {ab, bc, ca}});
    }
    f = g;
  }
  SurfaceMesh m;
  m.organ = organ;
  for (const Vec3& p : v) m.vertices_lps_mm.push_back(centre + (radius / norm(p)) * p);
  for (auto tri : f) {
    const auto& X = m.vertices_lps_mm;
    if (dot(cross(X[tri[1]] - X[tri[0]], X[tri[2]] - X[tri[0]]), X[tri[0]] - centre) < 0) std::swap(tri[1], tri[2]);
    m.triangles.push_back(tri);
  }
  return m;
}

//! n^3 Kuhn-subdivided cubes of edge h from `origin`, positively oriented; region 0 for x < n h / 2, else 1.
inline TetMesh kuhn_grid(int n, double h, const Vec3& origin, const std::vector<std::string>& organs) {
  TetMesh m;
  m.organs = organs;
  const auto id = [&](int i, int j, int k) { return (i * (n + 1) + j) * (n + 1) + k; };
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j)
      for (int k = 0; k <= n; ++k) m.vertices_lps_mm.push_back(origin + Vec3{i * h, j * h, k * h});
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

//! The outer boundary of a single-region tet mesh as a surface (compact vertex indices, CCW from outside).
inline SurfaceMesh boundary_surface(const TetMesh& m, const std::string& organ) {
  SurfaceMesh s;
  s.organ = organ;
  std::map<std::int32_t, std::int32_t> map;
  for (const TetBoundaryFace& f : tet_boundary_faces(m)) {
    if (f.other_organ >= 0) continue;
    std::array<std::int32_t, 3> t{};
    for (int c = 0; c < 3; ++c) {
      auto [it, added] = map.emplace(f.vertices[c], static_cast<std::int32_t>(s.vertices_lps_mm.size()));
      if (added) s.vertices_lps_mm.push_back(m.vertices_lps_mm[f.vertices[c]]);
      t[c] = it->second;
    }
    s.triangles.push_back(t);
  }
  return s;
}

inline std::vector<double> numbers(const std::string& text) {
  std::istringstream in(text);
  std::vector<double> v;
  std::string w;
  while (in >> w) {
    std::size_t used = 0;
    const double d = std::stod(w, &used);
    REQUIRE(used == w.size());
    v.push_back(d);
  }
  return v;
}

// ---------------------------------------------------------------------------------------------------------------------
// Surfaces

//! meshio + numpy summary of a surface file, plus its raw header and (STL) the stored facets.
inline constexpr const char* kSurfaceScript = R"PY(
import sys, json
import numpy as np, meshio
path = sys.argv[1]
m = meshio.read(path)
tri = np.concatenate([c.data for c in m.cells if c.type == "triangle"])
P = np.asarray(m.points, dtype=float)
out = {"points": P.tolist(), "triangles": tri.tolist()}
V = [P[tri[:, i]] for i in range(3)]
out["winding_volume"] = float(np.einsum("ij,ij->i", V[0], np.cross(V[1], V[2])).sum() / 6.0)
raw = open(path, "rb").read()
if path.endswith(".stl"):
    out["header"] = raw[:80].decode("ascii", "replace")
    n = int(np.frombuffer(raw[80:84], "<u4")[0])
    rec = np.frombuffer(raw[84:], dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")], count=n)
    N = rec["n"].astype(float); F = rec["v"].astype(float)
    area_n = np.cross(F[:, 1] - F[:, 0], F[:, 2] - F[:, 0])
    area = 0.5 * np.linalg.norm(area_n, axis=1)
    cen = F.mean(axis=1)
    out["stl_facets"] = n
    out["normal_len_min"] = float(np.linalg.norm(N, axis=1).min())
    out["normal_len_max"] = float(np.linalg.norm(N, axis=1).max())
    out["normal_vs_winding_min_cos"] = float((np.einsum("ij,ij->i", N, area_n) / (2 * area)).min())
    out["normal_volume"] = float((area * np.einsum("ij,ij->i", N, cen)).sum() / 3.0)
else:
    head = raw[: raw.find(b"end_header")] if path.endswith(".ply") else raw[:400]
    out["header"] = head.decode("ascii", "replace")
if "obj:vn" in m.point_data:
    out["obj_vn"] = len(m.point_data["obj:vn"])
print(json.dumps(out))
)PY";

struct BodyFixture {
  std::string organ;
  TetMesh mesh;
  SurfaceMesh surface;
};

//! Two touching organs (liver and kidney_left halves of a 40 mm block at a realistic position), each written as its own
//! MSH and LPS OBJ into `dir`.
inline std::vector<BodyFixture> write_two_organs(const fs::path& dir) {
  const TetMesh both = kuhn_grid(4, 10.0, {20, -60, 120}, {"liver", "kidney_left"});
  std::vector<BodyFixture> out;
  for (std::int32_t r = 0; r < 2; ++r) {
    BodyFixture b;
    b.organ = both.organs[r];
    b.mesh = tet_region_submesh(both, r);
    b.surface = boundary_surface(b.mesh, b.organ);
    write_msh22(b.mesh, dir / (b.organ + ".msh"));
    write_obj(b.surface, dir / (b.organ + ".obj"));
    out.push_back(std::move(b));
  }
  return out;
}

inline SofaSceneInput scene_input(const std::vector<BodyFixture>& bodies) {
  SofaSceneInput in;
  for (const BodyFixture& b : bodies)
    in.bodies.push_back({.name = b.organ,
                         .volume_msh = b.organ + ".msh",
                         .surface_obj = b.organ + ".obj",
                         .material = lookup_material(b.organ).material,
                         .colour_rgba = {0.6f, 0.2f, 0.1f, 1.0f},
                         .fixed_nodes = {}});
  return in;
}

}  // namespace psm::adapter_test
