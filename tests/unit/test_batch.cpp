// psmesh batch (pipeline/cli/batch.h): child processes, failures that stay with
// their exam, cancellation, reuse of finished outputs and the summary table.
// The [e2e] cases run the real pipeline on three small phantoms, one of them
// replaced by a corrupt file.
#include <algorithm>
#include <atomic>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <csignal>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <thread>

#include "pipeline/cli/batch.h"
#include "pipeline/cli/batch_manifest.h"
#include "pipeline/cli/batch_summary.h"
#include "pipeline/errors.h"
#include "support/test_support.h"

using namespace psm;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

//! A stand-in for the psmesh executable: a /bin/sh script.
fs::path fake_psmesh(const fs::path& dir, const std::string& body) {
  const auto file = test::write_file(dir / "fake_psmesh.sh", "#!/bin/sh\n" + body + "\n");
  fs::permissions(file, fs::perms::owner_all);
  return file;
}

//! A manifest of three exams case01..case03 (exam and seed files need not exist
//! for the fake executables).
fs::path three_exam_manifest(const fs::path& dir) {
  json doc = {{"psmesh_manifest_version", 1}, {"output_root", "out"}, {"exams", json::array()}};
  for (int i = 1; i <= 3; ++i)
    doc["exams"].push_back({{"name", "case0" + std::to_string(i)},
                            {"exam", "exam" + std::to_string(i) + ".nii.gz"},
                            {"seeds", {"seeds.mrk.json"}}});
  return test::write_file(dir / "manifest.json", doc.dump(2));
}

BatchOptions quiet_options(const fs::path& manifest, const fs::path& exe, const std::atomic<bool>* cancel) {
  BatchOptions o;
  o.manifest = manifest;
  o.psmesh_executable = exe;
  o.progress = ProgressStyle::Quiet;
  o.cancel = cancel;
  return o;
}

//! Three phantoms (noise seeds 1, 2, 3) made once per test run; case02's exam
//! is replaced by random bytes.
const fs::path& phantom_exams() {
  static const fs::path dir = [] {
    // Per process: ctest runs the test cases that share these exams in parallel processes.
    const auto d = test::fresh_dir("batch_phantoms_" + std::to_string(::getpid()));
    for (int seed = 1; seed <= 3; ++seed) {
      std::string name = "p";  // appended: `"p" + std::to_string(seed)` trips a
                               // false GCC 12 -Wrestrict warning
      name += std::to_string(seed);
      const auto r = test::run_cli({"phantom", "-o", (d / name).string(), "--size", "96", "80", "32", "--spacing",
                                    "1.8", "1.8", "5", "--seed", std::to_string(seed), "--progress", "none"});
      INFO(r.err);
      REQUIRE(r.exit_code == 0);
    }
    std::mt19937 random(42);
    std::string bytes(4096, '\0');
    for (auto& b : bytes) b = static_cast<char>(random() & 0xff);
    test::write_file(d / "p2" / "corrupt.nii.gz", bytes);
    // the fast test configuration (tests/fixtures/fast_config.json) as the
    // manifest's default config file
    test::write_file(d / "fast.json", R"({"segment": {"sphere": {"side": 12}, "iteration": {"max_iterations": 30}}})");
    return d;
  }();
  return dir;
}

fs::path phantom_manifest(const std::string& output_root) {
  const json doc = {{"psmesh_manifest_version", 1},
                    {"output_root", output_root},
                    {"defaults", {{"config", {"fast.json"}}}},
                    {"exams",
                     {{{"name", "case01"}, {"exam", "p1/phantom.nii.gz"}, {"seeds", {"p1/liver_seeds.mrk.json"}}},
                      {{"name", "case02"}, {"exam", "p2/corrupt.nii.gz"}, {"seeds", {"p2/liver_seeds.mrk.json"}}},
                      {{"name", "case03"}, {"exam", "p3/phantom.nii.gz"}, {"seeds", {"p3/liver_seeds.mrk.json"}}}}}};
  return test::write_file(phantom_exams() / ("manifest_" + output_root + ".json"), doc.dump(2));
}

void check_phantom_batch(const BatchResult& r, const fs::path& root) {
  REQUIRE(r.exams.size() == 3);
  CHECK(r.output_root == root);
  for (int i : {0, 2}) {
    const auto& e = r.exams[i];
    INFO(e.name << ": " << e.error);
    CHECK(e.status == "ok");
    CHECK(e.exit_code == 0);
    CHECK(e.error.empty());
    CHECK(fs::is_regular_file(e.output / "asset.json"));
    CHECK(e.output == root / e.name);
    REQUIRE(e.organs.size() == 1);
    CHECK(e.organs[0].organ == "liver");
    CHECK(e.organs[0].tet_part == "liver");
    CHECK(e.organs[0].surface_triangles > 1000);
    CHECK(e.organs[0].tets > 1000);
    CHECK(e.organs[0].min_dihedral_deg > 0);
    CHECK(e.organs[0].min_dihedral_deg < 70);
    CHECK(e.peak_rss_mb > 1);
    CHECK(e.wall_s > 0);
  }
  const auto& bad = r.exams[1];
  CHECK(bad.name == "case02");
  CHECK(bad.status == "failed");
  CHECK((bad.exit_code == 5 || bad.exit_code == 6));
  CHECK(bad.term_signal == 0);
  CHECK(bad.error.find("corrupt.nii.gz") != std::string::npos);
  CHECK(bad.organs.empty());
  CHECK_FALSE(fs::exists(bad.output / "asset.json"));
  // the error is the last "psmesh: error:" line of the child's log
  const std::string log = test::read_file(bad.log);
  CHECK(log.find("psmesh: error: " + bad.error + "\n") != std::string::npos);
  CHECK(r.failed == 1);
  CHECK(r.not_run == 0);
  CHECK_FALSE(r.cancelled);
  CHECK(batch_exit_code(r) == static_cast<int>(ExitCode::BatchIncomplete));
  for (const auto& e : r.exams) CHECK(e.log == root / "logs" / (e.name + ".log"));

  // summary files: one row per exam, the failure's error text in each
  const auto csv = lines_of(test::read_file(root / "batch_summary.csv"));
  REQUIRE(csv.size() == 4);
  CHECK(csv[0].rfind("name,status,exit_code,exit_code_name,wall_s,organs,"
                     "surface_triangles,tets,",
                     0) == 0);
  CHECK(csv[1].rfind("case01,ok,0,ok,", 0) == 0);
  CHECK(csv[2].rfind("case02,failed," + std::to_string(bad.exit_code) + ",", 0) == 0);
  CHECK(csv[3].rfind("case03,ok,0,ok,", 0) == 0);
  CHECK(csv[2].find(bad.error) != std::string::npos);
  CHECK(csv[1].find(",liver," + std::to_string(r.exams[0].organs[0].surface_triangles) + "," +
                    std::to_string(r.exams[0].organs[0].tets) + ",") != std::string::npos);

  const auto md = lines_of(test::read_file(root / "batch_summary.md"));
  int rows = 0;
  for (const auto& l : md) rows += l.rfind("| case0", 0) == 0;
  CHECK(rows == 3);
  CHECK(test::read_file(root / "batch_summary.md").find(bad.error) != std::string::npos);

  const auto doc = json::parse(test::read_file(root / "batch_summary.json"));
  REQUIRE(doc.at("exams").size() == 3);
  CHECK(doc["failed"] == 1);
  CHECK(doc["ok"] == 2);
  CHECK(doc["exams"][1]["status"] == "failed");
  CHECK(doc["exams"][1]["error"] == bad.error);
  CHECK(doc["exams"][0]["organs"][0]["tets"] == r.exams[0].organs[0].tets);
  CHECK(doc["exams"][2]["status"] == "ok");
}

}  // namespace

TEST_CASE("run_batch: three phantoms, one corrupt exam, -j 1 and -j 2, then reuse", "[batch][e2e]") {
  const auto& dir = phantom_exams();
  std::atomic<bool> cancel{false};
  fs::remove_all(dir / "out_j1");
  fs::remove_all(dir / "out_j2");

  auto o1 = quiet_options(phantom_manifest("out_j1"), PSMESH_CLI_PATH, &cancel);
  o1.progress = ProgressStyle::Lines;
  const BatchResult r1 = run_batch(o1);
  check_phantom_batch(r1, dir / "out_j1");
  CHECK(r1.jobs == 1);

  auto o2 = quiet_options(phantom_manifest("out_j2"), PSMESH_CLI_PATH, &cancel);
  o2.jobs = 2;
  const BatchResult r2 = run_batch(o2);
  check_phantom_batch(r2, dir / "out_j2");
  CHECK(r2.jobs == 2);
  for (std::size_t i = 0; i < 3; ++i) {
    CHECK(r1.exams[i].status == r2.exams[i].status);
    CHECK(r1.exams[i].exit_code == r2.exams[i].exit_code);
  }

  // Again without force: psmesh finds the two finished exams up to date and leaves them untouched (reported
  // reused); the corrupt one fails again.
  const auto stamp = fs::last_write_time(dir / "out_j2" / "case01" / "report.json");
  const BatchResult r3 = run_batch(o2);
  check_phantom_batch(r3, dir / "out_j2");
  CHECK(r3.exams[0].reused);
  CHECK(r3.exams[2].reused);
  CHECK_FALSE(r3.exams[1].reused);
  CHECK(r3.exams[0].organs[0].tets == r2.exams[0].organs[0].tets);
  CHECK(fs::last_write_time(dir / "out_j2" / "case01" / "report.json") == stamp);
  CHECK(lines_of(test::read_file(dir / "out_j2" / "batch_summary.csv"))[1].find(",yes,") != std::string::npos);

  // The CLI: `psmesh batch MANIFEST -j 2` ends with exit code 14 (batch-incomplete) and the same summary.
  const auto cli = test::run_cli({"batch", phantom_manifest("out_cli").string(), "-j", "2", "--progress", "lines"});
  INFO(cli.err);
  CHECK(cli.exit_code == 14);
  CHECK(cli.err.find("case02 failed (input-unreadable, exit 5)") != std::string::npos);
  const auto csv = lines_of(test::read_file(dir / "out_cli" / "batch_summary.csv"));
  REQUIRE(csv.size() == 4);
  CHECK(csv[1].starts_with("case01,ok,0,"));
  CHECK(csv[2].starts_with("case02,failed,5,"));
  CHECK(csv[3].starts_with("case03,ok,0,"));
}

TEST_CASE(
    "run_batch: the child's command line is the manifest's, extra "
    "arguments before --progress",
    "[batch]") {
  const auto dir = test::fresh_dir("batch_argv");
  const auto exe = fake_psmesh(dir, "for a in \"$@\"; do echo \"$a\"; done > \"" + (dir / "argv_").string() +
                                        "$$.txt\"\necho \"psmesh: error: fake failure\" >&2\nexit 6");
  std::atomic<bool> cancel{false};
  auto o = quiet_options(three_exam_manifest(dir), exe, &cancel);
  o.extra_args = {"--set", "segment.sphere.side=8"};
  const BatchResult r = run_batch(o);
  const auto m = read_batch_manifest(dir / "manifest.json");
  std::vector<std::vector<std::string>> seen;
  for (const auto& f : fs::directory_iterator(dir))
    if (f.path().filename().string().rfind("argv_", 0) == 0) seen.push_back(lines_of(test::read_file(f.path())));
  REQUIRE(seen.size() == 3);
  std::sort(seen.begin(), seen.end(), [](const auto& a, const auto& b) { return a[1] < b[1]; });  // by exam path
  for (std::size_t i = 0; i < 3; ++i) {
    auto expected = psmesh_run_arguments(m.exams[i]);
    expected.insert(expected.end() - 2, {"--set", "segment.sphere.side=8"});
    CHECK(seen[i] == expected);
    CHECK(r.exams[i].status == "failed");
    CHECK(r.exams[i].exit_code == 6);
    CHECK(batch_exit_name(r.exams[i]) == "invalid-exam");
    CHECK(r.exams[i].error == "fake failure");
    // the log starts with the command line, then holds the child's stdout and
    // stderr
    const auto log = lines_of(test::read_file(r.exams[i].log));
    REQUIRE(log.size() == 2);
    CHECK(log[0].rfind("# psmesh batch: " + exe.string() + " run ", 0) == 0);
    CHECK(log[1] == "psmesh: error: fake failure");
  }
  CHECK(r.failed == 3);
  CHECK(batch_exit_code(r) == 14);
}

TEST_CASE(
    "run_batch: a crashing child, a missing executable and a silent exit "
    "0 fail their exam only",
    "[batch]") {
  const auto dir = test::fresh_dir("batch_crash");
  std::atomic<bool> cancel{false};
  const auto manifest = three_exam_manifest(dir);
  // case01 crashes (SIGSEGV), case02 exits 0 without writing report.json,
  // case03 succeeds with a minimal report
  const auto exe = fake_psmesh(dir, R"(case "$*" in
  *case01*) kill -SEGV $$ ;;
  *case02*) echo "all good"; exit 0 ;;
  *) out=""; prev=""; for a in "$@"; do [ "$prev" = "-o" ] && out="$a"; prev="$a"; done
     mkdir -p "$out"
     echo '{"status":"ok","peak_rss_mb":12.5,"stages":[{"name":"assemble","metrics":{"organs":[{"organ":"liver","triangles":100},{"organ":"kidney","triangles":50}]}},{"name":"tetrahedralize","metrics":{"parts":[{"name":"both","organs":["liver","kidney"],"tets":900,"quality":{"min_dihedral_deg":{"min":12.25}}}]}}]}' > "$out/report.json"
     exit 0 ;;
esac)");
  auto o = quiet_options(manifest, exe, &cancel);
  o.jobs = 3;
  const BatchResult r = run_batch(o);
  REQUIRE(r.exams.size() == 3);
  CHECK(r.exams[0].status == "failed");
  CHECK(r.exams[0].term_signal == SIGSEGV);
  CHECK(r.exams[0].exit_code == 128 + SIGSEGV);
  CHECK(batch_exit_name(r.exams[0]) == "SIGSEGV");
  CHECK_THAT(r.exams[0].error, Catch::Contains("killed by signal 11"));
  CHECK(r.exams[1].status == "failed");
  CHECK(r.exams[1].exit_code == 0);
  CHECK_THAT(r.exams[1].error, Catch::Contains("report.json"));
  CHECK(r.exams[2].status == "ok");
  REQUIRE(r.exams[2].organs.size() == 2);
  CHECK(r.exams[2].organs[1].organ == "kidney");
  CHECK(r.exams[2].organs[1].surface_triangles == 50);
  CHECK(r.exams[2].organs[1].tets == 900);  // a shared conforming part: the part's figures
  CHECK(r.exams[2].organs[1].tet_part == "both");
  CHECK(r.exams[2].organs[0].min_dihedral_deg == 12.25);
  CHECK(r.exams[2].peak_rss_mb == 12.5);
  CHECK(r.failed == 2);
  CHECK(batch_exit_code(r) == 14);
  const auto csv = lines_of(test::read_file(dir / "out" / "batch_summary.csv"));
  REQUIRE(csv.size() == 4);
  CHECK(csv[1].rfind("case01,failed,139,SIGSEGV,", 0) == 0);
  CHECK(csv[3].find(",liver;kidney,100;50,900;900,12.25;12.25,12.5,no,") != std::string::npos);

  o.psmesh_executable = dir / "no_such_psmesh";
  const BatchResult missing = run_batch(o);
  for (const auto& e : missing.exams) {
    CHECK(e.status == "failed");
    CHECK(e.exit_code == -1);
    CHECK_THAT(e.error, Catch::Contains("cannot start") && Catch::Contains("no_such_psmesh"));
  }
  CHECK(batch_exit_code(missing) == 14);
}

TEST_CASE("run_batch: every exam runs, --force is passed on, an untouched report counts as reused", "[batch]") {
  const auto dir = test::fresh_dir("batch_reuse");
  // A fake psmesh that records its arguments and leaves the ok report.json it finds as it is (like psmesh when the
  // output is up to date), and fails where there is none.
  const auto exe = fake_psmesh(dir, "echo \"$@\" >> \"" + (dir / "calls").string() +
                                        "\"\n"
                                        "while [ $# -gt 0 ]; do [ \"$1\" = -o ] && out=$2; shift; done\n"
                                        "[ -f \"$out/report.json\" ] || exit 9");
  std::atomic<bool> cancel{false};
  auto o = quiet_options(three_exam_manifest(dir), exe, &cancel);
  const auto m = read_batch_manifest(o.manifest);
  fs::create_directories(m.exams[0].output);
  test::write_file(m.exams[0].output / "report.json",
                   json{{"status", "ok"}, {"wall_s", 3.5}, {"stages", json::array()}}.dump());
  const BatchResult r = run_batch(o);
  CHECK(r.exams[0].status == "ok");
  CHECK(r.exams[0].reused);
  CHECK(r.exams[0].wall_s == 3.5);  // the last run's
  CHECK(r.exams[1].status == "failed");
  CHECK(r.exams[1].exit_code == 9);
  CHECK_FALSE(r.exams[1].reused);
  auto calls = lines_of(test::read_file(dir / "calls"));
  CHECK(calls.size() == 3);  // every exam ran
  for (const auto& c : calls) CHECK(c.find("--force") == std::string::npos);
  o.force = true;
  const BatchResult forced = run_batch(o);
  CHECK(forced.exams[0].status == "ok");
  calls = lines_of(test::read_file(dir / "calls"));
  REQUIRE(calls.size() == 6);
  for (std::size_t k = 3; k < 6; ++k) CHECK(calls[k].find("--force --progress") != std::string::npos);
}

TEST_CASE("run_batch: cancellation stops the running exams and starts no more", "[batch]") {
  const auto dir = test::fresh_dir("batch_cancel");
  const auto manifest = three_exam_manifest(dir);
  std::atomic<bool> cancel{true};
  // cancelled before it starts: nothing runs, the summary lists every exam as
  // not run
  const auto exe0 = fake_psmesh(dir, "exit 0");
  const BatchResult none = run_batch(quiet_options(manifest, exe0, &cancel));
  CHECK(none.cancelled);
  CHECK(none.not_run == 3);
  for (const auto& e : none.exams) CHECK((e.status == "not run" && e.exit_code == -1 && !fs::exists(e.log)));
  CHECK(batch_exit_code(none) == static_cast<int>(ExitCode::Cancelled));
  CHECK(lines_of(test::read_file(dir / "out" / "batch_summary.csv")).size() == 4);

  // cancelled while case01 runs: it gets SIGTERM (and exits 13 like psmesh),
  // case02 and case03 never start
  cancel = false;
  const auto started = dir / "started";
  const auto exe =
      fake_psmesh(dir, "trap 'echo \"psmesh: error: cancelled\" >&2; exit 13' TERM\ntouch \"" + started.string() +
                           "\"\ni=0\nwhile [ $i -lt 600 ]; do sleep 0.1; i=$((i+1)); done\n"
                           "exit 0");
  std::thread canceller([&] {
    for (int i = 0; i < 6000 && !fs::exists(started); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    cancel = true;
  });
  const BatchResult r = run_batch(quiet_options(manifest, exe, &cancel));
  canceller.join();
  CHECK(r.cancelled);
  CHECK(r.exams[0].status == "failed");
  CHECK(r.exams[0].exit_code == 13);
  CHECK(r.exams[0].error == "cancelled");
  CHECK(r.exams[1].status == "not run");
  CHECK(r.exams[2].status == "not run");
  CHECK(r.failed == 1);
  CHECK(r.not_run == 2);
  CHECK(batch_exit_code(r) == 13);
}

TEST_CASE("batch summary: CSV quoting, Markdown escaping, JSON nulls", "[batch]") {
  BatchResult r;
  r.manifest = "/m.json";
  r.output_root = "/out";
  BatchExamResult a;
  a.name = "a";
  a.status = "failed";
  a.exit_code = 5;
  a.error = "bad \"file\", a|b";
  a.wall_s = 1.234;
  a.log = "/out/logs/a.log";
  BatchExamResult b;
  b.name = "b";
  b.organs = {{"liver", 10, -1, std::numeric_limits<double>::quiet_NaN(), ""}};
  r.exams = {a, b};
  r.failed = 1;
  r.not_run = 1;
  const auto csv = lines_of(batch_summary_csv(r));
  REQUIRE(csv.size() == 3);
  CHECK(csv[1] ==
        "a,failed,5,input-unreadable,1.23,,,,,,no,,/out/logs/"
        "a.log,\"bad \"\"file\"\", a|b\"");
  CHECK(csv[2] == "b,not run,,,,liver,10,,,,no,,,");
  const std::string md = batch_summary_markdown(r);
  CHECK(md.find("| bad \"file\", a\\|b |") != std::string::npos);
  CHECK(md.find("2 exams, 0 ok, 1 failed, 1 not run") != std::string::npos);
  const auto doc = json::parse(batch_summary_json(r));
  CHECK(doc["exams"][0]["exit_code"] == 5);
  CHECK(doc["exams"][1]["exit_code"].is_null());
  CHECK(doc["exams"][1]["organs"][0]["tets"].is_null());
  CHECK(doc["exams"][1]["organs"][0]["min_dihedral_deg"].is_null());
  CHECK(doc["exams"][1]["organs"][0]["surface_triangles"] == 10);
}

TEST_CASE("run_batch: bad options", "[batch]") {
  const auto dir = test::fresh_dir("batch_options");
  std::atomic<bool> cancel{false};
  auto o = quiet_options(three_exam_manifest(dir), "/bin/true", &cancel);
  o.jobs = 0;
  REQUIRE_THROWS_AS(run_batch(o), UsageError);
  o.jobs = 1;
  o.psmesh_executable.clear();
  REQUIRE_THROWS_AS(run_batch(o), UsageError);
  o.psmesh_executable = "/bin/true";
  o.manifest = dir / "missing.json";
  REQUIRE_THROWS_AS(run_batch(o), InputNotFound);
}

TEST_CASE(
    "run_batch: cancelling a real psmesh run leaves no output and no "
    "staging folder",
    "[batch][e2e]") {
  const auto& dir = phantom_exams();
  fs::remove_all(dir / "out_cancel");
  const auto manifest = phantom_manifest("out_cancel");
  std::atomic<bool> cancel{false};
  const auto log = dir / "out_cancel" / "logs" / "case01.log";
  // cancel once case01's psmesh has its staging folder: its signal handlers are
  // installed by then (a SIGTERM before that kills it outright, which the batch
  // reports as a failure by signal 15)
  auto staging_exists = [&] {
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(dir / "out_cancel", ec))
      if (e.path().filename().string().rfind(".case01.psmesh-staging-", 0) == 0) return true;
    return false;
  };
  std::thread canceller([&] {
    for (int i = 0; i < 6000 && !staging_exists(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    cancel = true;
  });
  const BatchResult r = run_batch(quiet_options(manifest, PSMESH_CLI_PATH, &cancel));
  canceller.join();
  CHECK(r.cancelled);
  CHECK(batch_exit_code(r) == static_cast<int>(ExitCode::Cancelled));
  INFO(test::read_file(log));
  CHECK(r.exams[0].status == "failed");
  CHECK(r.exams[0].exit_code == static_cast<int>(ExitCode::Cancelled));
  CHECK(r.exams[1].status == "not run");
  CHECK(r.exams[2].status == "not run");
  std::vector<std::string> left;
  for (const auto& e : fs::directory_iterator(dir / "out_cancel")) left.push_back(e.path().filename().string());
  std::sort(left.begin(), left.end());
  CHECK(left == std::vector<std::string>{"batch_summary.csv", "batch_summary.json", "batch_summary.md", "logs"});
}
