// glTF export checked by third-party clients (tests/clients/, install: npm ci --prefix tests/clients): the Khronos
// glTF validator (npm gltf-validator) on every .glb, and three.js (GLTFLoader + DRACOLoader) rendering the Draco .glb
// in headless Chromium (Debian's /usr/bin/chromium driven by playwright-core). A missing node, client or browser FAILS
// with the install instruction.
#include <tiny_gltf.h>

#include <catch2/catch.hpp>
#include <random>

#include "support/gltf_test_fixtures.h"
#include "pipeline/errors.h"

using namespace psm;
// Inside the fixture family's namespace (not a using-directive): the suites are compiled as unity batches.
namespace psm::gltf_test {

// ================================================================================================================ (2)

TEST_CASE("glTF: every .glb, with and without Draco, passes the Khronos validator", "[export][gltf][client]") {
  const fs::path dir = psm::test::fresh_dir("gltf_validator");
  for (const Family& f : fixtures())
    for (const bool draco : {false, true})
      for (const bool normals : {true, false}) {
        const fs::path file = dir / (f.name + (draco ? "_draco" : "") + (normals ? "" : "_nonormals") + ".glb");
        const GltfResult r = write_glb(f.organs, {}, provenance(), {.normals = normals, .draco = draco}, file);
        REQUIRE(fs::file_size(file) == r.file_bytes);
        const json rep = validate(file);
        INFO(file.filename().string() << ": " << rep["issues"].dump(1).substr(0, 3000));
        CHECK(rep["issues"]["numErrors"] == 0);
        std::size_t triangles = 0, vertices = 0;
        for (const SurfaceMesh& m : f.organs) triangles += m.triangles.size(), vertices += m.vertices_lps_mm.size();
        CHECK(rep["info"]["drawCallCount"] == f.organs.size());
        // No warnings, and the validator's counts are ours (with Draco: the accessor counts of the decoded data,
        // which for these manifold fixtures are the input counts).
        CHECK(rep["issues"]["numWarnings"] == 0);
        CHECK(rep["info"]["totalTriangleCount"] == triangles);
        CHECK(rep["info"]["totalVertexCount"] == vertices);
        if (!draco) {
          CHECK(rep["issues"]["messages"].empty());
        } else {
          // gltf-validator 2.0.0-dev.3.10 does not implement KHR_draco_mesh_compression (the test below decodes the
          // buffers with Draco instead). The only remarks allowed are infos saying so: the extension is unsupported and
          // the Draco bufferViews look unused to it.
          const Glb g = parse_glb(file);
          std::set<std::string> draco_views;
          for (const json& mesh : g.gltf["meshes"])
            draco_views.insert(
                "/bufferViews/" +
                std::to_string(
                    mesh["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]["bufferView"].get<int>()));
          for (const json& msg : rep["issues"]["messages"]) {
            INFO(msg.dump());
            CHECK(msg["severity"] == 2);
            const bool unsupported = msg["code"] == "UNSUPPORTED_EXTENSION" && msg["pointer"] == "/extensionsUsed/0";
            const bool draco_view = msg["code"] == "UNUSED_OBJECT" && draco_views.count(msg["pointer"]);
            CHECK((unsupported || draco_view));
          }
        }
      }
}

// ================================================================================================================ (5)

TEST_CASE("glTF: three.js renders the Draco .glb in headless Chromium where the LPS input projects",
          "[export][gltf][client][browser]") {
  require_client("three");
  require_client("playwright-core");
  if (!fs::exists("/usr/bin/chromium")) FAIL("/usr/bin/chromium not found: apt-get install chromium");
  const fs::path dir = psm::test::fresh_dir("gltf_render");
  // Icosphere liver plus the two touching spheres, seen from anterior.
  std::vector<SurfaceMesh> organs = {icosphere({60, -20, 150}, 40, 3, "liver")};
  const std::vector<Family> families = fixtures();
  for (SurfaceMesh m : families[1].organs) {
    for (Vec3& p : m.vertices_lps_mm) p = p + Vec3{-60, 0, 90};  // above the liver
    organs.push_back(m);
  }
  const int W = 400, H = 300;
  const double half_w = 0.15, half_h = half_w * H / W;  // metres
  double lo[2] = {1e9, 1e9}, hi[2] = {-1e9, -1e9};
  for (const SurfaceMesh& m : organs)
    for (const Vec3& p : m.vertices_lps_mm) {
      const Vec3 g = lps_mm_to_gltf(p);
      for (int a = 0; a < 2; ++a) lo[a] = std::min(lo[a], g[a]), hi[a] = std::max(hi[a], g[a]);
    }
  const double cx = 0.5 * (lo[0] + hi[0]) + 0.01, cy = 0.5 * (lo[1] + hi[1]) - 0.005;  // off-centre on purpose
  // Probe the pixel at each organ's projected centre: its material (pure red, green, blue) must be the one seen
  // there, which catches swapped materials and mirrored axes.
  const std::vector<OrganLook> looks = {{.organ = "liver", .base_color_rgba = {0.8f, 0, 0, 1}},
                                        {.organ = "kidney_left", .base_color_rgba = {0, 0.8f, 0, 1}},
                                        {.organ = "spleen", .base_color_rgba = {0, 0, 0.8f, 1}}};
  json probes = json::array();
  for (const SurfaceMesh& m : organs) {
    Vec3 c{0, 0, 0};
    for (const Vec3& p : m.vertices_lps_mm) c = c + (1.0 / m.vertices_lps_mm.size()) * p;
    const Vec3 g = lps_mm_to_gltf(c);
    probes.push_back({static_cast<int>((g[0] - cx + half_w) / (2 * half_w) * W),
                      static_cast<int>((half_h - (g[1] - cy)) / (2 * half_h) * H)});
  }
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
                     {"probes", probes}};
  // Predicted bbox: the pixels whose centres the projected vertices' extremes span.
  const double px0 = (lo[0] - cx + half_w) / (2 * half_w) * W, px1 = (hi[0] - cx + half_w) / (2 * half_w) * W;
  const double py0 = (half_h - (hi[1] - cy)) / (2 * half_h) * H, py1 = (half_h - (lo[1] - cy)) / (2 * half_h) * H;
  const std::array<double, 4> predicted = {std::round(px0), std::round(py0), std::round(px1) - 1, std::round(py1) - 1};

  std::map<bool, json> results;
  for (const bool draco : {true, false}) {
    const fs::path glb = dir / (draco ? "organs_draco.glb" : "organs.glb");
    write_glb(organs, looks, provenance(), {.draco = draco}, glb);
    const fs::path png = dir / (draco ? "organs_draco.png" : "organs.png");
    std::string arg = view.dump();
    const json r = run_json("render_glb.mjs", glb.string() + " " + png.string() + " --view '" + arg + "'",
                            dir / (draco ? "render_draco.json" : "render.json"));
    INFO((draco ? "Draco: " : "plain: ") << r.dump());
    CHECK(r["errors"].empty());
    REQUIRE(r["width"] == W);
    REQUIRE(r["height"] == H);
    CHECK(fs::file_size(png) > 1000);
    REQUIRE(r["meshes"].size() == organs.size());
    for (std::size_t o = 0; o < organs.size(); ++o) {
      CHECK(r["meshes"][o]["name"] == organs[o].organ);
      CHECK(r["meshes"][o]["triangles"] == organs[o].triangles.size());
    }
    REQUIRE(r["probes_rgba"].size() == organs.size());
    for (std::size_t o = 0; o < organs.size(); ++o) {
      const auto rgba = r["probes_rgba"][o].get<std::vector<int>>();
      INFO(organs[o].organ << " centre pixel " << r["probes_rgba"][o].dump());
      CHECK(rgba[o] > 100);                       // its own channel is lit
      CHECK(rgba[(o + 1) % 3] < 0.35 * rgba[o]);  // the other two much less (white ambient + specular: ~0.27)
      CHECK(rgba[(o + 2) % 3] < 0.35 * rgba[o]);
    }
    REQUIRE(r["bbox_px"].is_array());
    const int n = r["nonbackground_pixels"];
    const double bbox_area = (predicted[2] - predicted[0] + 1) * (predicted[3] - predicted[1] + 1);
    // Three discs of radius 40 mm in a bbox of 160 mm x 170 mm cover ~ 3 pi 40^2 / (160 170) = 55 %.
    const double r_px = 0.040 / (2 * half_w) * W;
    const double discs_px = 3 * M_PI * r_px * r_px;
    CHECK(n > 0.1 * W * H);
    CHECK(n > 0.9 * discs_px);
    CHECK(n < 1.01 * discs_px);
    CHECK(n < bbox_area);
    for (int k = 0; k < 4; ++k) CHECK(std::abs(r["bbox_px"][k].get<double>() - predicted[k]) <= 2.0);
    WARN((draco ? "Draco" : "plain") << " render: " << n << " pixels (discs " << discs_px << "), bbox "
                                     << r["bbox_px"].dump() << " predicted [" << predicted[0] << "," << predicted[1]
                                     << "," << predicted[2] << "," << predicted[3] << "]");
    results[draco] = r;
  }
  // Draco and plain renders agree to a pixel.
  for (int k = 0; k < 4; ++k)
    CHECK(std::abs(results[true]["bbox_px"][k].get<int>() - results[false]["bbox_px"][k].get<int>()) <= 1);
  CHECK(std::abs(results[true]["nonbackground_pixels"].get<int>() - results[false]["nonbackground_pixels"].get<int>()) <
        0.01 * results[false]["nonbackground_pixels"].get<int>());
}

}  // namespace psm::gltf_test
