// SOFA .scn writer (see sofa_scene.h). Component and data names follow the SOFA documentation
// (sofa-framework/doc components/*.md) and the example scenes of sofa-framework/sofa; the test keeps that list.
#include "simulator_adapters/sofa_scene.h"

#include "export/atomic_file.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <map>
#include <set>

#include "export/surface_io.h"
#include "export/volume_mesh_io.h"
#include "pipeline/errors.h"
#include "psmesh/version.h"

namespace psm {
namespace {

constexpr const char* kFn = "write_sofa_scene";

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.9g", v);
  return b;
}

std::string xml_escape(const std::string& s) {
  std::string r;
  for (char c : s) {
    switch (c) {
      case '&':
        r += "&amp;";
        break;
      case '<':
        r += "&lt;";
        break;
      case '>':
        r += "&gt;";
        break;
      case '"':
        r += "&quot;";
        break;
      case '\'':
        r += "&apos;";
        break;
      default:
        r += c;
    }
  }
  return r;
}

//! Text safe inside an XML comment (no "--").
std::string comment_safe(std::string s) {
  for (std::size_t i; (i = s.find("--")) != std::string::npos;) s.replace(i, 2, "- ");
  return s;
}

std::string node_name(const std::string& organ, std::set<std::string>& used) {
  std::string n;
  for (char c : organ) n += std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
  if (n.empty() || std::isdigit(static_cast<unsigned char>(n[0]))) n = "organ_" + n;
  std::string unique = n;
  for (int k = 2; used.count(unique); ++k) unique = n + "_" + std::to_string(k);
  used.insert(unique);
  return unique;
}

//! Element writer: <Tag a="v" .../> with escaped values.
struct Xml {
  std::string out;
  void open(int depth, const std::string& tag, const std::vector<std::pair<std::string, std::string>>& attrs,
            bool self_close) {
    out += std::string(static_cast<std::size_t>(depth) * 4, ' ') + "<" + tag;
    for (const auto& [k, v] : attrs) out += " " + k + "=\"" + xml_escape(v) + "\"";
    out += self_close ? "/>\n" : ">\n";
  }
  void close(int depth, const std::string& tag) {
    out += std::string(static_cast<std::size_t>(depth) * 4, ' ') + "</" + tag + ">\n";
  }
  void comment(int depth, const std::string& text) {
    out += std::string(static_cast<std::size_t>(depth) * 4, ' ') + "<!-- " + comment_safe(text) + " -->\n";
  }
};

std::filesystem::path resolve(const std::filesystem::path& p, const std::filesystem::path& scene_dir) {
  return p.is_absolute() ? p : scene_dir / p;
}

std::string relative_to(const std::filesystem::path& target, const std::filesystem::path& scene_dir) {
  std::error_code ec;
  const auto rel =
      std::filesystem::relative(std::filesystem::absolute(target), std::filesystem::absolute(scene_dir), ec);
  return (ec || rel.empty()) ? std::filesystem::absolute(target).generic_string() : rel.generic_string();
}

double abs_tet_volume_mm3(const TetMesh& m) {
  double v = 0;
  for (const auto& t : m.tets) {
    const auto& X = m.vertices_lps_mm;
    v += std::abs(dot(cross(X[t[1]] - X[t[0]], X[t[2]] - X[t[0]]), X[t[3]] - X[t[0]])) / 6.0;
  }
  return v;
}

void check_options(const SofaOptions& o) {
  if (!(o.time_step_s > 0) || !std::isfinite(o.time_step_s))
    throw InvalidInput(std::string(kFn) + ": time_step_s = " + num(o.time_step_s) + " (must be > 0)");
  if (!all_finite(o.gravity_lps_m_s2)) throw InvalidInput(std::string(kFn) + ": gravity is not finite");
  if (o.fixed == SofaFixed::SuperiorBand && (!(o.fixed_band_mm >= 0) || !std::isfinite(o.fixed_band_mm)))
    throw InvalidInput(std::string(kFn) + ": fixed_band_mm = " + num(o.fixed_band_mm) + " (must be >= 0)");
  if (o.cg_iterations < 1)
    throw InvalidInput(std::string(kFn) + ": cg_iterations = " + std::to_string(o.cg_iterations) + " (must be >= 1)");
  for (double v : {o.rayleigh_stiffness, o.rayleigh_mass, o.cg_tolerance, o.cg_threshold})
    if (!(v >= 0) || !std::isfinite(v))
      throw InvalidInput(std::string(kFn) + ": solver parameter " + num(v) + " (must be finite and >= 0)");
}

std::string indices_text(const std::vector<std::int32_t>& idx) {
  std::string s;
  for (std::int32_t i : idx) s += (s.empty() ? "" : " ") + std::to_string(i);
  return s;
}

}  // namespace

std::vector<std::int32_t> superior_band_nodes(const TetMesh& mesh, double band_mm) {
  std::vector<char> used(mesh.vertices_lps_mm.size(), 0);
  for (const auto& t : mesh.tets)
    for (std::int32_t v : t)
      if (v >= 0 && static_cast<std::size_t>(v) < used.size()) used[v] = 1;
  double zmax = -std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < used.size(); ++i)
    if (used[i]) zmax = std::max(zmax, mesh.vertices_lps_mm[i][2]);
  std::vector<std::int32_t> out;
  for (std::size_t i = 0; i < used.size(); ++i)
    if (used[i] && mesh.vertices_lps_mm[i][2] >= zmax - band_mm) out.push_back(static_cast<std::int32_t>(i));
  return out;
}

TetMesh tet_region_submesh(const TetMesh& mesh, std::int32_t region) {
  const auto nv = static_cast<std::int64_t>(mesh.vertices_lps_mm.size());
  if (mesh.region.size() != mesh.tets.size())
    throw InvalidInput("tet_region_submesh: " + std::to_string(mesh.region.size()) + " region entries for " +
                       std::to_string(mesh.tets.size()) + " tets");
  std::vector<std::int32_t> map(mesh.vertices_lps_mm.size(), -1);
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    if (mesh.region[t] != region) continue;
    for (std::int32_t v : mesh.tets[t]) {
      if (v < 0 || v >= nv)
        throw InvalidInput("tet_region_submesh: tet " + std::to_string(t) + " has vertex index " + std::to_string(v) +
                           " out of range (" + std::to_string(nv) + " vertices)");
      map[v] = 0;
    }
  }
  TetMesh out;
  for (std::size_t i = 0; i < map.size(); ++i)
    if (map[i] == 0) {
      map[i] = static_cast<std::int32_t>(out.vertices_lps_mm.size());
      out.vertices_lps_mm.push_back(mesh.vertices_lps_mm[i]);
    }
  for (std::size_t t = 0; t < mesh.tets.size(); ++t)
    if (mesh.region[t] == region) {
      const auto& q = mesh.tets[t];
      out.tets.push_back({map[q[0]], map[q[1]], map[q[2]], map[q[3]]});
      out.region.push_back(0);
    }
  if (out.tets.empty()) throw InvalidInput("tet_region_submesh: region " + std::to_string(region) + " has no tet");
  const bool named = region >= 0 && static_cast<std::size_t>(region) < mesh.organs.size();
  out.organs = {named ? mesh.organs[region] : "region" + std::to_string(region)};
  return out;
}

SofaSceneResult write_sofa_scene(const SofaSceneInput& input, const SofaOptions& options,
                                 const std::filesystem::path& file) {
  if (input.bodies.empty()) throw InvalidInput(std::string(kFn) + ": no bodies");
  check_options(options);
  const std::filesystem::path dir = file.parent_path().empty() ? std::filesystem::path(".") : file.parent_path();

  SofaSceneResult result;
  std::set<std::string> names;
  bool any_visual = false, any_fixed = false;
  std::vector<TetMesh> meshes;
  for (const SofaBody& b : input.bodies) {
    validate_material(b.material, std::string(kFn) + " (body '" + b.name + "')");
    for (float c : b.colour_rgba)
      if (!(c >= 0.0f && c <= 1.0f))
        throw InvalidInput(std::string(kFn) + ": body '" + b.name + "' colour component " + num(c) +
                           " is outside [0, 1]");
    const std::filesystem::path msh = resolve(b.volume_msh, dir);
    TetMesh m = read_msh22(msh);
    if (m.tets.empty()) throw InvalidInput(std::string(kFn) + ": " + msh.string() + " has no tetrahedra");
    if (std::any_of(m.region.begin(), m.region.end(), [&](std::int32_t r) { return r != m.region.front(); }))
      throw InvalidInput(std::string(kFn) + ": " + msh.string() + " holds several regions; one body needs one " +
                         "organ's tets (tet_region_submesh)");
    SofaBodySummary s;
    s.node_name = node_name(b.name, names);
    s.msh_file = relative_to(msh, dir);
    if (!b.surface_obj.empty()) {
      const std::filesystem::path obj = resolve(b.surface_obj, dir);
      if (!std::filesystem::is_regular_file(obj))
        throw InvalidInput(std::string(kFn) + ": surface file " + obj.string() + " of body '" + b.name +
                           "' does not exist");
      if (read_surface_frame(obj) == SurfaceFrame::RAS)
        throw InvalidInput(std::string(kFn) + ": surface file " + obj.string() +
                           " declares SPACE=RAS; the scene needs the LPS surface (same frame as the MSH)");
      s.obj_file = relative_to(obj, dir);
      any_visual = true;
    }
    s.nodes = m.vertices_lps_mm.size();
    s.tets = m.tets.size();
    s.volume_mm3 = abs_tet_volume_mm3(m);
    s.mass_kg = b.material.density_kg_m3 * s.volume_mm3 * 1e-9;
    for (std::int32_t i : b.fixed_nodes)
      if (i < 0 || static_cast<std::size_t>(i) >= s.nodes)
        throw InvalidInput(std::string(kFn) + ": fixed node " + std::to_string(i) + " of body '" + b.name +
                           "' is out of range (" + std::to_string(s.nodes) + " nodes)");
    result.bodies.push_back(s);
    meshes.push_back(std::move(m));
  }

  // Fixed nodes per body.
  std::vector<std::vector<std::int32_t>> fixed(input.bodies.size());
  for (std::size_t i = 0; i < input.bodies.size(); ++i) {
    if (!input.bodies[i].fixed_nodes.empty()) {
      fixed[i] = input.bodies[i].fixed_nodes;
      std::sort(fixed[i].begin(), fixed[i].end());
      fixed[i].erase(std::unique(fixed[i].begin(), fixed[i].end()), fixed[i].end());
    } else if (options.fixed == SofaFixed::SuperiorBand) {
      fixed[i] = superior_band_nodes(meshes[i], options.fixed_band_mm);
    }
    result.bodies[i].fixed_nodes = fixed[i].size();
    any_fixed = any_fixed || !fixed[i].empty();
  }

  // Plugins of the components used (the "Target" module of each component in SOFA's documentation).
  std::set<std::string> plugins = {"Sofa.Component.IO.Mesh",
                                   "Sofa.Component.LinearSolver.Iterative",
                                   "Sofa.Component.Mass",
                                   "Sofa.Component.ODESolver.Backward",
                                   "Sofa.Component.SolidMechanics.FEM.Elastic",
                                   "Sofa.Component.StateContainer",
                                   "Sofa.Component.Topology.Container.Dynamic",
                                   "Sofa.Component.Visual"};
  if (any_fixed) plugins.insert("Sofa.Component.Constraint.Projective");
  if (any_visual) {
    plugins.insert("Sofa.Component.Mapping.Linear");
    plugins.insert("Sofa.GL.Component.Rendering3D");
  }
  result.required_plugins.assign(plugins.begin(), plugins.end());

  const std::string scale = "0.001 0.001 0.001";
  Xml x;
  x.out = "<?xml version=\"1.0\"?>\n";
  x.comment(0, std::string("psmesh ") + PSMESH_VERSION + " SOFA scene (SOFA v24.06 to v26.06 component names).");
  x.comment(0,
            "Units: SI (m, kg, s, N, Pa). Meshes on disk are LPS millimetres; each loader scales them by 0.001 "
            "(scale3d), so positions are metres along LPS axes (+x left, +y posterior, +z superior). youngModulus "
            "in Pa, massDensity in kg/m^3, gravity in m/s^2, dt in s.");
  const Vec3& g = options.gravity_lps_m_s2;
  x.open(
      0, "Node",
      {{"name", "root"}, {"dt", num(options.time_step_s)}, {"gravity", num(g[0]) + " " + num(g[1]) + " " + num(g[2])}},
      false);
  for (const std::string& p : result.required_plugins) x.open(1, "RequiredPlugin", {{"name", p}}, true);
  x.open(1, "DefaultAnimationLoop", {}, true);
  x.open(1, "VisualStyle", {{"displayFlags", "showVisualModels showBehaviorModels showForceFields"}}, true);
  for (std::size_t i = 0; i < input.bodies.size(); ++i) {
    const SofaBody& b = input.bodies[i];
    const SofaBodySummary& s = result.bodies[i];
    x.comment(1, "organ '" + b.name + "': " + std::to_string(s.nodes) + " nodes, " + std::to_string(s.tets) +
                     " tets, volume " + num(s.volume_mm3 / 1000.0) + " mL, mass " + num(s.mass_kg) +
                     " kg. Material: " + b.material.source);
    x.open(1, "Node", {{"name", s.node_name}}, false);
    x.open(2, "EulerImplicitSolver",
           {{"name", "ode_solver"},
            {"rayleighStiffness", num(options.rayleigh_stiffness)},
            {"rayleighMass", num(options.rayleigh_mass)}},
           true);
    x.open(2, "CGLinearSolver",
           {{"name", "linear_solver"},
            {"iterations", std::to_string(options.cg_iterations)},
            {"tolerance", num(options.cg_tolerance)},
            {"threshold", num(options.cg_threshold)}},
           true);
    x.open(2, "MeshGmshLoader", {{"name", "volume"}, {"filename", s.msh_file}, {"scale3d", scale}}, true);
    x.open(2, "TetrahedronSetTopologyContainer", {{"name", "topology"}, {"src", "@volume"}}, true);
    x.open(2, "TetrahedronSetGeometryAlgorithms", {{"name", "geometry"}, {"template", "Vec3d"}}, true);
    x.open(2, "MechanicalObject", {{"name", "dofs"}, {"template", "Vec3d"}, {"src", "@volume"}}, true);
    if (options.mass == SofaMass::Diagonal)
      x.open(2, "DiagonalMass", {{"name", "mass"}, {"massDensity", num(b.material.density_kg_m3)}}, true);
    else
      x.open(2, "UniformMass", {{"name", "mass"}, {"totalMass", num(s.mass_kg)}}, true);
    x.open(2, "TetrahedronFEMForceField",
           {{"name", "fem"},
            {"youngModulus", num(b.material.youngs_modulus_pa)},
            {"poissonRatio", num(b.material.poisson_ratio)},
            {"method", "large"}},
           true);
    if (!fixed[i].empty())
      x.open(2, "FixedProjectiveConstraint", {{"name", "fixed"}, {"indices", indices_text(fixed[i])}}, true);
    if (!s.obj_file.empty()) {
      x.open(2, "Node", {{"name", "visual"}}, false);
      x.open(3, "MeshOBJLoader", {{"name", "surface"}, {"filename", s.obj_file}, {"scale3d", scale}}, true);
      std::string colour;
      for (float c : b.colour_rgba) {
        char v[16];
        std::snprintf(v, sizeof v, "%.6g", static_cast<double>(c));  // float precision
        colour += (colour.empty() ? "" : " ") + std::string(v);
      }
      x.open(3, "OglModel", {{"name", "visual_model"}, {"src", "@surface"}, {"color", colour}}, true);
      x.open(3, "BarycentricMapping", {{"name", "visual_mapping"}, {"input", "@../dofs"}, {"output", "@visual_model"}},
             true);
      x.close(2, "Node");
    }
    x.close(1, "Node");
  }
  x.close(0, "Node");

  write_file_atomically(x.out, file);
  return result;
}

}  // namespace psm
