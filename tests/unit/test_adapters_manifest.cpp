// Asset manifest: validated against simulator_adapters/asset.schema.json by python3-jsonschema (Draft 2020-12), broken
// manifests fail, every listed file exists with the listed size and SHA-256 (Python hashlib).
#include "support/adapter_fixtures.h"
#include "support/test_support.h"

using namespace psm;
// Inside the fixture family's namespace (not a using-directive): the suites are compiled as unity batches.
namespace psm::adapter_test {
namespace fs = std::filesystem;
using nlohmann::json;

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
  std::string args = shell_quote(d / "asset.json");
  for (const auto& [name, j] : broken) {
    std::ofstream(d / ("broken_" + name + ".json")) << j.dump(2);
    args += " " + shell_quote(d / ("broken_" + name + ".json"));
  }
  const json verdict = run_python(d, "validate.py", kValidateScript, shell_quote(schema) + " " + args);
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
  json files = run_python(scripts, "files.py", kFilesScript, shell_quote(d) + " " + shell_quote(d / "asset.json"));
  CHECK(files["problems"].empty());
  CHECK(files["unlisted"].empty());
  CHECK(files["count"] == m.files.size());
  CHECK(check_asset_files(m, d).empty());
  std::ofstream(d / "liver.obj", std::ios::app) << "# edited\n";
  files = run_python(scripts, "files.py", kFilesScript, shell_quote(d) + " " + shell_quote(d / "asset.json"));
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
  CHECK_FALSE(j.contains("created_utc"));  // no clock time by default: the same inputs give the same bytes
  auto stamped = m;
  stamped.created_utc = "2026-01-02T03:04:05Z";
  CHECK(to_json(stamped)["created_utc"] == "2026-01-02T03:04:05Z");
  CHECK(j["generator"]["version"] == PSMESH_VERSION);
  CHECK(j["source_exam"].contains("series_instance_uid"));
  CHECK_FALSE(j["source_exam"].contains("study_instance_uid"));
}

}  // namespace psm::adapter_test
