// SOFA scene: parsed by Python's xml.etree (a real XML parser); every tag and attribute is checked against the list of
// SOFA components and data names below (taken from SOFA's documentation and example scenes), every filename resolves
// next to the scene (and meshio reads the MSH files), links resolve, numbers parse and match the inputs.
#include "support/adapter_fixtures.h"
#include "support/test_support.h"

using namespace psm;
// Inside the fixture family's namespace (not a using-directive): the suites are compiled as unity batches.
namespace psm::adapter_test {
namespace fs = std::filesystem;
using nlohmann::json;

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
  const json parsed = run_python(d, "scene.py", kSceneScript, shell_quote(d / "scene.scn"));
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
  const json p2 = run_python(d, "scene.py", kSceneScript, shell_quote(d / "uniform.scn"));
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

}  // namespace psm::adapter_test
