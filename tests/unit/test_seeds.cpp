#include <catch2/catch.hpp>

#include <cmath>
#include <fstream>

#include "pipeline/errors.h"
#include "stages/ingest/read_seeds.h"
#include "support/test_support.h"

using namespace psm;

namespace {

std::string markups(const std::string& system, const std::string& name, const std::string& points) {
  return R"({"markups": [{"type": "Fiducial", "coordinateSystem": ")" + system + R"(", "coordinateUnits": "mm",
             "name": ")" + name + R"(", "controlPoints": [)" + points + "]}]}";
}

Exam small_exam(Modality modality, float fill) {
  Grid g;
  g.size = {40, 30, 20};
  g.spacing_mm = {1.0, 1.0, 2.0};
  g.origin_mm = {-20, -15, 100};
  Exam e;
  e.image = Volume(g, fill);
  e.info.modality = modality;
  return e;
}

}  // namespace

TEST_CASE("Markups JSON: LPS kept, RAS converted, organ from the node name", "[seeds]") {
  const auto dir = test::fresh_dir("seeds-markups");
  test::write_file(dir / "lps.mrk.json",
                   markups("LPS", "liver_seeds", R"({"label": "deepest", "position": [-95.04, -167.32, 394.3]},
                                              {"label": "u", "position": [1, 2, 3], "positionStatus": "undefined"})"));
  test::write_file(dir / "ras.mrk.json", markups("RAS", "spleen", R"({"label": "a", "position": [10, 20, 30]})"));
  const SeedSet lps = read_markups_json(dir / "lps.mrk.json");
  REQUIRE(lps.size() == 1);
  REQUIRE(lps[0].organ == "liver");
  REQUIRE(lps[0].points.size() == 1);  // the undefined point is skipped
  REQUIRE(lps[0].points[0].label == "deepest");
  REQUIRE(lps[0].points[0].lps_mm == Vec3{-95.04, -167.32, 394.3});
  const SeedSet ras = read_markups_json(dir / "ras.mrk.json");
  REQUIRE(ras[0].organ == "spleen");
  REQUIRE(ras[0].points[0].lps_mm == Vec3{-10, -20, 30});
  REQUIRE(read_markups_json(dir / "ras.mrk.json", std::string("kidney"))[0].organ == "kidney");
  // round trip through the writer
  write_markups_json(ras[0], dir / "out.mrk.json");
  const SeedSet back = read_markups_json(dir / "out.mrk.json");
  REQUIRE(back[0].organ == "spleen");
  REQUIRE(back[0].points[0].lps_mm == ras[0].points[0].lps_mm);
  // a failed write names the file and the system's reason
  REQUIRE_THROWS_WITH(write_markups_json(ras[0], dir / "missing" / "out.mrk.json"),
                      Catch::Contains("cannot write seed file") && Catch::Contains("No such file or directory"));
}

TEST_CASE("Markups JSON errors", "[seeds]") {
  const auto dir = test::fresh_dir("seeds-markups-bad");
  test::write_file(dir / "nan.mrk.json", markups("LPS", "liver", R"({"label": "x", "position": [1, null, 3]})"));
  test::write_file(dir / "frame.mrk.json", markups("IJK", "liver", R"({"label": "x", "position": [1, 2, 3]})"));
  test::write_file(dir / "empty.mrk.json", markups("LPS", "liver", ""));
  test::write_file(dir / "junk.mrk.json", "{{{");
  REQUIRE_THROWS_AS(read_markups_json(dir / "nan.mrk.json"), InvalidSeeds);
  REQUIRE_THROWS_WITH(read_markups_json(dir / "frame.mrk.json"), Catch::Contains("unknown coordinate system 'IJK'"));
  REQUIRE_THROWS_WITH(read_markups_json(dir / "empty.mrk.json"), Catch::Contains("no defined control points"));
  REQUIRE_THROWS_AS(read_markups_json(dir / "junk.mrk.json"), IoError);
  REQUIRE_THROWS_AS(read_markups_json(dir / "missing.mrk.json"), InputNotFound);
}

TEST_CASE("CSV seeds and --seed strings", "[seeds]") {
  const auto dir = test::fresh_dir("seeds-csv");
  test::write_file(dir / "s.csv",
                   "# frame: RAS\norgan,label,x,y,z,frame\nliver,a,1,2,3,\nliver,b,1,2,3,LPS\nspleen,c,4,5,6,RAS\n");
  const SeedSet mixed = read_seed_csv(dir / "s.csv");  // an empty frame cell takes the default frame
  REQUIRE(mixed[0].points[0].lps_mm == Vec3{-1, -2, 3});
  REQUIRE(mixed[0].points[1].lps_mm == Vec3{1, 2, 3});
  REQUIRE(mixed[1].points[0].lps_mm == Vec3{-4, -5, 6});
  test::write_file(dir / "t.csv", "# frame: RAS\norgan,label,x,y,z\nliver,a,1,2,3\nspleen,c,4,5,6\n");
  const SeedSet s = read_seed_csv(dir / "t.csv");
  REQUIRE(s.size() == 2);
  REQUIRE(s[0].points[0].lps_mm == Vec3{-1, -2, 3});
  test::write_file(dir / "u.csv", "x,y,z\n1,2,nan\n");
  REQUIRE_THROWS_WITH(read_seed_csv(dir / "u.csv", std::string("liver")), Catch::Contains("not finite"));
  REQUIRE_THROWS_WITH(read_seed_csv(dir / "u.csv"), Catch::Contains("no 'organ' column"));

  const OrganSeeds a = parse_seed_arg("liver:-95.0,-167.3,394.3", Frame::LPS);
  REQUIRE(a.organ == "liver");
  REQUIRE(a.points[0].lps_mm == Vec3{-95.0, -167.3, 394.3});
  REQUIRE(parse_seed_arg("liver:1,2,3", Frame::RAS).points[0].lps_mm == Vec3{-1, -2, 3});
  REQUIRE_THROWS_AS(parse_seed_arg("liver:1,2", Frame::LPS), InvalidSeeds);
  REQUIRE_THROWS_AS(parse_seed_arg("1,2,3", Frame::LPS), InvalidSeeds);
  REQUIRE_THROWS_AS(parse_seed_arg("liver:1,x,3", Frame::LPS), InvalidSeeds);
}

TEST_CASE("seed validation: inside, near the border, outside, NaN, in air", "[seeds]") {
  const Exam ct = small_exam(Modality::CT, 50.f);
  const IngestOptions opt;
  const Grid& g = ct.image.grid;
  auto seeds_at = [](Vec3 p) { return SeedSet{OrganSeeds{"liver", {Seed{"s", p}}, "test"}}; };
  // a seed exactly at voxel (10, 12, 5) maps back to that index: physical seed positions match voxel positions
  const Vec3 p = g.index_to_lps({10, 12, 5});
  REQUIRE(g.lps_to_index(p)[0] == Approx(10));
  REQUIRE(g.lps_to_index(p)[2] == Approx(5));
  REQUIRE_NOTHROW(validate_seeds(seeds_at(p), ct, opt));
  REQUIRE_THROWS_WITH(validate_seeds(seeds_at(g.index_to_lps({10, 12, 25})), ct, opt),
                      Catch::Contains("outside the volume") && Catch::Contains("spans"));
  REQUIRE_THROWS_WITH(validate_seeds(seeds_at(g.index_to_lps({0, 12, 5})), ct, opt),
                      Catch::Contains("from the volume border"));
  REQUIRE_THROWS_AS(validate_seeds(seeds_at({std::nan(""), 0, 0}), ct, opt), InvalidSeeds);
  const Exam air = small_exam(Modality::CT, -1000.f);
  REQUIRE_THROWS_WITH(validate_seeds(seeds_at(p), air, opt), Catch::Contains("in air"));
  const Exam mr = small_exam(Modality::MR, -1000.f);  // no HU check for MR
  REQUIRE_NOTHROW(validate_seeds(seeds_at(p), mr, opt));
  REQUIRE_THROWS_WITH(validate_seeds({}, ct, opt), Catch::Contains("no seeds"));
}
