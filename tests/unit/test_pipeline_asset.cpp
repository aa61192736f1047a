// The asset folder of a whole `psmesh run` on the phantom, opened by the clients people load it with: the Khronos
// glTF validator, three.js in headless Chromium, meshio and gmsh, TetGen's own reader, Bullet soft bodies, CalculiX,
// a JSON Schema validator and an XML parser for the SOFA scene. (The fixture families of test_export_gltf*.cpp,
// test_volume_*.cpp and test_adapters.cpp check each writer in detail; this checks what the pipeline really writes.)
#include <catch2/catch.hpp>
#include <cmath>
#include <set>
#include <sstream>

#include "export/gltf_frame.h"
#include "export/ply.h"
#include "export/volume_mesh_io.h"
#include "pipeline/sha256.h"
#include "simulator_adapters/sofa_scene.h"
#include "stages/validate/tet_quality.h"
#include "support/bullet_client.h"
#include "support/ccx_client.h"
#include "support/gltf_test_fixtures.h"
#include "support/test_support.h"
#include "support/volume_client_fixtures.h"

using namespace psm;
namespace fs = std::filesystem;
using nlohmann::json;

TEST_CASE("psmesh run on the phantom: every client loads the asset folder", "[pipeline][export][e2e]") {
  const fs::path dir = test::fresh_dir("pipeline_asset");
  REQUIRE(test::run_cli({"phantom", "-o", (dir / "sample").string(), "--progress", "none"}).exit_code == 0);
  const fs::path out = dir / "out";
  const auto r =
      test::run_cli({"run", (dir / "sample" / "phantom.nii.gz").string(), "--seeds",
                     (dir / "sample" / "liver_seeds.mrk.json").string(), "-o", out.string(), "--progress", "none"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  // One run, then one block per client (not Catch SECTIONs, which would rerun the pipeline for each).
  const json report = json::parse(test::read_file(out / "report.json"));
  const json& tet_metrics = report["stages"][4]["metrics"];
  REQUIRE(report["stages"][5]["name"] == "export");
  const TetMesh mesh = read_msh22(out / "tet" / "liver.msh");
  const TetQualityReport q = tet_quality_report(mesh);
  REQUIRE(mesh.tets.size() == tet_metrics["tets"].get<std::size_t>());

  {  // asset.json passes its JSON Schema and lists every file with its hash
    const auto [rc, text] = volume_test::run(
        "/usr/bin/python3 -c 'import json,jsonschema,sys; s=json.load(open(sys.argv[1])); "
        "jsonschema.Draft202012Validator.check_schema(s); "
        "e=list(jsonschema.Draft202012Validator(s).iter_errors(json.load(open(sys.argv[2])))); "
        "print(len(e)); [print(x.message) for x in e]' " +
        (out / "asset.schema.json").string() + " " + (out / "asset.json").string());
    INFO(text);
    REQUIRE(rc == 0);
    CHECK(text.rfind("0\n", 0) == 0);
    const json m = json::parse(test::read_file(out / "asset.json"));
    REQUIRE(m["organs"].size() == 1);
    CHECK(m["organs"][0]["name"] == "liver");
    CHECK(m["organs"][0]["tet"]["tets"] == mesh.tets.size());
    CHECK(m["organs"][0]["surface"]["watertight"] == true);
    CHECK(m["source_exam"]["sha256"] == report["inputs"][0]["sha256"]);
    std::set<std::string> listed;
    for (const json& f : m["files"]) {
      listed.insert(f["path"].get<std::string>());
      REQUIRE(fs::exists(out / f["path"].get<std::string>()));
      CHECK(fs::file_size(out / f["path"].get<std::string>()) == f["bytes"].get<std::uint64_t>());
      CHECK(sha256_file(out / f["path"].get<std::string>()) == f["sha256"]);
    }
    for (const char* f : {"organs.glb", "organs_draco.glb", "surfaces/liver.obj", "surfaces/liver.stl",
                          "surfaces/liver.ply", "tet/liver.msh", "tet/liver_msh41.msh", "tet/liver.vtu",
                          "tet/liver.vtk", "tet/liver.mesh", "tet/liver.inp", "tet/liver.node", "tet/liver.ele",
                          "sofa/organs.scn", "sofa/liver.msh", "sofa/liver.obj", "asset.schema.json"})
      CHECK(listed.count(f) == 1);
  }

  {  // both .glb pass the Khronos validator; three.js draws the Draco one where the liver is
    for (const char* f : {"organs.glb", "organs_draco.glb"}) {
      const json v = gltf_test::validate(out / f);
      INFO(f << ": " << v.dump().substr(0, 2000));
      CHECK(v["issues"]["numErrors"] == 0);
    }
    gltf_test::require_client("three");
    gltf_test::require_client("playwright-core");
    // Orthographic view from anterior onto the liver surface's bounding box (glTF metres), 2 mm pixels.
    const PlyMesh surface = read_ply(out / "liver_surface.ply");
    double lo[2] = {1e9, 1e9}, hi[2] = {-1e9, -1e9};
    for (const Vec3& p : surface.mesh.vertices_lps_mm) {
      const Vec3 g = lps_mm_to_gltf(p);
      for (int a = 0; a < 2; ++a) lo[a] = std::min(lo[a], g[a]), hi[a] = std::max(hi[a], g[a]);
    }
    const int W = 320, H = 240;
    const double half_w = 0.16, half_h = half_w * H / W;
    const double cx = 0.5 * (lo[0] + hi[0]), cy = 0.5 * (lo[1] + hi[1]);
    const json view = {{"width", W},
                       {"height", H},
                       {"position", {cx, cy, 2.0}},
                       {"look_at", {cx, cy, 0.0}},
                       {"up", {0, 1, 0}},
                       {"left", -half_w},
                       {"right", half_w},
                       {"bottom", -half_h},
                       {"top", half_h},
                       {"near", 0.1},
                       {"far", 10.0},
                       {"probes", json::array()}};
    const json rr = gltf_test::run_json(
        "render_glb.mjs",
        (out / "organs_draco.glb").string() + " " + (dir / "liver.png").string() + " --view '" + view.dump() + "'",
        dir / "render.json");
    INFO(rr.dump());
    CHECK(rr["errors"].empty());
    REQUIRE(rr["bbox_px"].is_array());
    const double px0 = (lo[0] - cx + half_w) / (2 * half_w) * W, px1 = (hi[0] - cx + half_w) / (2 * half_w) * W;
    const double py0 = (half_h - (hi[1] - cy)) / (2 * half_h) * H, py1 = (half_h - (lo[1] - cy)) / (2 * half_h) * H;
    const std::array<double, 4> predicted = {std::round(px0), std::round(py0), std::round(px1) - 1,
                                             std::round(py1) - 1};
    for (int k = 0; k < 4; ++k) CHECK(std::abs(rr["bbox_px"][k].get<double>() - predicted[k]) <= 2.0);
    CHECK(rr["nonbackground_pixels"].get<double>() > 0.4 * (px1 - px0) * (py1 - py0));
  }

  {  // meshio and gmsh read every volume format with the same counts and volume
    volume_test::require_meshio();
    for (const char* f : {"liver.msh", "liver_msh41.msh", "liver.vtk", "liver.vtu", "liver.mesh", "liver.inp"}) {
      const json s = volume_test::client_json("meshio_summary.py", out / "tet" / f);
      INFO(f << ": " << s.dump().substr(0, 500));
      CHECK(s["tets"] == mesh.tets.size());
      CHECK(s["volume"].get<double>() == Approx(q.total_volume_mm3).epsilon(1e-6));
      CHECK(s["min_volume"].get<double>() > 0);
    }
    volume_test::require_gmsh();
    for (const char* f : {"liver.msh", "liver_msh41.msh", "liver.mesh"}) {
      const json s = volume_test::client_json("gmsh_summary.py", out / "tet" / f);
      INFO(f << ": " << s.dump().substr(0, 500));
      CHECK(s["tets"] == mesh.tets.size());
      CHECK(s["volume"].get<double>() == Approx(q.total_volume_mm3).epsilon(1e-6));
    }
  }

  {  // Bullet soft body from the TetGen files: a short hang under gravity, no inverted tet
    const TetMesh t = read_tetgen(out / "tet" / "liver");
    REQUIRE(t.tets.size() == mesh.tets.size());
    fs::create_directories(dir / "bullet");
    // 240 steps of 1 ms (a quarter second), 10 position iterations (see run_bullet on the step size).
    const volume_test::BulletRun b = volume_test::run_bullet(t, dir / "bullet" / "liver", 240, 1e-3, 10);
    std::ostringstream inv;
    const std::vector<TetElementQuality> eq = tet_mesh_quality(t);
    for (std::size_t i : b.inverted_tets) inv << " " << eq[i].min_dihedral_deg;
    INFO("Bullet: max displacement " << b.max_displacement_mm << " mm, min volume ratio " << b.min_volume_ratio << ", "
                                     << b.seconds << " s; min dihedral of the inverted tets:" << inv.str());
    CHECK(b.nodes == static_cast<int>(t.vertices_lps_mm.size()));
    CHECK(b.tetras == static_cast<int>(t.tets.size()));
    CHECK(b.finite);
    CHECK(b.inverted == 0);
    CHECK(b.max_fixed_displacement_mm == 0);
    CHECK(b.mean_free_dz_mm < 0);         // it sagged (gravity along -S)
    CHECK(b.max_displacement_mm < 50.0);  // and did not explode
  }

  {  // CalculiX solves the Abaqus mesh under gravity with the superior band fixed
    volume_test::require_ccx();
    CalculixGravityDeckOptions o;
    o.fixed_vertices = superior_band_nodes(mesh, 10.0);
    o.gravity_direction_lps = {0, 0, -1};
    const fs::path d = dir / "ccx";
    fs::create_directories(d);
    const CalculixDeck deck = write_calculix_gravity_deck(mesh, d / "liver.inp", o);
    const volume_test::CcxResult c = volume_test::run_ccx(d, deck.job);
    INFO(c.log.substr(c.log.size() > 3000 ? c.log.size() - 3000 : 0));
    REQUIRE(c.exit_code == 0);
    CHECK(c.log.find("Job finished") != std::string::npos);
    REQUIRE(c.u.size() == mesh.vertices_lps_mm.size());
    std::vector<bool> fixed(mesh.vertices_lps_mm.size(), false);
    for (std::int32_t v : o.fixed_vertices) fixed[static_cast<std::size_t>(v)] = true;
    const volume_test::SagCheck s = volume_test::sag(mesh, fixed, c);
    WARN("CalculiX on the phantom liver (" << mesh.tets.size() << " tets, " << o.fixed_vertices.size()
                                           << " fixed nodes): max |u| " << s.max_u_mm << " mm");
    CHECK(s.finite);
    CHECK(s.max_fixed_u_mm == 0);
    CHECK(s.max_u_mm > 0.01);
    // A ~150 mm tall organ of 5 kPa hanging from its top: the 1-D column bound rho g L^2 / (2 E) ~ 24 mm.
    CHECK(s.max_u_mm < 3 * 1.06e-9 * 9810 * 150 * 150 / (2 * 0.005));
  }

  {  // the SOFA scene is XML whose files all exist next to it
    const auto [rc, text] = volume_test::run(
        "/usr/bin/python3 -c 'import sys,os,xml.etree.ElementTree as E; f=sys.argv[1]; r=E.parse(f).getroot(); "
        "fs=[e.get(\"filename\") for e in r.iter() if e.get(\"filename\")]; "
        "print(len(fs)); [print(x, os.path.exists(os.path.join(os.path.dirname(f), x))) for x in fs]' " +
        (out / "sofa" / "organs.scn").string());
    INFO(text);
    REQUIRE(rc == 0);
    CHECK(text.rfind("2\n", 0) == 0);  // the liver's .msh and .obj
    CHECK(text.find("False") == std::string::npos);
  }
}
