// Build-tool behaviour of `psmesh run` on a small phantom: byte-identical outputs across runs and thread counts,
// incremental runs (unchanged stages restored, nothing done when up to date, damaged caches and outputs detected),
// --force, and --json progress events.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "pipeline/sha256.h"
#include "psmesh/version.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using namespace psm;

namespace {

struct Sample {
  fs::path exam, seeds, config;
};

Sample small_phantom(const fs::path& dir) {
  const auto r = test::run_cli({"phantom", "-o", (dir / "sample").string(), "--size", "96", "80", "32", "--spacing",
                                "1.8", "1.8", "5", "--progress", "none"});
  REQUIRE(r.exit_code == 0);
  return {dir / "sample" / "phantom.nii.gz", dir / "sample" / "liver_seeds.mrk.json",
          fs::path(PSMESH_SOURCE_DIR) / "tests/fixtures/fast_config.json"};
}

test::CliResult run(const Sample& s, const fs::path& out, std::vector<std::string> extra = {}) {
  std::vector<std::string> args{"run", s.exam.string(), "--seeds",    s.seeds.string(), "--config", s.config.string(),
                                "-o",  out.string(),    "--progress", "lines"};
  args.insert(args.end(), extra.begin(), extra.end());
  return test::run_cli(args);
}

//! SHA-256 of every file of an asset folder except the run log (report.json, the only file with clock times) and
//! psmesh's hidden bookkeeping (.psmesh/).
std::map<std::string, std::string> asset_hashes(const fs::path& dir) {
  std::map<std::string, std::string> h;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string rel = fs::relative(e.path(), dir).generic_string();
    // qa_report.html shows which stages were restored, so it differs between a fresh and an incremental run (it is
    // byte-identical between fresh runs: the thread-count test below compares those separately).
    if (!e.is_regular_file() || rel == "report.json" || rel == "qa_report.html" || rel.starts_with(".psmesh/"))
      continue;
    h[rel] = sha256_file(e.path());
  }
  return h;
}

std::map<std::string, bool> restored_stages(const fs::path& dir) {
  const auto report = nlohmann::json::parse(test::read_file(dir / "report.json"));
  std::map<std::string, bool> r;
  for (const auto& s : report.at("stages")) r[s.at("name")] = s.at("restored").get<bool>();
  return r;
}

}  // namespace

TEST_CASE("psmesh run: the same inputs give byte-identical asset files, with 1 or 2 threads", "[incremental][e2e]") {
  const fs::path dir = test::fresh_dir("deterministic");
  const Sample s = small_phantom(dir);
  REQUIRE(run(s, dir / "one", {"--set", "segment.iteration.threads=1"}).exit_code == 0);
  REQUIRE(run(s, dir / "two", {"--set", "segment.iteration.threads=2"}).exit_code == 0);
  REQUIRE(run(s, dir / "again", {"--set", "segment.iteration.threads=1"}).exit_code == 0);
  const auto one = asset_hashes(dir / "one");
  CHECK(one.size() > 25);  // glTF, Draco, surfaces, tet formats, SOFA, masks, previews, asset.json ...
  CHECK(one.count("asset.json") == 1);
  CHECK(one.count("segment/history.json") == 1);
  CHECK(asset_hashes(dir / "two") == one);
  CHECK(asset_hashes(dir / "again") == one);
  const std::string qa = sha256_file(dir / "one" / "qa_report.html");
  CHECK(sha256_file(dir / "two" / "qa_report.html") == qa);
  CHECK(sha256_file(dir / "again" / "qa_report.html") == qa);
}

TEST_CASE("psmesh run: incremental runs restore unchanged stages and detect damaged caches and outputs",
          "[incremental][e2e]") {
  const fs::path dir = test::fresh_dir("incremental");
  const Sample s = small_phantom(dir);
  const fs::path out = dir / "out";
  REQUIRE(run(s, out).exit_code == 0);
  for (const auto& [stage, restored] : restored_stages(out)) CHECK_FALSE(restored);
  for (const char* stage : {"segment", "assemble", "tetrahedralize"})
    CHECK(fs::exists(out / ".psmesh" / "state" / (std::string(stage) + ".bin")));
  const auto hashes = asset_hashes(out);

  // Unchanged inputs: nothing runs, nothing is written.
  {
    const auto times = test::file_times(out);
    const auto r = run(s, out);
    CHECK(r.exit_code == 0);
    CHECK(r.err.find("is up to date") != std::string::npos);
    CHECK(r.err.find("[1/6]") == std::string::npos);
    CHECK(test::file_times(out) == times);
  }

  // An export parameter changed: segment, assemble and tetrahedralize come from the last run, export runs.
  {
    const auto r = run(s, out, {"--set", "export.draco=false"});
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    CHECK(r.err.find("segment restored from the last run") != std::string::npos);
    const auto restored = restored_stages(out);
    CHECK_FALSE(restored.at("ingest"));  // ingest and preprocess always run (cheap; their volumes would be large)
    CHECK(restored.at("segment"));
    CHECK(restored.at("assemble"));
    CHECK(restored.at("tetrahedralize"));
    CHECK_FALSE(restored.at("export"));
    CHECK_FALSE(fs::exists(out / "organs_draco.glb"));
    auto now = asset_hashes(out);
    CHECK(now.at("tet/liver.vtu") == hashes.at("tet/liver.vtu"));
    CHECK(now.at("segment/liver_0.ply") == hashes.at("segment/liver_0.ply"));
  }

  // Back to the first parameters with a damaged saved segment result: segment runs again (its checksum fails), the
  // stages after it are still restored (their keys and states are intact), and the asset is the first run's.
  {
    const fs::path state = out / ".psmesh" / "state" / "segment.bin";
    std::string bytes = test::read_file(state);
    REQUIRE(bytes.size() > 200);
    bytes[bytes.size() / 2] ^= 0x5a;
    std::ofstream(state, std::ios::binary) << bytes;
    const auto r = run(s, out);
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    CHECK(r.err.find("segment: the saved result of the last run is unusable") != std::string::npos);
    const auto restored = restored_stages(out);
    CHECK_FALSE(restored.at("segment"));
    CHECK(restored.at("assemble"));
    CHECK_FALSE(restored.at("export"));  // its key changed back
    CHECK(asset_hashes(out) == hashes);
  }

  // A deleted output file: the stage that wrote it runs again and the file is back.
  {
    fs::remove(out / "tet" / "liver.vtu");
    const auto r = run(s, out);
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    CHECK(r.err.find("is up to date") == std::string::npos);
    CHECK_FALSE(restored_stages(out).at("tetrahedralize"));
    CHECK(asset_hashes(out) == hashes);
  }

  // --force runs every stage.
  {
    const auto r = run(s, out, {"--force"});
    REQUIRE(r.exit_code == 0);
    for (const auto& [stage, restored] : restored_stages(out)) CHECK_FALSE(restored);
    CHECK(asset_hashes(out) == hashes);
  }
}

TEST_CASE("psmesh run --json: one JSON event per stdout line, ending with finished or failed", "[incremental][e2e]") {
  const fs::path dir = test::fresh_dir("json_progress");
  const Sample s = small_phantom(dir);
  const auto r = run(s, dir / "out", {"--json"});
  REQUIRE(r.exit_code == 0);
  std::vector<nlohmann::json> events;
  std::istringstream lines(r.out);
  for (std::string line; std::getline(lines, line);) {
    INFO(line);
    REQUIRE_NOTHROW(events.push_back(nlohmann::json::parse(line)));
  }
  REQUIRE(events.size() > 12);
  int started = 0, finished = 0;
  double last_fraction = -1;
  for (const auto& e : events) {
    const std::string kind = e.at("event");
    if (kind == "stage_started") {
      ++started, last_fraction = -1;
      CHECK(e.at("index") == started);
      CHECK(e.at("count") == 6);
    }
    if (kind == "stage_finished") {
      ++finished;
      CHECK(e.at("wall_s").get<double>() >= 0);
    }
    if (kind == "progress") {
      CHECK(e.at("fraction").get<double>() > last_fraction);
      last_fraction = e.at("fraction").get<double>();
    }
  }
  CHECK(started == 6);
  CHECK(finished == 6);
  CHECK(events.front().at("event") == "stage_started");
  CHECK(events.back().at("event") == "finished");
  CHECK(events.back().at("exit_code") == 0);
  CHECK(events.back().at("output") == (dir / "out").string());

  const auto bad = test::run_cli(
      {"run", (dir / "missing.nii.gz").string(), "--seed", "liver:0,0,0", "-o", (dir / "bad").string(), "--json"});
  CHECK(bad.exit_code == 4);
  const auto last = nlohmann::json::parse(bad.out.substr(bad.out.rfind('\n', bad.out.size() - 2) + 1));
  CHECK(last.at("event") == "failed");
  CHECK(last.at("exit_code") == 4);
  CHECK(last.at("error").get<std::string>().find("missing.nii.gz") != std::string::npos);
}
