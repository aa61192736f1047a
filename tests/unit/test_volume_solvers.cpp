// Volumetric files (export/volume_mesh_io.h) used by two simulators, on meshes of volume_client_fixtures.h:
//  * Bullet (Debian libbullet-dev: include dir /usr/include/bullet; BulletSoftBody BulletDynamics BulletCollision
//    LinearMath) builds soft bodies from the .node / .ele text and lets them hang under gravity;
//  * CalculiX (Debian calculix-ccx) solves write_calculix_gravity_deck decks: a hanging column against
//    rho g L^2 / (2 E), reactions against the weight carried by the free nodes, organs sagging plausibly, the C3D4
//    corner order (the mirrored order fails), and a hydrostatic pressure on the *SURFACE sets.
// A missing client is a test failure that says which Debian package to install.
#include <BulletSoftBody/btSoftBody.h>
#include <BulletSoftBody/btSoftBodyHelpers.h>
#include <BulletSoftBody/btSoftBodyRigidBodyCollisionConfiguration.h>
#include <BulletSoftBody/btSoftRigidDynamicsWorld.h>
#include <btBulletDynamicsCommon.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <tuple>

#include "export/volume_mesh_io.h"
#include "pipeline/errors.h"
#include "stages/validate/tet_quality.h"
#include "support/test_support.h"
#include "support/bullet_client.h"
#include "support/ccx_client.h"
#include "support/volume_client_fixtures.h"

using namespace psm;
// Inside the fixture family's namespace (not a using-directive): the suites are compiled as unity batches.
namespace psm::volume_test {
namespace fs = std::filesystem;

// ======================================================================================================== Bullet


TEST_CASE("Bullet builds a soft body from the TetGen text and hangs it under gravity without inverting a tet",
          "[volclients]") {
  for (const Fixture& fx : fixtures()) {
    INFO("fixture: " << fx.name);
    const TetMesh& m = fx.mesh;
    const fs::path d = test::fresh_dir("volclients_bullet");
    const BulletRun r = run_bullet(m, d / "m", 200);
    double extent = 0;
    for (const Vec3& a : m.vertices_lps_mm) extent = std::max(extent, norm(a - m.vertices_lps_mm[0]));
    INFO("nodes " << r.nodes << ", tetras " << r.tetras << ", links " << r.links << ", faces " << r.faces << ", fixed "
                  << r.fixed << ", max displacement " << r.max_displacement_mm << " mm, mean free dz "
                  << r.mean_free_dz_mm << " mm, min volume ratio " << r.min_volume_ratio << ", extent " << extent);
    WARN("Bullet " << fx.name << ": " << r.nodes << " nodes (" << r.fixed << " fixed), " << r.tetras << " tetras, "
                   << r.links << " links, " << r.faces << " faces; after 200 x 1/240 s: max displacement "
                   << r.max_displacement_mm << " mm, mean free dz " << r.mean_free_dz_mm << " mm, min volume ratio "
                   << r.min_volume_ratio << ", inverted " << r.inverted);
    REQUIRE(r.nodes == static_cast<int>(m.vertices_lps_mm.size()));
    REQUIRE(r.tetras == static_cast<int>(m.tets.size()));
    CHECK(r.max_initial_offset_mm < 1e-5 * extent);  // Bullet parses zero-based points (as floats) where they belong
    CHECK(r.fixed > 0);
    CHECK(r.finite);
    CHECK(r.inverted == 0);
    CHECK(r.max_fixed_displacement_mm == 0);
    CHECK(r.max_displacement_mm < 0.5 * extent);
    // Gravity did something, downwards: 1 um is > 100 x the float rounding of Bullet's positions (~1e-5 mm at 100 mm).
    CHECK(r.max_displacement_mm > 1e-3);
    CHECK(r.mean_free_dz_mm < -1e-4);
  }
}

// ======================================================================================================== CalculiX


TEST_CASE("CalculiX: a column hanging under gravity sags rho g L^2 / (2 E); reactions carry the weight",
          "[volclients][ccx]") {
  require_ccx();
  // 10 x 10 x 100 mm column, 4 x 4 x 40 Kuhn cubes of 2.5 mm, clamped at the top (z = 100), gravity -z. nu = 0 makes
  // the 1-D solution exact in 3-D: u_z(z) = -rho g (L^2 - z^2) / (2 E), zero lateral displacement.
  TetMesh m = kuhn_box(
      4, 4, 40, 2.5, {0, 0, 0}, 0.0, [](int, int, int) { return 0; }, Kuhn::Mirrored);
  m.organs = {"column"};
  REQUIRE(tet_quality_report(m).inverted_count == 0);
  REQUIRE(tet_quality_report(m).total_volume_mm3 == Approx(10 * 10 * 100).epsilon(1e-12));
  REQUIRE(tet_boundary_faces(m).size() == 2 * (2 * 16 + 4 * 160));  // conforming: only the outer squares, 2 each
  const double L = 100, E = 0.005, rho = 1.06e-9, g = 9810;         // MPa (5 kPa), t/mm^3, mm/s^2
  const std::vector<bool> fixed = top_vertices(m, 0.0);
  CalculixGravityDeckOptions o;
  o.materials = {{.youngs_modulus_mpa = E, .poisson_ratio = 0.0, .density_tonne_per_mm3 = rho}};
  o.fixed_vertices = indices_of(fixed);
  o.gravity_direction_lps = {0, 0, -1};
  const fs::path d = test::fresh_dir("volclients_ccx_column");
  const CalculixDeck deck = write_calculix_gravity_deck(m, d / "column.inp", o);
  CHECK(deck.mesh_file == d / "column_mesh.inp");
  CHECK(deck.region_sets == std::vector<std::string>{"column"});
  const CcxResult r = run_ccx(d, deck.job);
  INFO(r.log.substr(r.log.size() > 3000 ? r.log.size() - 3000 : 0));
  REQUIRE(r.exit_code == 0);
  CHECK(r.log.find("Job finished") != std::string::npos);
  CHECK(r.log.find("nonpositive jacobian") == std::string::npos);
  REQUIRE(r.u.size() == m.vertices_lps_mm.size());
  const SagCheck s = sag(m, fixed, r);
  CHECK(s.finite);
  CHECK(s.max_fixed_u_mm == 0);
  CHECK(s.moving_free_nodes == s.free_nodes);
  const double analytic = rho * g * L * L / (2 * E);
  double worst_rel = 0, max_lateral = 0;
  for (const auto& [id, u] : r.u) {
    const double z = m.vertices_lps_mm[id - 1][2];
    worst_rel = std::max(worst_rel, std::abs(u[2] + rho * g * (L * L - z * z) / (2 * E)) / analytic);
    max_lateral = std::max(max_lateral, std::hypot(u[0], u[1]));
  }
  WARN("ccx column: max |u| " << s.max_u_mm << " mm vs analytic rho g L^2/(2E) = " << analytic << " mm (ratio "
                              << s.max_u_mm / analytic << "), worst |u_z - exact| / analytic " << worst_rel
                              << ", max lateral " << max_lateral << " mm");
  CHECK(s.max_u_mm == Approx(analytic).epsilon(1e-3));
  CHECK(worst_rel < 1e-3);
  CHECK(max_lateral < 1e-3 * analytic);
  // Reactions: the clamp carries the weight that the consistent load puts on free nodes (6-7 digits in the .dat).
  REQUIRE(r.has_total_rf);
  const double expected = expected_reaction_n(m, fixed, {rho}, g);
  CHECK(r.total_rf[2] == Approx(expected).epsilon(1e-5));
  CHECK(std::abs(r.total_rf[0]) < 1e-9 * expected);
  CHECK(std::abs(r.total_rf[1]) < 1e-9 * expected);
  // Top layer (1/40 of the weight): a Kuhn tet has 3, 2 or 1 corners on the top face, 2 on average: half its load goes
  // straight into the clamp.
  CHECK(expected == Approx(rho * g * 10 * 10 * L * (1 - 1.0 / 80)).epsilon(1e-9));
}

TEST_CASE("CalculiX: the C3D4 corner order is ours; flipped tets give nonpositive Jacobians", "[volclients][ccx]") {
  require_ccx();
  TetMesh m = kuhn_box(2, 2, 2, 10.0, {0, 0, 0}, 0.1, [](int, int, int) { return 0; });
  m.organs = {"liver"};
  CalculixGravityDeckOptions o;
  o.fixed_vertices = indices_of(top_vertices(m, 0.0));
  o.gravity_direction_lps = {0, 0, -1};
  for (const bool flip : {false, true}) {
    TetMesh x = m;
    if (flip)
      for (auto& t : x.tets) std::swap(t[2], t[3]);
    const fs::path d = test::fresh_dir(flip ? "volclients_ccx_flip" : "volclients_ccx_noflip");
    write_calculix_gravity_deck(x, d / "job.inp", o);
    const CcxResult r = run_ccx(d, "job");
    INFO("flip " << flip << "\n" << r.log.substr(r.log.size() > 2000 ? r.log.size() - 2000 : 0));
    CHECK((r.log.find("nonpositive jacobian") != std::string::npos) == flip);
    CHECK((r.exit_code == 0) == !flip);
  }
}

TEST_CASE("CalculiX: TetGen organs sag plausibly, two materials, reactions carry the free-node weight",
          "[volclients][ccx]") {
  require_ccx();
  struct Case {
    std::string name;
    TetMesh mesh;
    std::vector<CalculixMaterial> materials;
  };
  std::vector<Case> cases;
  // A liver-sized sphere (r = 60 mm) of 5 kPa tissue, and two touching boxes of 4 and 8 kPa.
  cases.push_back({"sphere",
                   tetgen_mesh({icosphere(3, 60.0, {0, 0, 0}, "liver")}, 12.0),
                   {{.youngs_modulus_mpa = 0.005, .poisson_ratio = 0.45}}});
  cases.push_back(
      {"boxes",
       tetgen_mesh(
           {box_surface({0, 0, 0}, {2, 2, 2}, 10.0, "spleen"), box_surface({2, 0, 0}, {5, 2, 2}, 10.0, "left kidney")},
           4.0),
       {{.youngs_modulus_mpa = 0.004, .poisson_ratio = 0.45}, {.youngs_modulus_mpa = 0.008, .poisson_ratio = 0.45}}});
  for (const Case& c : cases) {
    INFO("case " << c.name << ": " << c.mesh.tets.size() << " tets");
    const TetMesh& m = c.mesh;
    const std::vector<bool> fixed = top_vertices(m, 0.1);
    CalculixGravityDeckOptions o;
    o.materials = c.materials;
    o.fixed_vertices = indices_of(fixed);
    o.gravity_direction_lps = {0, 0, -1};
    const fs::path d = test::fresh_dir("volclients_ccx_" + c.name);
    const CalculixDeck deck = write_calculix_gravity_deck(m, d / "sag.inp", o);
    const CcxResult r = run_ccx(d, deck.job);
    INFO(r.log.substr(r.log.size() > 3000 ? r.log.size() - 3000 : 0));
    REQUIRE(r.exit_code == 0);
    CHECK(r.log.find("Job finished") != std::string::npos);
    REQUIRE(r.u.size() == m.vertices_lps_mm.size());
    const SagCheck s = sag(m, fixed, r);
    CHECK(s.finite);
    CHECK(s.max_fixed_u_mm == 0);
    CHECK(s.moving_free_nodes == s.free_nodes);
    // Order of magnitude: a column of the body's height H hanging from its top sags rho g H^2 / (2 E_min); a clamped
    // bulky body sags less, but not orders of magnitude less.
    double zmin = 1e300, zmax = -1e300, emin = 1e300;
    for (const Vec3& p : m.vertices_lps_mm) zmin = std::min(zmin, p[2]), zmax = std::max(zmax, p[2]);
    for (const auto& mat : c.materials) emin = std::min(emin, mat.youngs_modulus_mpa);
    const double H = zmax - zmin, column = 1.06e-9 * 9810 * H * H / (2 * emin);
    WARN("ccx " << c.name << ": " << m.tets.size() << " tets, max sag " << s.max_u_mm << " mm, column estimate "
                << column << " mm (ratio " << s.max_u_mm / column << "), total RF " << r.total_rf[2] << " N");
    CHECK(s.max_u_mm < 3 * column);
    CHECK(s.max_u_mm > 0.1 * column);
    REQUIRE(r.has_total_rf);
    std::vector<double> rho(m.organs.size(), 1.06e-9);
    CHECK(r.total_rf[2] == Approx(expected_reaction_n(m, fixed, rho, 9810)).epsilon(1e-5));
  }
}

TEST_CASE("CalculiX: pressure on every organ's *SURFACE gives exact hydrostatic stress (face numbering S1..S4)",
          "[volclients][ccx]") {
  require_ccx();
  // Jittered two-region grid; pressure p on both organs' element-face surfaces: on the contact faces the two cancel,
  // so the union is loaded by p on its outside and the exact solution is sigma = -p I in every element (any linear
  // mesh reproduces it). 3-2-1 supports on three corners are statically determinate: no reaction.
  TetMesh m = kuhn_box(4, 4, 4, 7.5, {0, -40, 100}, 0.15, [](int i, int, int) { return i < 2 ? 0 : 1; });
  m.organs = {"liver", "right kidney"};
  const fs::path d = test::fresh_dir("volclients_ccx_pressure");
  write_abaqus_inp(m, d / "mesh.inp");
  const auto id = [](int i, int j, int k) { return (i * 5 + j) * 5 + k + 1; };
  const std::vector<std::string> sets = abaqus_set_names(m);
  const double p = 0.001;
  std::ofstream(d / "p.inp") << "*INCLUDE, INPUT=mesh.inp\n*MATERIAL, NAME=M\n*ELASTIC\n0.005, 0.3\n"
                                "*SOLID SECTION, ELSET=EALL, MATERIAL=M\n*BOUNDARY\n"
                             << id(0, 0, 0) << ", 1, 3\n"
                             << id(4, 0, 0) << ", 2, 3\n"
                             << id(0, 4, 0) << ", 3, 3\n"
                             << "*STEP\n*STATIC\n*DSLOAD\n"
                             << sets[0] << "_FACES, P, " << p << "\n"
                             << sets[1] << "_FACES, P, " << p << "\n*EL PRINT, ELSET=EALL\nS\n*END STEP\n";
  const CcxResult r = run_ccx(d, "p");
  INFO(r.log.substr(r.log.size() > 3000 ? r.log.size() - 3000 : 0));
  REQUIRE(r.exit_code == 0);
  REQUIRE(r.stress.size() == m.tets.size());
  double worst = 0;
  for (const auto& [e, s] : r.stress)
    for (int k = 0; k < 6; ++k) worst = std::max(worst, std::abs(s[k] - (k < 3 ? -p : 0.0)));
  CHECK(worst < 1e-5 * p);
}

}  // namespace psm::volume_test
