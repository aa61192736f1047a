// Simulator adapters and surface formats, checked by independent readers:
//  * materials: lookup rules and table sanity;
//  * surfaces (export/surface_io.h): meshio (Debian python3-meshio) and numpy read OBJ / STL / PLY written in LPS and
//    RAS; RAS = LPS with x, y negated; STL facet normals unit, along the winding and outward (positive volume); the
//    header names the frame as 3D Slicer writes it;
//  * SOFA scene: parsed by Python's xml.etree (a real XML parser); every tag and attribute is checked against the list
//    of SOFA components and data names below (taken from SOFA's documentation and example scenes), every filename
//    resolves next to the scene (and meshio reads the MSH files), links resolve, numbers parse and match the inputs;
//  * asset manifest: validated against simulator_adapters/asset.schema.json by python3-jsonschema (Draft 2020-12),
//    broken manifests fail, every listed file exists with the listed size and SHA-256 (Python hashlib).
// A missing Python module is a FAIL with the Debian package to install.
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

using namespace psm;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

//! Runs a shell command, returns (exit status, stdout).
std::pair<int, std::string> run(const std::string& cmd) {
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return {-1, ""};
  std::string out;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  const int st = ::pclose(p);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, out};
}

//! FAILs (REQUIRE) unless /usr/bin/python3 can import `modules`; the message names the Debian package.
void require_python(const std::string& modules, const std::string& debian_package) {
  const auto [rc, out] = run("/usr/bin/python3 -c 'import " + modules + "' 2>&1");
  INFO("/usr/bin/python3 cannot import " << modules << ": " << out << "\nInstall it with: apt-get install -y "
                                         << debian_package);
  REQUIRE(rc == 0);
}

//! Runs `script` (written to dir/name) with args; REQUIREs exit 0 and returns its stdout parsed as JSON.
json run_python(const fs::path& dir, const std::string& name, const std::string& script, const std::string& args) {
  const fs::path file = dir / name;
  std::ofstream(file) << script;
  const auto [rc, out] = run("/usr/bin/python3 " + file.string() + " " + args + " 2>&1");
  INFO(name << " " << args << " printed: " << out.substr(0, 4000));
  REQUIRE(rc == 0);
  return json::parse(out);
}

std::string quote(const fs::path& p) {
  std::string q(1, '\'');  // built by append: GCC 12 warns falsely (-Wrestrict) on "'" + std::string
  q.append(p.string()).push_back('\'');
  return q;
}

//! Icosphere (CCW from outside) of `levels` subdivisions.
SurfaceMesh icosphere(const Vec3& centre, double radius, int levels, const std::string& organ) {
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
TetMesh kuhn_grid(int n, double h, const Vec3& origin, const std::vector<std::string>& organs) {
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
SurfaceMesh boundary_surface(const TetMesh& m, const std::string& organ) {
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

std::vector<double> numbers(const std::string& text) {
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
const char* kSurfaceScript = R"PY(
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

}  // namespace

TEST_CASE("organ material lookup: names, sides, default and table sanity", "[adapters][materials]") {
  const MaterialLookup liver = lookup_material("liver");
  CHECK_FALSE(liver.is_default);
  CHECK(liver.material.name == "liver");
  CHECK(liver.material.youngs_modulus_pa == Approx(2.0 * 1.45 * 2090.0));  // E = 2(1+nu) mu, mu = 2.09 kPa
  CHECK(liver.material.source.find("Venkatesh") != std::string::npos);
  for (const char* n :
       {"kidney_left", "kidney_right", "Kidney_Left", "right kidney", "KIDNEY-L", "kidneys", "kidney"}) {
    INFO(n);
    const MaterialLookup k = lookup_material(n);
    CHECK_FALSE(k.is_default);
    CHECK(k.material.name == "kidney");
  }
  CHECK(material_key("Left Kidney") == "kidney");
  CHECK(lookup_material("LIVER").material.name == "liver");
  CHECK(lookup_material(" Spleen ").material.name == "spleen");
  CHECK(lookup_material("pancreas").material.youngs_modulus_pa == Approx(2.9 * 1140.0));
  for (const char* n : {"gallbladder", "", "liver_tumour", "aorta"}) {
    INFO(n);
    const MaterialLookup d = lookup_material(n);
    CHECK(d.is_default);
    CHECK(d.material.name == default_material().name);
  }
  std::set<std::string> names;
  for (const Material& m : material_table()) {
    INFO(m.name);
    CHECK(names.insert(m.name).second);
    CHECK_NOTHROW(validate_material(m, "table"));
    CHECK(m.youngs_modulus_pa > 1e3);  // published soft-tissue values: a few kPa
    CHECK(m.youngs_modulus_pa < 1e5);
    CHECK(m.poisson_ratio == 0.45);
    CHECK(m.density_kg_m3 > 1000);
    CHECK(m.density_kg_m3 < 1100);
    CHECK(m.source.find("ICRU") != std::string::npos);
    CHECK(m.source.find("20") != std::string::npos);  // a year
  }
  CHECK(names == std::set<std::string>{"liver", "spleen", "kidney", "pancreas"});
  CHECK_NOTHROW(validate_material(default_material(), "default"));
  Material bad = default_material();
  bad.poisson_ratio = 0.5;
  CHECK_THROWS_WITH(validate_material(bad, "config"), Catch::Contains("poisson_ratio") && Catch::Contains("config"));
  bad = default_material();
  bad.youngs_modulus_pa = 0;
  CHECK_THROWS_AS(validate_material(bad, "x"), InvalidInput);
  bad = default_material();
  bad.density_kg_m3 = std::nan("");
  CHECK_THROWS_AS(validate_material(bad, "x"), InvalidInput);
}

TEST_CASE("OBJ, STL and PLY in LPS and RAS read back by meshio with the right counts, frames and normals",
          "[adapters][surface]") {
  require_python("meshio, numpy", "python3-meshio");
  const fs::path d = psm::test::fresh_dir("h3_surfaces");
  const SurfaceMesh m = icosphere({60, -20, 150}, 40, 3, "kidney_left");
  REQUIRE(m.vertices_lps_mm.size() == 642);
  REQUIRE(m.triangles.size() == 1280);
  const SurfaceValidationReport rep = validate_surface(m);
  REQUIRE(rep.valid_organ_surface());
  const double volume = rep.volume_mm3;
  REQUIRE(volume > 0);

  struct Case {
    std::string file;
    SurfaceFrame frame;
    bool normals;
  };
  const std::vector<Case> cases = {{"s_lps.obj", SurfaceFrame::LPS, false}, {"s_ras.obj", SurfaceFrame::RAS, true},
                                   {"s_lps.stl", SurfaceFrame::LPS, false}, {"s_ras.stl", SurfaceFrame::RAS, false},
                                   {"s_lps.ply", SurfaceFrame::LPS, true},  {"s_ras.ply", SurfaceFrame::RAS, false}};
  std::map<std::string, json> read;
  for (const Case& c : cases) {
    const SurfaceWriteOptions o{.frame = c.frame, .vertex_normals = c.normals};
    const fs::path f = d / c.file;
    if (f.extension() == ".obj") write_obj(m, f, o);
    if (f.extension() == ".stl") write_stl_binary(m, f, o);
    if (f.extension() == ".ply") write_surface_ply(m, f, o);
    CHECK_FALSE(fs::exists(f.string() + ".tmp"));
    read[c.file] = run_python(d, "surface.py", kSurfaceScript, quote(f));
  }
  for (const Case& c : cases) {
    INFO(c.file);
    const json& j = read[c.file];
    const std::string frame = surface_frame_name(c.frame);
    // Header names the frame the way Slicer looks for it; psmesh's own reader agrees.
    CHECK(j["header"].get<std::string>().find("SPACE=" + frame) != std::string::npos);
    CHECK(read_surface_frame(d / c.file) == c.frame);
    // Counts (meshio merges STL facet corners by position: 642 distinct points).
    CHECK(j["points"].size() == 642);
    CHECK(j["triangles"].size() == 1280);
    // Winding of the file as meshio reads it encloses a positive volume in either frame (RAS is a proper rotation).
    CHECK(j["winding_volume"].get<double>() == Approx(volume).epsilon(1e-5));
    const bool exact_index = fs::path(c.file).extension() != ".stl";
    const double tol = fs::path(c.file).extension() == ".obj" ? 1e-6 : 1e-4;  // %.9g text vs float32
    if (exact_index) {
      for (std::size_t t = 0; t < m.triangles.size(); ++t)
        for (int k = 0; k < 3; ++k) REQUIRE(j["triangles"][t][k].get<std::int32_t>() == m.triangles[t][k]);
      for (std::size_t i = 0; i < m.vertices_lps_mm.size(); ++i) {
        const Vec3 e = lps_to_frame(m.vertices_lps_mm[i], c.frame);
        for (int a = 0; a < 3; ++a) REQUIRE(std::abs(j["points"][i][a].get<double>() - e[a]) <= tol);
      }
    }
    if (fs::path(c.file).extension() == ".stl") {
      CHECK(j["stl_facets"] == 1280);
      CHECK(j["header"].get<std::string>().rfind("solid", 0) != 0);
      CHECK(j["normal_len_min"].get<double>() == Approx(1.0).epsilon(1e-6));
      CHECK(j["normal_len_max"].get<double>() == Approx(1.0).epsilon(1e-6));
      CHECK(j["normal_vs_winding_min_cos"].get<double>() > 0.9999);             // stored normal = winding normal
      CHECK(j["normal_volume"].get<double>() == Approx(volume).epsilon(1e-5));  // outward: positive volume
    }
  }
  // RAS = LPS with x and y negated, file against file (exact: negation does not change the digits or the float).
  for (const std::string ext : {".obj", ".ply", ".stl"}) {
    INFO(ext);
    const json& a = read["s_lps" + ext];
    const json& b = read["s_ras" + ext];
    std::multiset<std::array<double, 3>> lps, ras;
    for (const auto& p : a["points"]) lps.insert({-p[0].get<double>(), -p[1].get<double>(), p[2].get<double>()});
    for (const auto& p : b["points"]) ras.insert({p[0].get<double>(), p[1].get<double>(), p[2].get<double>()});
    CHECK(lps == ras);
  }
  CHECK(read["s_ras.obj"]["obj_vn"] == 642);
  // Errors: bad index, unwritable path.
  SurfaceMesh broken = m;
  broken.triangles[5][1] = 9999;
  CHECK_THROWS_WITH(write_obj(broken, d / "b.obj"), Catch::Contains("9999") && Catch::Contains("write_obj"));
  CHECK_THROWS_AS(write_stl_binary(broken, d / "b.stl"), InvalidInput);
  CHECK_THROWS_AS(write_surface_ply(m, d / "no_such_dir" / "s.ply"), OutputError);
  CHECK_THROWS_AS(read_surface_frame(d / "missing.obj"), InputNotFound);
}

// ---------------------------------------------------------------------------------------------------------------------
// SOFA

namespace {

//! SOFA components used by psmesh's scenes, their plugin (the "Target" of the component in SOFA's documentation) and
//! the data / attribute names the writer may use. Where each name was found:
//!  * sofa-framework/doc components/*.md (generated component pages: Target module and Data tables):
//!    io/mesh/meshgmshloader.md (filename, scale3d; parent MeshLoader), mass/diagonalmass.md (massDensity, totalMass),
//!    constraint/projective/fixedprojectiveconstraint.md (indices), solidmechanics/fem/elastic/
//!    tetrahedronfemforcefield.md (youngModulus, poissonRatio, method "small"/"large"/"polar"/"svd").
//!  * sofa-framework/sofa examples: examples/Demos/liver.scn and examples/Component/IO/Mesh/LiverUseNewLoaders.scn
//!    (MeshGmshLoader + TetrahedronSetTopologyContainer src=@loader + MechanicalObject + DiagonalMass +
//!    FixedProjectiveConstraint + Node Visu with OglModel + BarycentricMapping input/output, EulerImplicitSolver
//!    rayleighStiffness/rayleighMass, CGLinearSolver iterations/tolerance/threshold, RequiredPlugin comments naming the
//!    plugin of each component), examples/Component/IO/Mesh/MeshGmshLoader.scn (VisualStyle displayFlags,
//!    DefaultAnimationLoop, OglModel color), TetrahedronFEMForceField_plasticity.scn (UniformMass totalMass).
//!  * Renames: Sofa/framework/Helper/src/sofa/helper/ComponentChange.cpp: FixedConstraint ->
//!    FixedProjectiveConstraint in v24.06 (#4302), old name removed in v25.06.
//! DefaultAnimationLoop and Node belong to the simulation core (no RequiredPlugin, as in liver.scn).
struct SofaComponent {
  std::string plugin;  //!< "" = core
  std::set<std::string> attributes;
  std::set<std::string> required;
};

const std::map<std::string, SofaComponent>& sofa_components() {
  static const std::map<std::string, SofaComponent> c = {
      {"Node", {"", {"name", "dt", "gravity"}, {"name"}}},
      {"RequiredPlugin", {"", {"name", "pluginName"}, {"name"}}},
      {"DefaultAnimationLoop", {"", {"name"}, {}}},
      {"VisualStyle", {"Sofa.Component.Visual", {"name", "displayFlags"}, {"displayFlags"}}},
      {"EulerImplicitSolver", {"Sofa.Component.ODESolver.Backward", {"name", "rayleighStiffness", "rayleighMass"}, {}}},
      {"CGLinearSolver",
       {"Sofa.Component.LinearSolver.Iterative",
        {"name", "iterations", "tolerance", "threshold"},
        {"iterations", "tolerance", "threshold"}}},
      {"MeshGmshLoader", {"Sofa.Component.IO.Mesh", {"name", "filename", "scale3d"}, {"name", "filename"}}},
      {"MeshOBJLoader", {"Sofa.Component.IO.Mesh", {"name", "filename", "scale3d"}, {"name", "filename"}}},
      {"TetrahedronSetTopologyContainer", {"Sofa.Component.Topology.Container.Dynamic", {"name", "src"}, {"src"}}},
      {"TetrahedronSetGeometryAlgorithms", {"Sofa.Component.Topology.Container.Dynamic", {"name", "template"}, {}}},
      {"MechanicalObject", {"Sofa.Component.StateContainer", {"name", "template", "src"}, {"name", "src"}}},
      {"DiagonalMass", {"Sofa.Component.Mass", {"name", "massDensity", "totalMass"}, {"massDensity"}}},
      {"UniformMass", {"Sofa.Component.Mass", {"name", "totalMass", "vertexMass"}, {"totalMass"}}},
      {"TetrahedronFEMForceField",
       {"Sofa.Component.SolidMechanics.FEM.Elastic",
        {"name", "youngModulus", "poissonRatio", "method"},
        {"youngModulus", "poissonRatio", "method"}}},
      {"FixedProjectiveConstraint", {"Sofa.Component.Constraint.Projective", {"name", "indices"}, {"indices"}}},
      {"OglModel", {"Sofa.GL.Component.Rendering3D", {"name", "src", "color"}, {"name", "src"}}},
      {"BarycentricMapping", {"Sofa.Component.Mapping.Linear", {"name", "input", "output"}, {"input", "output"}}},
  };
  return c;
}

//! xml.etree parse of the scene into {tag, attrib, children}; meshio's node/tet counts of each MSH file named.
const char* kSceneScript = R"PY(
import sys, json, os
import xml.etree.ElementTree as ET
import meshio
path = sys.argv[1]
text = open(path, encoding="utf-8").read()
assert text.startswith('<?xml version="1.0"?>'), "no XML declaration"
root = ET.fromstring(text)
def tree(e):
    return {"tag": e.tag, "attrib": dict(e.attrib), "children": [tree(c) for c in e]}
msh = {}
for e in root.iter("MeshGmshLoader"):
    f = os.path.join(os.path.dirname(path), e.attrib["filename"])
    m = meshio.read(f)
    msh[e.attrib["filename"]] = {"points": len(m.points),
                                 "tets": int(sum(len(c.data) for c in m.cells if c.type == "tetra"))}
print(json.dumps({"root": tree(root), "msh": msh}))
)PY";

struct SceneCheck {
  fs::path dir;
  std::set<std::string> components_used;
  std::set<std::string> plugins;
  std::vector<const json*> bodies;  //!< the organ Nodes
};

//! Recursively checks tags, attributes and required data; collects components, plugins and body nodes.
void walk(const json& e, int depth, SceneCheck& sc) {
  const std::string tag = e["tag"];
  INFO("element <" << tag << "> at depth " << depth);
  const auto it = sofa_components().find(tag);
  REQUIRE(it != sofa_components().end());
  for (const auto& [k, v] : e["attrib"].items()) {
    INFO("attribute " << k << "=\"" << v.get<std::string>() << "\"");
    CHECK(it->second.attributes.count(k) == 1);
  }
  for (const std::string& r : it->second.required) {
    INFO("required attribute " << r);
    CHECK(e["attrib"].contains(r));
  }
  sc.components_used.insert(tag);
  if (tag == "RequiredPlugin") sc.plugins.insert(e["attrib"]["name"].get<std::string>());
  if (tag == "Node" && depth == 1) sc.bodies.push_back(&e);
  for (const auto& c : e["children"]) walk(c, depth + 1, sc);
}

const json* child(const json& node, const std::string& tag) {
  const json* found = nullptr;
  for (const auto& c : node["children"])
    if (c["tag"] == tag) {
      REQUIRE(found == nullptr);  // at most one of each component per node
      found = &c;
    }
  return found;
}

std::string attr(const json& e, const std::string& k) { return e["attrib"].value(k, std::string()); }

struct BodyFixture {
  std::string organ;
  TetMesh mesh;
  SurfaceMesh surface;
};

//! Two touching organs (liver and kidney_left halves of a 40 mm block at a realistic position), each written as its own
//! MSH and LPS OBJ into `dir`.
std::vector<BodyFixture> write_two_organs(const fs::path& dir) {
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

SofaSceneInput scene_input(const std::vector<BodyFixture>& bodies) {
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

}  // namespace

TEST_CASE("tet_region_submesh and superior_band_nodes", "[adapters][sofa]") {
  const TetMesh both = kuhn_grid(4, 10.0, {20, -60, 120}, {"liver", "kidney_left"});
  const TetMesh a = tet_region_submesh(both, 0);
  CHECK(a.tets.size() == 2 * 4 * 4 * 6);
  CHECK(a.vertices_lps_mm.size() == 3 * 5 * 5);
  CHECK(a.organs == std::vector<std::string>{"liver"});
  CHECK(tet_quality_report(a).inverted_count == 0);
  CHECK(tet_quality_report(a).total_volume_mm3 == Approx(20.0 * 40 * 40));
  const auto top = superior_band_nodes(a, 0.5);  // the z = 160 face: 3 x 5 nodes
  CHECK(top.size() == 15);
  for (std::int32_t i : top) CHECK(a.vertices_lps_mm[i][2] == Approx(160.0));
  CHECK(superior_band_nodes(a, 10.5).size() == 30);
  CHECK_THROWS_AS(tet_region_submesh(both, 7), InvalidInput);
}

TEST_CASE("SOFA scene: real XML, SOFA component and data names, files, links and numbers", "[adapters][sofa]") {
  require_python("meshio, xml.etree.ElementTree", "python3-meshio");
  const fs::path d = psm::test::fresh_dir("h3_sofa");
  const std::vector<BodyFixture> bodies = write_two_organs(d);
  const SofaSceneInput in = scene_input(bodies);
  SofaOptions opt;
  opt.fixed_band_mm = 5.0;
  const SofaSceneResult res = write_sofa_scene(in, opt, d / "scene.scn");
  REQUIRE(res.bodies.size() == 2);
  const json parsed = run_python(d, "scene.py", kSceneScript, quote(d / "scene.scn"));
  const json& root = parsed["root"];

  SceneCheck sc{d, {}, {}, {}};
  walk(root, 0, sc);
  // Root: dt and gravity parse.
  CHECK(root["tag"] == "Node");
  CHECK(numbers(attr(root, "dt")) == std::vector<double>{0.01});
  CHECK(numbers(attr(root, "gravity")) == std::vector<double>{0, 0, -9.81});
  // Plugins: exactly the modules of the components used.
  std::set<std::string> needed;
  for (const std::string& c : sc.components_used)
    if (!sofa_components().at(c).plugin.empty()) needed.insert(sofa_components().at(c).plugin);
  CHECK(sc.plugins == needed);
  CHECK(std::set<std::string>(res.required_plugins.begin(), res.required_plugins.end()) == needed);
  REQUIRE(child(root, "DefaultAnimationLoop") != nullptr);
  REQUIRE(child(root, "VisualStyle") != nullptr);

  REQUIRE(sc.bodies.size() == 2);
  for (std::size_t b = 0; b < 2; ++b) {
    const json& node = *sc.bodies[b];
    const BodyFixture& fx = bodies[b];
    const Material& mat = in.bodies[b].material;
    INFO("body " << fx.organ);
    CHECK(attr(node, "name") == fx.organ);
    for (const char* tag : {"EulerImplicitSolver", "CGLinearSolver", "MeshGmshLoader",
                            "TetrahedronSetTopologyContainer", "TetrahedronSetGeometryAlgorithms", "MechanicalObject",
                            "DiagonalMass", "TetrahedronFEMForceField", "FixedProjectiveConstraint", "Node"}) {
      INFO(tag);
      REQUIRE(child(node, tag) != nullptr);
    }
    // Loader, files, units.
    const json& loader = *child(node, "MeshGmshLoader");
    const std::string msh = attr(loader, "filename");
    CHECK(fs::is_regular_file(d / msh));
    CHECK(msh == fx.organ + ".msh");
    CHECK(numbers(attr(loader, "scale3d")) == std::vector<double>{0.001, 0.001, 0.001});
    CHECK(parsed["msh"][msh]["points"] == fx.mesh.vertices_lps_mm.size());  // meshio reads the same file
    CHECK(parsed["msh"][msh]["tets"] == fx.mesh.tets.size());
    // Links to the loader and the state.
    for (const char* tag : {"TetrahedronSetTopologyContainer", "MechanicalObject"})
      CHECK(attr(*child(node, tag), "src") == "@" + attr(loader, "name"));
    CHECK(attr(*child(node, "MechanicalObject"), "name") == "dofs");
    // Material numbers.
    const json& fem = *child(node, "TetrahedronFEMForceField");
    CHECK(numbers(attr(fem, "youngModulus"))[0] == Approx(mat.youngs_modulus_pa).epsilon(1e-8));
    CHECK(numbers(attr(fem, "poissonRatio"))[0] == Approx(mat.poisson_ratio));
    CHECK(numbers(attr(fem, "poissonRatio"))[0] < 0.5);
    CHECK(attr(fem, "method") == "large");
    CHECK(numbers(attr(*child(node, "DiagonalMass"), "massDensity"))[0] == Approx(mat.density_kg_m3));
    const json& cg = *child(node, "CGLinearSolver");
    CHECK(numbers(attr(cg, "iterations")) == std::vector<double>{25});
    CHECK(numbers(attr(cg, "tolerance"))[0] > 0);
    CHECK(numbers(attr(*child(node, "EulerImplicitSolver"), "rayleighStiffness"))[0] >= 0);
    // Fixed nodes: exactly the nodes within 5 mm of the body's top (S = LPS z), recomputed from the file.
    const TetMesh onfile = read_msh22(d / msh);
    double zmax = -1e300;
    for (const Vec3& p : onfile.vertices_lps_mm) zmax = std::max(zmax, p[2]);
    std::vector<double> expect;
    for (std::size_t i = 0; i < onfile.vertices_lps_mm.size(); ++i)
      if (onfile.vertices_lps_mm[i][2] >= zmax - 5.0) expect.push_back(static_cast<double>(i));
    CHECK(numbers(attr(*child(node, "FixedProjectiveConstraint"), "indices")) == expect);
    CHECK(res.bodies[b].fixed_nodes == expect.size());
    CHECK(expect.size() == 15);
    // Visual child: OBJ loader next to the scene, OglModel from it, mapping from the parent's state.
    const json& vis = *child(node, "Node");
    const json& obj = *child(vis, "MeshOBJLoader");
    CHECK(fs::is_regular_file(d / attr(obj, "filename")));
    CHECK(read_surface_frame(d / attr(obj, "filename")) == SurfaceFrame::LPS);
    CHECK(numbers(attr(obj, "scale3d")) == std::vector<double>{0.001, 0.001, 0.001});
    const json& ogl = *child(vis, "OglModel");
    CHECK(attr(ogl, "src") == "@" + attr(obj, "name"));
    const auto colour = numbers(attr(ogl, "color"));
    REQUIRE(colour.size() == 4);
    for (double c : colour) CHECK((c >= 0 && c <= 1));
    const json& map = *child(vis, "BarycentricMapping");
    CHECK(attr(map, "input") == "@../" + attr(*child(node, "MechanicalObject"), "name"));
    CHECK(attr(map, "output") == "@" + attr(ogl, "name"));
    // Summary: volume 20 x 40 x 40 mm, mass = density x volume.
    CHECK(res.bodies[b].volume_mm3 == Approx(32000.0));
    CHECK(res.bodies[b].mass_kg == Approx(mat.density_kg_m3 * 32000e-9));
  }

  // UniformMass variant: totalMass = density x volume (kg), and no fixed constraint with SofaFixed::None.
  SofaOptions uni;
  uni.mass = SofaMass::Uniform;
  uni.fixed = SofaFixed::None;
  write_sofa_scene(in, uni, d / "uniform.scn");
  const json p2 = run_python(d, "scene.py", kSceneScript, quote(d / "uniform.scn"));
  SceneCheck sc2{d, {}, {}, {}};
  walk(p2["root"], 0, sc2);
  CHECK(sc2.components_used.count("FixedProjectiveConstraint") == 0);
  CHECK(sc2.plugins.count("Sofa.Component.Constraint.Projective") == 0);
  REQUIRE(sc2.bodies.size() == 2);
  const json* um = child(*sc2.bodies[0], "UniformMass");
  REQUIRE(um != nullptr);
  CHECK(numbers(attr(*um, "totalMass"))[0] == Approx(in.bodies[0].material.density_kg_m3 * 32000e-9));

  // Errors.
  SofaSceneInput ras = in;
  write_obj(bodies[0].surface, d / "liver_ras.obj", {.frame = SurfaceFrame::RAS});
  ras.bodies[0].surface_obj = "liver_ras.obj";
  CHECK_THROWS_WITH(write_sofa_scene(ras, opt, d / "x.scn"), Catch::Contains("SPACE=RAS"));
  SofaSceneInput missing = in;
  missing.bodies[1].surface_obj = "nope.obj";
  CHECK_THROWS_WITH(write_sofa_scene(missing, opt, d / "x.scn"), Catch::Contains("nope.obj"));
  missing = in;
  missing.bodies[1].volume_msh = "nope.msh";
  CHECK_THROWS_AS(write_sofa_scene(missing, opt, d / "x.scn"), InputNotFound);
  write_msh22(kuhn_grid(2, 10.0, {0, 0, 0}, {"liver", "kidney_left"}), d / "both.msh");
  SofaSceneInput several = in;
  several.bodies[0].volume_msh = "both.msh";
  CHECK_THROWS_WITH(write_sofa_scene(several, opt, d / "x.scn"), Catch::Contains("several regions"));
  SofaSceneInput badmat = in;
  badmat.bodies[0].material.poisson_ratio = 0.5;
  CHECK_THROWS_WITH(write_sofa_scene(badmat, opt, d / "x.scn"), Catch::Contains("poisson_ratio"));
  SofaSceneInput badfix = in;
  badfix.bodies[0].fixed_nodes = {0, 100000};
  CHECK_THROWS_WITH(write_sofa_scene(badfix, opt, d / "x.scn"), Catch::Contains("100000"));
  CHECK_THROWS_AS(write_sofa_scene(SofaSceneInput{}, opt, d / "x.scn"), InvalidInput);
  SofaOptions baddt;
  baddt.time_step_s = 0;
  CHECK_THROWS_AS(write_sofa_scene(in, baddt, d / "x.scn"), InvalidInput);
  SofaSceneInput absolute = in;  // relative inputs are relative to the scene's folder; these are absolute
  for (SofaBody& b : absolute.bodies) b.volume_msh = d / b.volume_msh, b.surface_obj = d / b.surface_obj;
  fs::create_directories(d / "sub");
  const SofaSceneResult up = write_sofa_scene(absolute, opt, d / "sub" / "up.scn");
  CHECK(up.bodies[0].msh_file == "../liver.msh");
  CHECK(up.bodies[1].obj_file == "../kidney_left.obj");
  CHECK_THROWS_AS(write_sofa_scene(absolute, opt, d / "no_such_dir" / "x.scn"), OutputError);
  CHECK_FALSE(fs::exists(d / "x.scn"));
}

// ---------------------------------------------------------------------------------------------------------------------
// Asset manifest

namespace {

const char* kValidateScript = R"PY(
import sys, json
from jsonschema import Draft202012Validator
schema = json.load(open(sys.argv[1]))
Draft202012Validator.check_schema(schema)
v = Draft202012Validator(schema)
out = {}
for f in sys.argv[2:]:
    errs = sorted(v.iter_errors(json.load(open(f))), key=lambda e: list(e.path))
    out[f] = ["/".join(str(p) for p in e.path) + ": " + e.message for e in errs]
print(json.dumps(out))
)PY";

//! Independent check of the manifest's file list: existence, size (os.path.getsize) and SHA-256 (hashlib), and the
//! folder's files that are not listed.
const char* kFilesScript = R"PY(
import sys, json, os, hashlib
folder, manifest = sys.argv[1], json.load(open(sys.argv[2]))
problems, listed = [], set()
for f in manifest["files"]:
    p = os.path.join(folder, f["path"]); listed.add(f["path"])
    if not os.path.isfile(p): problems.append(f["path"] + ": missing"); continue
    if os.path.getsize(p) != f["bytes"]: problems.append(f["path"] + ": size")
    if hashlib.sha256(open(p, "rb").read()).hexdigest() != f["sha256"]: problems.append(f["path"] + ": sha256")
unlisted = []
for dp, dn, fn in os.walk(folder):
    for n in fn:
        r = os.path.relpath(os.path.join(dp, n), folder).replace(os.sep, "/")
        if r not in listed and r != "asset.json": unlisted.append(r)
print(json.dumps({"problems": problems, "unlisted": sorted(unlisted), "count": len(listed)}))
)PY";

std::array<double, 16> gltf_to_lps() {
  // glTF = 0.001 (x_L, z_S, -y_P)  =>  x = 1000 X, y = -1000 Z, z = 1000 Y; column-major.
  return {1000, 0, 0, 0, 0, 0, 1000, 0, 0, -1000, 0, 0, 0, 0, 0, 1};
}

}  // namespace

TEST_CASE("asset manifest validates against asset.schema.json; broken manifests fail; files match",
          "[adapters][manifest]") {
  require_python("jsonschema, json, hashlib", "python3-jsonschema");
  const fs::path d = psm::test::fresh_dir("h3_asset");
  const fs::path schema = fs::path(PSMESH_SOURCE_DIR) / "simulator_adapters" / "asset.schema.json";
  REQUIRE(fs::is_regular_file(schema));
  const std::vector<BodyFixture> bodies = write_two_organs(d);
  write_sofa_scene(scene_input(bodies), {}, d / "scene.scn");
  fs::create_directories(d / "lod");
  write_stl_binary(bodies[0].surface, d / "liver_ras.stl", {.frame = SurfaceFrame::RAS});
  write_surface_ply(bodies[1].surface, d / "lod" / "kidney_left_lod1.ply");
  fs::copy_file(schema, d / "asset.schema.json");
  std::ofstream(d / "report.json") << "{\"status\": \"ok\"}\n";
  std::ofstream(d / "asset.json") << "stale";  // excluded from the list by name

  AssetManifest m;
  m.exam = {.path = "/data/exam/ct_abdomen.nrrd",
            .name = "ct_abdomen.nrrd",
            .sha256 = sha256_hex("exam bytes"),
            .series_instance_uid = "1.2.840.113619.2.55.3.604688119",
            .study_instance_uid = ""};
  m.gltf_to_lps_mm = gltf_to_lps();
  for (const BodyFixture& b : bodies) {
    OrganManifest o;
    o.name = b.organ;
    o.colour_rgba = {0.6f, 0.2f, 0.1f, 1.0f};
    o.material = lookup_material(b.organ).material;
    o.surface = surface_stats(b.surface);
    o.tet = tet_stats(b.mesh, -1);
    o.lods = {{.level = 0,
               .vertices = static_cast<std::int64_t>(b.surface.vertices_lps_mm.size()),
               .triangles = static_cast<std::int64_t>(b.surface.triangles.size()),
               .file = b.organ + ".obj",
               .gltf_mesh = b.organ}};
    m.organs.push_back(o);
  }
  m.files = hash_asset_files(d, {.exclude = {"asset.json"}, .organs = {"liver", "kidney_left"}});
  write_asset_manifest(m, d / "asset.json");

  // Statistics are the real ones: 20 x 40 x 40 mm halves, closed boxes.
  CHECK(m.organs[0].surface.volume_ml == Approx(32.0));
  CHECK(m.organs[0].surface.area_mm2 == Approx(2 * (20.0 * 40 + 20.0 * 40 + 40.0 * 40)));
  CHECK(m.organs[0].surface.watertight);
  CHECK(m.organs[0].tet->tets == 192);
  CHECK(m.organs[0].tet->nodes == 75);
  CHECK(m.organs[0].tet->min_dihedral_deg == Approx(45.0));  // Kuhn cube tets: 45, 60 and 90 degree dihedrals
  CHECK(m.organs[0].tet->max_radius_edge == Approx(std::sqrt(3.0) / 2.0));
  // Inferred roles, organs and frames.
  std::map<std::string, ManifestFile> by;
  for (const ManifestFile& f : m.files) by[f.path] = f;
  CHECK(by.count("asset.json") == 0);
  CHECK(by.at("liver.msh").role == "volume-msh22");
  CHECK(by.at("liver.msh").organ == "liver");
  CHECK(by.at("kidney_left.obj").organ == "kidney_left");
  CHECK(by.at("kidney_left.obj").frame == "LPS");
  CHECK(by.at("liver_ras.stl").role == "surface-stl");
  CHECK(by.at("liver_ras.stl").frame == "RAS");
  CHECK(by.at("liver_ras.stl").organ == "liver");
  CHECK(by.at("lod/kidney_left_lod1.ply").organ == "kidney_left");
  CHECK(by.at("scene.scn").role == "sofa-scene");
  CHECK(by.at("scene.scn").organ.empty());
  CHECK(by.at("asset.schema.json").role == "schema");
  CHECK(by.at("report.json").role == "report");
  CHECK(by.at("liver.obj").bytes == fs::file_size(d / "liver.obj"));
  CHECK(by.at("liver.obj").sha256 == sha256_file(d / "liver.obj"));

  // Broken variants of the written manifest.
  const json good = json::parse(psm::test::read_file(d / "asset.json"));
  std::vector<std::pair<std::string, json>> broken;
  const auto variant = [&](const std::string& name, const std::function<void(json&)>& edit) {
    json j = good;
    edit(j);
    broken.emplace_back(name, j);
  };
  variant("missing_sha", [](json& j) { j["files"][0].erase("sha256"); });
  variant("short_sha", [](json& j) { j["files"][1]["sha256"] = "abc123"; });
  variant("negative_bytes", [](json& j) { j["files"][0]["bytes"] = -1; });
  variant("unknown_role", [](json& j) { j["files"][0]["role"] = "mystery"; });
  variant("parent_path", [](json& j) { j["files"][0]["path"] = "../secret.obj"; });
  variant("absolute_path", [](json& j) { j["files"][0]["path"] = "/etc/passwd"; });
  variant("poisson_half", [](json& j) { j["organs"][0]["material"]["poisson_ratio"] = 0.5; });
  variant("lod_not_zero_first", [](json& j) { j["organs"][0]["lods"][0]["level"] = 1; });
  variant("no_organs", [](json& j) { j["organs"] = json::array(); });
  variant("matrix_15", [](json& j) { j["frames"]["gltf"]["gltf_to_lps_mm"].erase(15); });
  variant("bad_time", [](json& j) { j["created_utc"] = "yesterday"; });
  variant("extra_key", [](json& j) { j["surprise"] = true; });
  variant("colour_range", [](json& j) { j["organs"][1]["colour_rgba"][0] = 2.0; });
  variant("world_ras", [](json& j) { j["frames"]["world"]["name"] = "RAS"; });
  variant("no_exam_hash", [](json& j) { j["source_exam"].erase("sha256"); });
  std::string args = quote(d / "asset.json");
  for (const auto& [name, j] : broken) {
    std::ofstream(d / ("broken_" + name + ".json")) << j.dump(2);
    args += " " + quote(d / ("broken_" + name + ".json"));
  }
  const json verdict = run_python(d, "validate.py", kValidateScript, quote(schema) + " " + args);
  {
    INFO("asset.json: " << verdict[(d / "asset.json").string()].dump());
    CHECK(verdict[(d / "asset.json").string()].empty());
  }
  for (const auto& [name, j] : broken) {
    INFO("broken_" << name);
    CHECK_FALSE(verdict[(d / ("broken_" + name + ".json")).string()].empty());
  }

  // Every listed file exists with the listed size and hash; every other file is listed (Python's view), and the C++
  // check agrees. Changing one byte is caught by both.
  for (const auto& [name, j] : broken) fs::remove(d / ("broken_" + name + ".json"));
  fs::remove(d / "validate.py");
  const fs::path scripts = psm::test::fresh_dir("h3_asset_scripts");  // outside the asset folder
  json files = run_python(scripts, "files.py", kFilesScript, quote(d) + " " + quote(d / "asset.json"));
  CHECK(files["problems"].empty());
  CHECK(files["unlisted"].empty());
  CHECK(files["count"] == m.files.size());
  CHECK(check_asset_files(m, d).empty());
  std::ofstream(d / "liver.obj", std::ios::app) << "# edited\n";
  files = run_python(scripts, "files.py", kFilesScript, quote(d) + " " + quote(d / "asset.json"));
  CHECK(files["problems"] == json::array({"liver.obj: size", "liver.obj: sha256"}));
  const auto problems = check_asset_files(m, d);
  REQUIRE(problems.size() == 1);
  CHECK(problems[0].find("liver.obj") != std::string::npos);

  // The writer refuses what the schema would reject.
  AssetManifest bad = m;
  bad.gltf_to_lps_mm = {};
  CHECK_THROWS_WITH(to_json(bad), Catch::Contains("gltf_to_lps_mm"));
  bad = m;
  bad.files[0].sha256 = "xyz";
  CHECK_THROWS_WITH(to_json(bad), Catch::Contains("sha256"));
  bad = m;
  bad.files[0].path = "../x";
  CHECK_THROWS_AS(to_json(bad), InvalidInput);
  bad = m;
  bad.organs.clear();
  CHECK_THROWS_AS(to_json(bad), InvalidInput);
  bad = m;
  bad.organs[0].lods.clear();
  CHECK_THROWS_WITH(to_json(bad), Catch::Contains("LOD0"));
  bad = m;
  bad.created_utc = "2024-01-01 10:00";
  CHECK_THROWS_WITH(to_json(bad), Catch::Contains("created_utc"));
  bad = m;
  bad.files[0].organ = "spleen";
  CHECK_THROWS_WITH(to_json(bad), Catch::Contains("spleen"));
  CHECK_THROWS_AS(write_asset_manifest(m, d / "no_such_dir" / "asset.json"), OutputError);
  CHECK_THROWS_AS(hash_asset_files(d / "missing"), InputNotFound);
  const auto j = to_json(m);
  CHECK(std::regex_match(j["created_utc"].get<std::string>(), std::regex(R"(\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}Z)")));
  CHECK(j["generator"]["version"] == PSMESH_VERSION);
  CHECK(j["source_exam"].contains("series_instance_uid"));
  CHECK_FALSE(j["source_exam"].contains("study_instance_uid"));
}
