// Materials and surface formats, checked by independent readers: material lookup rules and table sanity; meshio
// (Debian python3-meshio) and numpy read OBJ / STL / PLY written in LPS and RAS (RAS = LPS with x, y negated; STL
// facet normals unit, along the winding and outward; the header names the frame as 3D Slicer writes it).
#include "support/adapter_fixtures.h"
#include "support/test_support.h"

using namespace psm;
// Inside the fixture family's namespace (not a using-directive): the suites are compiled as unity batches.
namespace psm::adapter_test {
namespace fs = std::filesystem;
using nlohmann::json;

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
    read[c.file] = run_python(d, "surface.py", kSurfaceScript, shell_quote(f));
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

}  // namespace psm::adapter_test
