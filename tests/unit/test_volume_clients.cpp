// Volumetric files (export/volume_mesh_io.h) read back by third-party clients on the fixture family of
// volume_client_fixtures.h: meshio (Debian python3-meshio) and gmsh (Debian gmsh) read .msh 2.2, .msh 4.1, .vtk, .vtu,
// .mesh, .inp and TetGen files with the C++ node / tet counts, total and per-region volumes (tests/clients/*.py print
// JSON); TetGen's own reader (libtet tetgenio::load_node / load_tet / load_face) reads .node / .ele / .face; plus the
// writers' layout details and errors. A missing client is a test failure that says which Debian package to install.
// Bullet and CalculiX: test_volume_solvers.cpp.
#define TETLIBRARY
#include <tetgen.h>

#include <catch2/catch.hpp>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "export/volume_mesh_io.h"
#include "pipeline/errors.h"
#include "stages/validate/tet_quality.h"
#include "support/test_support.h"
#include "support/volume_client_fixtures.h"

using namespace psm;
// Inside the fixture family's namespace (not a using-directive): the suites are compiled as unity batches.
namespace psm::volume_test {
namespace fs = std::filesystem;

namespace {

//! Unique vertex count on each organ's boundary (outer and contact faces), from tet_quality.h (independent of the
//! writer's own face search).
std::vector<std::size_t> boundary_vertex_counts(const TetMesh& m) {
  std::vector<std::set<std::int32_t>> s(m.organs.size());
  for (const TetBoundaryFace& f : tet_boundary_faces(m)) {
    s[f.organ].insert(f.vertices.begin(), f.vertices.end());
    if (f.other_organ >= 0) s[f.other_organ].insert(f.vertices.begin(), f.vertices.end());
  }
  std::vector<std::size_t> n;
  for (const auto& x : s) n.push_back(x.size());
  return n;
}

std::size_t tets_in(const TetMesh& m, std::int32_t r) { return std::count(m.region.begin(), m.region.end(), r); }

//! Checks a {label: {"tets", "volume"}} map: label (region + offset) holds region r's count and volume.
void check_labels(const nlohmann::json& labels, const TetMesh& m, const TetQualityReport& q, int offset) {
  INFO("labels " << labels.dump());
  for (std::size_t r = 0; r < m.organs.size(); ++r) {
    const std::string key = std::to_string(r + offset);
    REQUIRE(labels.contains(key));
    CHECK(labels[key]["tets"] == tets_in(m, static_cast<std::int32_t>(r)));
    CHECK(labels[key]["volume"].get<double>() == Approx(q.region_volume_mm3[r]).epsilon(1e-9));
  }
  CHECK(labels.size() == m.organs.size());
}

}  // namespace

// ======================================================================================================== meshio, gmsh

TEST_CASE("meshio reads .msh 2.2/4.1, .vtk, .vtu, .mesh, .inp and TetGen files with the C++ counts and volumes",
          "[volclients]") {
  require_meshio();
  for (const Fixture& fx : fixtures()) {
    INFO("fixture: " << fx.name);
    const TetMesh& m = fx.mesh;
    const TetQualityReport q = tet_quality_report(m);
    REQUIRE(q.inverted_count == 0);
    const fs::path d = test::fresh_dir("volclients_meshio");
    write_msh22(m, d / "m22.msh");
    write_msh41(m, d / "m41.msh");
    write_vtk(m, d / "m.vtk");
    write_vtu(m, d / "m.vtu");
    write_medit(m, d / "m.mesh");
    write_abaqus_inp(m, d / "m.inp");
    write_tetgen(m, d / "m");
    const std::vector<std::pair<std::string, std::string>> files = {
        {"m22.msh", "gmsh"}, {"m41.msh", "gmsh"}, {"m.vtk", "vtk"},    {"m.vtu", "vtu"},
        {"m.mesh", "medit"}, {"m.inp", "abaqus"}, {"m.node", "tetgen"}};
    for (const auto& [file, format] : files) {
      INFO("file: " << file);
      const nlohmann::json j = client_json("meshio_summary.py", d / file, format);
      CHECK(j["points"] == m.vertices_lps_mm.size());
      CHECK(j["tets"] == m.tets.size());
      CHECK(j["volume"].get<double>() == Approx(q.total_volume_mm3).epsilon(1e-9));
      CHECK(j["min_volume"].get<double>() == Approx(q.volume_mm3.min).epsilon(1e-9));  // > 0: same orientation
      CHECK(j["max_volume"].get<double>() == Approx(q.volume_mm3.max).epsilon(1e-9));
      const auto& labels = j["tet_labels"];
      if (format == "gmsh") check_labels(labels["gmsh:physical"], m, q, 1);
      if (format == "vtk" || format == "vtu") check_labels(labels["region"], m, q, 0);
      if (format == "tetgen") check_labels(labels["tetgen:ref"], m, q, 0);
      if (format == "medit") check_labels(labels["medit:ref"], m, q, 1);
      if (file == "m41.msh" || format == "abaqus") {  // named groups: physical names / ELSETs
        const std::vector<std::string> names = abaqus_set_names(m);
        for (std::size_t r = 0; r < m.organs.size(); ++r) {
          const std::string set = format == "abaqus" ? names[r] : m.organs[r];
          INFO("set " << set << " in " << j["cell_sets"].dump());
          REQUIRE(j["cell_sets"].contains(set));
          CHECK(j["cell_sets"][set]["tets"] == tets_in(m, static_cast<std::int32_t>(r)));
          CHECK(j["cell_sets"][set]["volume"].get<double>() == Approx(q.region_volume_mm3[r]).epsilon(1e-9));
        }
      }
      if (format == "abaqus") {
        CHECK(j["cell_sets"]["EALL"]["tets"] == m.tets.size());
        const auto counts = boundary_vertex_counts(m);
        const std::vector<std::string> names = abaqus_set_names(m);
        for (std::size_t r = 0; r < m.organs.size(); ++r) CHECK(j["point_sets"][names[r] + "_SURFACE"] == counts[r]);
      }
      if (format == "medit") {
        // Triangles = tet_boundary_faces, outward: each organ's outer triangles plus (for organ 0) or minus (organ 1)
        // the contact triangles enclose exactly the organ's tet volume.
        const auto faces = tet_boundary_faces(m);
        CHECK(j["triangles"] == faces.size());
        const auto& tl = j["triangle_labels"]["medit:ref"];
        INFO("triangle labels " << tl.dump());
        const double contact = tl.contains("0") ? tl["0"]["enclosed_volume"].get<double>() : 0.0;
        for (std::size_t r = 0; r < m.organs.size(); ++r) {
          const double outer = tl[std::to_string(r + 1)]["enclosed_volume"].get<double>();
          CHECK(outer + (r == 0 ? contact : -contact) == Approx(q.region_volume_mm3[r]).epsilon(1e-9));
        }
      }
    }
  }
}

TEST_CASE("gmsh reads .msh 2.2/4.1, .mesh and .vtk with the C++ counts, volumes and positive Jacobians",
          "[volclients]") {
  require_gmsh();
  for (const Fixture& fx : fixtures()) {
    INFO("fixture: " << fx.name);
    const TetMesh& m = fx.mesh;
    const TetQualityReport q = tet_quality_report(m);
    const fs::path d = test::fresh_dir("volclients_gmsh");
    write_msh22(m, d / "m22.msh");
    write_msh41(m, d / "m41.msh");
    write_medit(m, d / "m.mesh");
    write_vtk(m, d / "m.vtk");
    // gmsh 4.8 does not read .vtu or Abaqus .inp (it parses them as .geo scripts and fails): meshio covers those.
    for (const std::string file : {"m22.msh", "m41.msh", "m.mesh", "m.vtk"}) {
      INFO("file: " << file);
      const nlohmann::json j = client_json("gmsh_summary.py", d / file);
      CHECK(j["gmsh_nodes"] == m.vertices_lps_mm.size());
      CHECK(j["gmsh_tets"] == m.tets.size());
      CHECK(j["tets"] == m.tets.size());
      CHECK(j["volume"].get<double>() == Approx(q.total_volume_mm3).epsilon(1e-9));
      CHECK(j["min_volume"].get<double>() == Approx(q.volume_mm3.min).epsilon(1e-9));
      // minJ of a linear tet is 6 V (printed with 3 significant digits) and positive.
      REQUIRE(j["min_jacobian"].is_number());
      CHECK(j["min_jacobian"].get<double>() > 0);
      CHECK(j["min_jacobian"].get<double>() == Approx(6 * q.volume_mm3.min).epsilon(5e-3));
      if (file != "m.vtk") {
        // .msh: physical = elementary = region + 1; .mesh: elementary = tetrahedron reference = region + 1.
        check_labels(j["elementary"], m, q, 1);
        if (file != "m.mesh") check_labels(j["physical"], m, q, 1);
      }
      if (file == "m41.msh" || file == "m22.msh")
        for (std::size_t r = 0; r < m.organs.size(); ++r)
          CHECK(j["physical_names"][std::to_string(r + 1)] == m.organs[r]);
      if (file == "m.mesh") {
        CHECK(j["gmsh_triangles"] == tet_boundary_faces(m).size());
        std::map<std::string, std::size_t> markers;
        for (const auto& f : tet_boundary_faces(m)) markers[std::to_string(f.other_organ < 0 ? f.organ + 1 : 0)]++;
        for (const auto& [k, n] : markers) CHECK(j["triangle_elementary"][k] == n);
      }
    }
  }
}

// ======================================================================================================== TetGen

namespace {

//! TetGen 1.5 throws int on errors; a failed load returns false.
template <class Fn>
int tetgen_call(Fn&& fn) {
  try {
    return fn() ? 0 : -1;
  } catch (int code) {
    return code;
  }
}

}  // namespace

TEST_CASE("TetGen's own reader (tetgenio) reads .node/.ele/.face with the same counts, coordinates and markers",
          "[volclients]") {
  for (const Fixture& fx : fixtures()) {
    INFO("fixture: " << fx.name);
    const TetMesh& m = fx.mesh;
    const fs::path d = test::fresh_dir("volclients_tetgen");
    write_tetgen(m, d / "m");
    std::string base = (d / "m").string();
    tetgenio io;
    REQUIRE(tetgen_call([&] { return io.load_node(base.data()); }) == 0);
    REQUIRE(tetgen_call([&] { return io.load_tet(base.data()); }) == 0);
    REQUIRE(tetgen_call([&] { return io.load_face(base.data()); }) == 0);
    CHECK(io.firstnumber == 0);
    REQUIRE(io.numberofpoints == static_cast<int>(m.vertices_lps_mm.size()));
    for (int i = 0; i < io.numberofpoints; ++i)
      for (int k = 0; k < 3; ++k) REQUIRE(io.pointlist[3 * i + k] == m.vertices_lps_mm[i][k]);  // %.17g: exact
    REQUIRE(io.numberoftetrahedra == static_cast<int>(m.tets.size()));
    CHECK(io.numberofcorners == 4);
    REQUIRE(io.numberoftetrahedronattributes == 1);
    std::size_t mismatched = 0;
    for (int t = 0; t < io.numberoftetrahedra; ++t) {
      for (int k = 0; k < 4; ++k) mismatched += io.tetrahedronlist[4 * t + k] != m.tets[t][k];
      mismatched += io.tetrahedronattributelist[t] != m.region[t];
    }
    CHECK(mismatched == 0);
    const auto faces = tet_boundary_faces(m);
    REQUIRE(io.numberoftrifaces == static_cast<int>(faces.size()));
    REQUIRE(io.trifacemarkerlist != nullptr);
    for (int f = 0; f < io.numberoftrifaces; ++f) {
      for (int k = 0; k < 3; ++k) mismatched += io.trifacelist[3 * f + k] != faces[f].vertices[k];
      mismatched += io.trifacemarkerlist[f] != (faces[f].other_organ < 0 ? faces[f].organ + 1 : 0);
    }
    CHECK(mismatched == 0);
  }
}

TEST_CASE("TetGen's own output orientation is psmesh's positive orientation (so .ele files need no reordering)",
          "[volclients]") {
  // A jittered point cloud tetrahedralized by libtet directly ("Q": quiet, Delaunay tets of the points).
  tetgenio in, out;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-10.0, 10.0);
  in.numberofpoints = 60;
  in.pointlist = new REAL[3 * in.numberofpoints];
  for (int i = 0; i < 3 * in.numberofpoints; ++i) in.pointlist[i] = u(rng);
  tetgenbehavior b;
  char switches[] = "Q";
  REQUIRE(b.parse_commandline(switches));
  REQUIRE(tetgen_call([&] {
            tetrahedralize(&b, &in, &out);
            return true;
          }) == 0);
  REQUIRE(out.numberoftetrahedra > 60);
  int positive = 0;
  for (int t = 0; t < out.numberoftetrahedra; ++t) {
    const int* k = out.tetrahedronlist + 4 * t;
    const auto p = [&](int c) {
      return Vec3{out.pointlist[3 * k[c]], out.pointlist[3 * k[c] + 1], out.pointlist[3 * k[c] + 2]};
    };
    positive += dot(cross(p(1) - p(0), p(2) - p(0)), p(3) - p(0)) > 0;
  }
  CHECK(positive == out.numberoftetrahedra);
}

// ======================================================================================================== writers

TEST_CASE("MSH 4.1, MEDIT and Abaqus writers: layout details, round trip, errors", "[volclients]") {
  TetMesh m = kuhn_box(2, 2, 2, 10.0, {0, 0, 0}, 0.1, [](int i, int, int) { return i; });
  m.organs = {"liver", "liver"};  // a repeated name gets a suffix in Abaqus
  const fs::path d = test::fresh_dir("volclients_writers");

  write_medit(m, d / "m.mesh");
  const TetMesh b = read_medit(d / "m.mesh");
  CHECK(b.vertices_lps_mm == m.vertices_lps_mm);
  CHECK(b.tets == m.tets);
  CHECK(b.region == m.region);
  CHECK(b.organs.empty());

  write_tetgen(m, d / "m");
  std::ifstream node(d / "m.node");
  std::string first;
  std::getline(node, first);
  CHECK(first == std::to_string(m.vertices_lps_mm.size()) + " 3 0 0");  // header first: Bullet reads no comments

  write_msh41(m, d / "m.msh");
  const std::string msh = test::read_file(d / "m.msh");
  CHECK(msh.find("$MeshFormat\n4.1 0 8\n") == 0);
  CHECK(msh.find("$Entities\n0 0 0 2\n") != std::string::npos);
  CHECK(msh.find("$Elements\n2 48 1 48\n") != std::string::npos);

  CHECK(abaqus_set_names(m) == std::vector<std::string>{"liver", "liver_1"});
  TetMesh n = m;
  n.organs = {"right kidney (upper pole)", "3rd-organ"};
  CHECK(abaqus_set_names(n) == std::vector<std::string>{"right_kidney__upper_pole_", "R_3rd_organ"});
  n.organs = {"eall", std::string(70, 'x')};
  CHECK(abaqus_set_names(n) == std::vector<std::string>{"eall_0", std::string(60, 'x')});
  n.organs = {"liver"};  // region 1 has no name
  CHECK(abaqus_set_names(n) == std::vector<std::string>{"liver", "region1"});

  write_abaqus_inp(m, d / "m.inp", {.organ_surface_node_sets = false, .organ_element_surfaces = false});
  const std::string inp = test::read_file(d / "m.inp");
  CHECK(inp.find("*HEADING\n") == 0);
  CHECK(inp.find("LPS") != std::string::npos);
  CHECK(inp.find("*ELEMENT, TYPE=C3D4, ELSET=EALL\n") != std::string::npos);
  CHECK(inp.find("*ELSET, ELSET=liver_1\n") != std::string::npos);
  CHECK(inp.find("*SURFACE") == std::string::npos);
  CHECK(inp.find("_SURFACE") == std::string::npos);
  std::istringstream lines(inp);
  std::size_t longest = 0;
  for (std::string l; std::getline(lines, l);) longest = std::max(longest, l.size());
  CHECK(longest <= 132);

  // Errors.
  CHECK_THROWS_AS(read_medit(d / "missing.mesh"), InputNotFound);
  std::ofstream(d / "bad1.mesh")
      << "MeshVersionFormatted 2\nDimension 3\nVertices\n1\n0 0 0 0\nTetrahedra\n1\n1 2 3 4 1\n";
  CHECK_THROWS_AS(read_medit(d / "bad1.mesh"), IoError);
  std::ofstream(d / "bad2.mesh") << "MeshVersionFormatted 2\nDimension 3\nBogus\n1\n";
  CHECK_THROWS_WITH(read_medit(d / "bad2.mesh"), Catch::Contains("unknown MEDIT keyword 'Bogus'"));
  std::ofstream(d / "bad3.mesh") << "MeshVersionFormatted 2\nDimension 3\nVertices\n3\n0 0 0 0\n";
  CHECK_THROWS_AS(read_medit(d / "bad3.mesh"), IoError);
  CHECK_THROWS_AS(write_msh41(m, d / "no_such_dir" / "m.msh"), OutputError);
  CHECK_THROWS_AS(write_medit(m, d / "no_such_dir" / "m.mesh"), OutputError);
  CHECK_THROWS_AS(write_abaqus_inp(m, d / "no_such_dir" / "m.inp"), OutputError);
  TetMesh broken = m;
  broken.tets[0][2] = 999;
  CHECK_THROWS_AS(write_msh41(broken, d / "x.msh"), InvalidInput);
  CHECK_THROWS_AS(write_medit(broken, d / "x.mesh"), InvalidInput);
  CHECK_THROWS_AS(write_abaqus_inp(broken, d / "x.inp"), InvalidInput);
  broken = m;
  broken.vertices_lps_mm[3][1] = std::nan("");
  CHECK_THROWS_WITH(write_abaqus_inp(broken, d / "x.inp"), Catch::Contains("vertex 3"));

  CalculixGravityDeckOptions o;
  CHECK_THROWS_WITH(write_calculix_gravity_deck(m, d / "deck.inp", o), Catch::Contains("no fixed vertices"));
  o.fixed_vertices = {0, 1000};
  CHECK_THROWS_WITH(write_calculix_gravity_deck(m, d / "deck.inp", o), Catch::Contains("fixed vertex 1000"));
  o.fixed_vertices = {0};
  CHECK_THROWS_WITH(write_calculix_gravity_deck(m, d / "deck.txt", o), Catch::Contains(".inp"));
  o.materials = {{}, {}, {}};
  CHECK_THROWS_WITH(write_calculix_gravity_deck(m, d / "deck.inp", o), Catch::Contains("3 materials for 2 regions"));
  o.materials = {{.youngs_modulus_mpa = 0}};
  CHECK_THROWS_WITH(write_calculix_gravity_deck(m, d / "deck.inp", o), Catch::Contains("Young's modulus"));
  o.materials = {{.poisson_ratio = 0.5}};
  CHECK_THROWS_WITH(write_calculix_gravity_deck(m, d / "deck.inp", o), Catch::Contains("Poisson ratio 0.5"));
  o.materials = {{.density_tonne_per_mm3 = -1}};
  CHECK_THROWS_WITH(write_calculix_gravity_deck(m, d / "deck.inp", o), Catch::Contains("density"));
  o.materials = {{}};
  o.gravity_direction_lps = {0, 0, 0};
  CHECK_THROWS_WITH(write_calculix_gravity_deck(m, d / "deck.inp", o), Catch::Contains("gravity direction"));
  o.gravity_direction_lps = {0, 3, 0};
  const CalculixDeck deck = write_calculix_gravity_deck(m, d / "deck.inp", o);
  const std::string text = test::read_file(deck.deck_file);
  CHECK(text.find("*INCLUDE, INPUT=deck_mesh.inp\n") != std::string::npos);
  CHECK(text.find("EALL, GRAV, 9810, 0, 1, 0\n") != std::string::npos);  // normalised; default posterior
  CHECK(text.find("*SOLID SECTION, ELSET=liver_1, MATERIAL=M_liver_1\n") != std::string::npos);
  CHECK(text.find("\n0.005, 0.45\n*DENSITY\n1.06e-09\n") != std::string::npos);
  CHECK(fs::exists(deck.mesh_file));
}

TEST_CASE("MSH 4.1 with an unused vertex and an empty region: meshio and gmsh keep every node and the groups",
          "[volclients]") {
  require_meshio();
  require_gmsh();
  TetMesh m;
  m.vertices_lps_mm = {{0, 0, 0}, {10, 0, 0}, {0, 10, 0}, {0, 0, 10}, {50, 50, 50}, {10, 10, 10}};
  m.tets = {{0, 1, 2, 3}, {1, 2, 3, 5}};
  m.region = {2, 0};
  m.organs = {"liver", "spleen", "gallbladder"};  // spleen has no tets; vertex 4 is unused
  const TetQualityReport q = tet_quality_report(m);
  REQUIRE(q.inverted_count == 0);
  const fs::path d = test::fresh_dir("volclients_msh41_edge");
  write_msh41(m, d / "m.msh");
  const nlohmann::json a = client_json("meshio_summary.py", d / "m.msh", "gmsh");
  CHECK(a["points"] == 6);
  CHECK(a["tets"] == 2);
  CHECK(a["volume"].get<double>() == Approx(q.total_volume_mm3).epsilon(1e-12));
  CHECK(a["cell_sets"]["liver"]["tets"] == 1);
  CHECK(a["cell_sets"]["gallbladder"]["tets"] == 1);
  CHECK(a["cell_sets"]["gallbladder"]["volume"].get<double>() == Approx(q.region_volume_mm3[2]).epsilon(1e-12));
  CHECK(a["cell_sets"]["spleen"]["tets"] == 0);
  const nlohmann::json g = client_json("gmsh_summary.py", d / "m.msh");
  CHECK(g["gmsh_nodes"] == 6);
  CHECK(g["gmsh_tets"] == 2);
  CHECK(g["physical"]["1"]["tets"] == 1);
  CHECK(g["physical"]["3"]["tets"] == 1);
  CHECK(g["physical_names"]["2"] == "spleen");
}

}  // namespace psm::volume_test
