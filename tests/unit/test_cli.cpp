#include <catch2/catch.hpp>

#include <fstream>

#include <nlohmann/json.hpp>

#include "pipeline/config.h"
#include "pipeline/sha256.h"
#include "stages/ingest/read_exam.h"
#include "support/test_support.h"

using namespace psm;
namespace fs = std::filesystem;

namespace {

//! A CT-like box organ (60 HU) in fat (-100 HU) in air, anisotropic voxels.
fs::path write_box_exam(const fs::path& dir) {
  Grid g;
  g.size = {50, 44, 18};
  g.spacing_mm = {0.8, 0.8, 2.0};
  g.origin_mm = {-20, -17.6, -300};
  Volume v(g, -1000.f);
  for (std::int64_t k = 1; k < 17; ++k)
    for (std::int64_t j = 3; j < 41; ++j)
      for (std::int64_t i = 3; i < 47; ++i) v.at(i, j, k) = (i > 12 && i < 38 && j > 10 && j < 34 && k > 4 && k < 13) ? 60.f : -100.f;
  write_volume(v, dir / "exam.nrrd", StoredType::Int16);
  return dir / "exam.nrrd";
}

}  // namespace

TEST_CASE("psmesh --help and run --help list every parameter with its default and unit", "[cli]") {
  const auto top = test::run_cli({"--help"});
  REQUIRE(top.exit_code == 0);
  for (const char* sub : {"run", "ingest", "preprocess", "phantom", "demo", "params"}) REQUIRE_THAT(top.out, Catch::Contains(sub));
  const auto help = test::run_cli({"run", "--help"});
  REQUIRE(help.exit_code == 0);
  Config c;
  for (auto& g : c.groups())
    for (auto& p : g.params) {
      const std::string key = "--" + g.name + "." + p.key;
      INFO(key);
      REQUIRE_THAT(help.out, Catch::Contains(key));
      if (!p.unit.empty()) REQUIRE_THAT(help.out, Catch::Contains(key + " " + p.unit));
    }
  REQUIRE_THAT(help.out, Catch::Contains("[default 10; [0, 100]]"));  // preprocess.smooth.iterations
  const auto params = test::run_cli({"params", "--json"});
  REQUIRE(params.exit_code == 0);
  REQUIRE(nlohmann::json::parse(params.out).size() >= 10);
}

TEST_CASE("psmesh run writes the work volume, seeds and a traceable report.json", "[cli]") {
  const auto dir = test::fresh_dir("cli-run");
  const auto exam = write_box_exam(dir);
  std::ofstream(dir / "cfg.json") << R"({"preprocess": {"smooth": {"iterations": 2}}})";
  const auto out = dir / "asset";
  const auto r = test::run_cli({"run", exam.string(), "--seed", "liver:0,0,-282", "--seed-frame", "RAS", "--seed",
                                "liver:-2,-2,-284", "-o", out.string(), "--config", (dir / "cfg.json").string(),
                                "--preprocess.crop.margin_mm", "6", "--progress", "lines"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  REQUIRE_THAT(r.err, Catch::Contains("[1/6] ingest") && Catch::Contains("[2/6] preprocess") &&
                          Catch::Contains("[3/6] segment") && Catch::Contains("[4/6] assemble") &&
                          Catch::Contains("[5/6] tetrahedralize") && Catch::Contains("[6/6] export"));
  REQUIRE(fs::exists(out / "work_volume.nrrd"));
  REQUIRE(fs::exists(out / "seeds" / "liver_seeds.mrk.json"));
  std::ifstream in(out / "report.json");
  const auto report = nlohmann::json::parse(in);
  REQUIRE(report["status"] == "ok");
  REQUIRE(report["inputs"][0]["role"] == "exam");
  REQUIRE(report["inputs"][0]["sha256"] == sha256_file(exam));
  REQUIRE(report["inputs"][1]["role"] == "config");
  REQUIRE(report["parameters"]["preprocess"]["smooth"]["iterations"] == 2);   // from the file
  REQUIRE(report["parameters"]["preprocess"]["crop"]["margin_mm"] == 6.0);    // from the command line
  REQUIRE(report["software"]["itk"] == "5.2.1");
  REQUIRE(report["stages"].size() == 6);
  REQUIRE(fs::exists(out / "organs.glb"));
  REQUIRE(fs::exists(out / "asset.json"));
  REQUIRE(fs::exists(out / "liver_mask.nii.gz"));
  REQUIRE(fs::exists(out / "liver_surface.ply"));
  REQUIRE(report["stages"][3]["metrics"]["organs"][0]["validation"]["closed"] == true);
  for (const auto& s : report["stages"]) {
    REQUIRE(s["status"] == "ok");
    REQUIRE(s["wall_s"].get<double>() >= 0.0);
  }
  // the RAS seed (0,0,-282) is LPS (0,0,-282) (x, y negated: -0 == 0), the second becomes (2, 2, -284)
  const auto& pts = report["stages"][0]["metrics"]["seeds"][0]["points"];
  REQUIRE(pts[1]["lps_mm"][0] == 2.0);
  // the work volume is isotropic at the smallest input spacing and lies inside the exam
  const Exam work = read_exam(out / "work_volume.nrrd", {});
  for (int a = 0; a < 3; ++a) REQUIRE(work.image.grid.spacing_mm[a] == Approx(0.8));
}

TEST_CASE("psmesh ingest converts the exam when asked and runs only the ingest stage", "[cli]") {
  const auto dir = test::fresh_dir("cli-ingest");
  const auto exam = write_box_exam(dir);
  const auto r = test::run_cli({"ingest", exam.string(), "--seed", "liver:0,0,-282", "-o", (dir / "o").string(),
                                "--output.write_exam", "true", "--quiet"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  REQUIRE(r.err.empty());
  REQUIRE(fs::exists(dir / "o" / "exam.nii.gz"));
  REQUIRE(!fs::exists(dir / "o" / "work_volume.nrrd"));
  std::ifstream in(dir / "o" / "report.json");
  REQUIRE(nlohmann::json::parse(in)["stages"].size() == 1);
}
