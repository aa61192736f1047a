// The Snakemake workflow (workflow/Snakefile) over a psmesh manifest v1: three phantom exams run with -j 2, a second
// invocation does nothing and changes no file, touching one exam re-runs only that exam, a failed exam leaves no
// output folder, manifest errors are clear, and the Slurm profile passes a dry run. Needs Debian's snakemake.
#include <catch2/catch.hpp>
#include <cstdlib>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/sha256.h"
#include "psmesh/version.h"
#include "support/test_support.h"

using namespace psm;
namespace fs = std::filesystem;

namespace {

fs::path source_dir() { return PSMESH_SOURCE_DIR; }

void require_snakemake() {
  const auto [code, out] = test::run_shell("snakemake --version 2>&1");
  if (code != 0) FAIL("snakemake is not installed or does not run (" << out << "): apt-get install snakemake");
  INFO("snakemake " << out);
}

//! `snakemake -s Snakefile -d dir EXTRA --config psmesh=CLI manifest=MANIFEST`, stdout and stderr together. $USER is
//! set when missing: Snakemake's Slurm executor reads it (for sacct).
std::pair<int, std::string> snakemake(const fs::path& dir, const std::string& extra, const std::string& manifest) {
  const auto src = source_dir();
  const std::string cmd = "export USER=\"${USER:-$(id -un)}\" && cd " + test::shell_quote(dir) + " && snakemake -s " +
                          test::shell_quote(src / "workflow" / "Snakefile") + " -d " + test::shell_quote(dir) + " " +
                          extra + " --config psmesh=" + test::shell_quote(PSMESH_CLI_PATH) + " manifest=" + manifest +
                          " 2>&1";
  return test::run_shell(cmd);
}

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (auto p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}

struct FileState {
  std::string sha256;
  fs::file_time_type mtime;
  bool operator==(const FileState&) const = default;
};

//! Every regular file under `root` (recursively): relative path -> (sha256, mtime).
std::map<std::string, FileState> snapshot(const fs::path& root) {
  std::map<std::string, FileState> files;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file())
      files[fs::relative(e.path(), root).string()] = {sha256_file(e.path()), fs::last_write_time(e.path())};
  return files;
}

std::map<std::string, FileState> under(const std::map<std::string, FileState>& files, const std::string& prefix) {
  std::map<std::string, FileState> r;
  for (const auto& [k, v] : files)
    if (k.rfind(prefix, 0) == 0) r[k] = v;
  return r;
}

fs::path write_seeded_phantom(const fs::path& dir, int seed) {
  const auto out = dir / ("ph" + std::to_string(seed));
  const auto r = test::run_cli({"phantom", "-o", out.string(), "--size", "96", "80", "32", "--spacing", "1.8", "1.8",
                                "5", "--seed", std::to_string(seed), "--progress", "none"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  REQUIRE(fs::exists(out / "phantom.nii.gz"));
  REQUIRE(fs::exists(out / "liver_seeds.mrk.json"));
  return out;
}

//! "liver:x,y,z" of the phantom's first two liver seed points (LPS mm) from its case.json.
std::vector<std::string> liver_seed_points(const fs::path& phantom) {
  std::ifstream in(phantom / "case.json");
  const auto c = nlohmann::json::parse(in);
  std::vector<std::string> seeds;
  for (int i = 0; i < 2; ++i) {
    const auto& p = c["organs"]["liver"]["seed_points"][i]["lps_mm"];
    seeds.push_back("liver:" + std::to_string(p[0].get<double>()) + "," + std::to_string(p[1].get<double>()) + "," +
                    std::to_string(p[2].get<double>()));
  }
  return seeds;
}

void write_json(const fs::path& file, const nlohmann::json& j) { std::ofstream(file) << j.dump(2); }

}  // namespace

TEST_CASE("the Snakemake workflow runs a manifest of three exams, then nothing, then only a touched exam",
          "[snakemake][e2e]") {
  require_snakemake();
  const auto dir = test::fresh_dir("snakemake-e2e");
  for (int seed = 1; seed <= 3; ++seed) write_seeded_phantom(dir, seed);
  fs::copy_file(source_dir() / "tests" / "fixtures" / "fast_config.json", dir / "fast_config.json");
  // Three ways to give seeds and outputs: seed files, seed points (LPS), an organ override and an explicit output.
  write_json(dir / "manifest.json",
             {{"psmesh_manifest_version", 1},
              {"output_root", "assets"},
              {"defaults", {{"config", {"fast_config.json"}}, {"seed_frame", "LPS"}}},
              {"exams",
               {{{"name", "case01"}, {"exam", "ph1/phantom.nii.gz"}, {"seeds", {"ph1/liver_seeds.mrk.json"}}},
                {{"name", "case02"}, {"exam", "ph2/phantom.nii.gz"}, {"seed", liver_seed_points(dir / "ph2")}},
                {{"name", "case03"},
                 {"exam", "ph3/phantom.nii.gz"},
                 {"seeds", {"ph3/liver_seeds.mrk.json"}},
                 {"organ", "liver"},
                 {"set", {"segment.iteration.max_iterations=25"}},
                 {"output", "other/third"}}}}});
  const fs::path outs[] = {dir / "assets" / "case01", dir / "assets" / "case02", dir / "other" / "third"};

  const auto first = snakemake(dir, "-j 2", "manifest.json");
  INFO(first.second);
  REQUIRE(first.first == 0);
  REQUIRE(count(first.second, "rule psmesh:") == 3);
  for (const auto& out : outs) {
    INFO(out);
    REQUIRE(fs::exists(out / "asset.json"));
    std::ifstream in(out / "report.json");
    REQUIRE(nlohmann::json::parse(in)["status"] == "ok");
  }
  {  // the exam's own manifest entry reached psmesh
    std::ifstream in(outs[2] / "report.json");
    const auto report = nlohmann::json::parse(in);
    REQUIRE(report["parameters"]["segment"]["iteration"]["max_iterations"] == 25);
    REQUIRE(report["parameters"]["segment"]["sphere"]["side"] == 12);  // from fast_config.json
  }
  const auto summary = test::read_file(dir / "assets" / "summary.csv");
  INFO(summary);
  REQUIRE(summary.rfind("name,status,wall_s,peak_rss_mb,warnings,organ,surface_volume_ml", 0) == 0);
  REQUIRE(count(summary, "\n") == 4);  // header + one liver row per exam
  REQUIRE(count(summary, ",ok,") == 3);
  REQUIRE(count(summary, ",liver,") == 3);

  const auto before = snapshot(dir / "assets");
  const auto before_other = snapshot(dir / "other");
  REQUIRE(before.size() > 30);
  const auto second = snakemake(dir, "-j 2", "manifest.json");
  INFO(second.second);
  REQUIRE(second.first == 0);
  REQUIRE_THAT(second.second, Catch::Contains("Nothing to be done"));
  REQUIRE(count(second.second, "rule psmesh:") == 0);
  REQUIRE(snapshot(dir / "assets") == before);
  REQUIRE(snapshot(dir / "other") == before_other);

  fs::last_write_time(dir / "ph2" / "phantom.nii.gz", fs::file_time_type::clock::now());
  const auto third = snakemake(dir, "-j 2", "manifest.json");
  INFO(third.second);
  REQUIRE(third.first == 0);
  REQUIRE(count(third.second, "rule psmesh:") == 1);
  REQUIRE_THAT(third.second, Catch::Contains("wildcards: out=assets/case02"));
  const auto after = snapshot(dir / "assets");
  REQUIRE(under(after, "case01/") == under(before, "case01/"));
  REQUIRE(snapshot(dir / "other") == before_other);
  REQUIRE(after.at("case02/asset.json").mtime > before.at("case02/asset.json").mtime);
  REQUIRE(after.at("summary.csv").mtime > before.at("summary.csv").mtime);

  {  // the Slurm profile passes a dry run: three psmesh jobs with the profile's threads and resources
    const auto src = source_dir();
    const auto dry = snakemake(
        dir, "-n -R psmesh --profile " + test::shell_quote(src / "workflow" / "profiles" / "slurm"), "manifest.json");
    INFO(dry.second);
    REQUIRE(dry.first == 0);
    REQUIRE_THAT(dry.second, Catch::Contains("This was a dry-run"));
    REQUIRE(count(dry.second, "rule psmesh:") == 3);
    REQUIRE(count(dry.second, "--set segment.iteration.threads=4") == 3);
    REQUIRE(count(dry.second, "runtime=60") >= 3);
    REQUIRE(snapshot(dir / "assets") == after);  // a dry run touches nothing
  }
  {  // the local profile's dry run finds nothing to do
    const auto src = source_dir();
    const auto dry =
        snakemake(dir, "-n --profile " + test::shell_quote(src / "workflow" / "profiles" / "local"), "manifest.json");
    INFO(dry.second);
    REQUIRE(dry.first == 0);
    REQUIRE_THAT(dry.second, Catch::Contains("Nothing to be done"));
  }
}

TEST_CASE("the Snakemake workflow leaves no output folder for a failed exam and rejects bad manifests",
          "[snakemake][e2e]") {
  require_snakemake();
  const auto dir = test::fresh_dir("snakemake-errors");
  write_seeded_phantom(dir, 4);
  // A seed in the air: psmesh's ingest rejects it within a second.
  write_json(dir / "fail.json",
             {{"psmesh_manifest_version", 1},
              {"exams", {{{"name", "air"}, {"exam", "ph4/phantom.nii.gz"}, {"seed", {"liver:-80,-68,-195"}}}}}});
  const auto failed = snakemake(dir, "-j 1", "fail.json");
  INFO(failed.second);
  REQUIRE(failed.first != 0);
  REQUIRE_THAT(failed.second, Catch::Contains("Error in rule psmesh"));
  REQUIRE_FALSE(fs::exists(dir / "assets" / "air"));  // output_root defaults to "assets" beside the manifest
  REQUIRE_THAT(test::read_file(dir / "assets" / "air.log"), Catch::Contains("is in air"));

  struct Bad {
    nlohmann::json exam;
    std::string message;
  };
  const Bad bad[] = {
      {{{"name", "a"}, {"exam", "ph4/phantom.nii.gz"}, {"seeds", {"ph4/liver_seeds.mrk.json"}}, {"colour", "red"}},
       "unknown key(s) colour in exams[0] (a)"},
      {{{"name", "-a"}, {"exam", "ph4/phantom.nii.gz"}, {"seeds", {"ph4/liver_seeds.mrk.json"}}},
       "exams[0] (-a).name must match"},
      {{{"name", "a"}, {"exam", "ph4/missing.nii.gz"}, {"seeds", {"ph4/liver_seeds.mrk.json"}}},
       "is neither a file nor a folder"},
      {{{"name", "a"}, {"exam", "ph4/phantom.nii.gz"}}, "needs seeds"},
      {{{"name", "a"}, {"exam", "ph4/phantom.nii.gz"}, {"seed", {"liver:1,2"}}}, "is not organ:x,y,z"},
      // Snakemake deletes a directory() output before its job: an output holding the exam must be refused.
      {{{"name", "a"}, {"exam", "ph4/phantom.nii.gz"}, {"seeds", {"ph4/liver_seeds.mrk.json"}}, {"output", "ph4"}},
       "contains"},
  };
  for (const auto& b : bad) {
    write_json(dir / "bad.json", {{"psmesh_manifest_version", 1}, {"exams", {b.exam}}});
    const auto r = snakemake(dir, "-n", "bad.json");
    INFO(r.second);
    REQUIRE(r.first != 0);
    REQUIRE_THAT(r.second, Catch::Contains("psmesh manifest bad.json: ") && Catch::Contains(b.message));
  }
  write_json(dir / "bad.json", {{"psmesh_manifest_version", 2}, {"exams", nlohmann::json::array()}});
  REQUIRE_THAT(snakemake(dir, "-n", "bad.json").second, Catch::Contains("psmesh_manifest_version must be 1, got 2"));
  REQUIRE(fs::exists(dir / "ph4" / "phantom.nii.gz"));
}

// Opt-in (hidden tag; run with "[snakemake-slurm]"): needs a working Slurm whose nodes share this file system, e.g.
// a one-node Debian slurm-wlm (slurmctld + slurmd + munge) with SLURM_CONF set, and at least 1 GB per job.
TEST_CASE("the Snakemake workflow runs two exams as Slurm jobs through the Slurm profile", "[.][snakemake-slurm]") {
  require_snakemake();
  const auto [sinfo_code, sinfo] = test::run_shell("sinfo -h -o %P 2>&1");
  if (sinfo_code != 0 || sinfo.empty())
    FAIL("no Slurm cluster answers sinfo (" << sinfo
                                            << "): apt-get install slurm-wlm and start slurmctld, slurmd and "
                                               "munged (see workflow/README.md), or set SLURM_CONF");
  const auto dir = test::fresh_dir("snakemake-slurm");
  for (int seed = 1; seed <= 2; ++seed) write_seeded_phantom(dir, seed);
  fs::copy_file(source_dir() / "tests" / "fixtures" / "fast_config.json", dir / "fast_config.json");
  write_json(dir / "manifest.json",
             {{"psmesh_manifest_version", 1},
              {"output_root", "assets"},
              {"defaults", {{"config", {"fast_config.json"}}}},
              {"exams",
               {{{"name", "case01"}, {"exam", "ph1/phantom.nii.gz"}, {"seeds", {"ph1/liver_seeds.mrk.json"}}},
                {{"name", "case02"}, {"exam", "ph2/phantom.nii.gz"}, {"seeds", {"ph2/liver_seeds.mrk.json"}}}}}});
  // The profile's resources (8 GB, 4 threads) may exceed a test node: the command line replaces them.
  const std::string extra = "--profile " + test::shell_quote(source_dir() / "workflow" / "profiles" / "slurm") +
                            " --latency-wait 5 --default-resources runtime=10 mem_mb=1000 --set-threads psmesh=1";
  const auto run = snakemake(dir, extra, "manifest.json");
  INFO(run.second);
  REQUIRE(run.first == 0);
  REQUIRE(count(run.second, "has been submitted with SLURM jobid") == 2);
  REQUIRE(fs::exists(dir / "assets" / "case01" / "asset.json"));
  REQUIRE(fs::exists(dir / "assets" / "case02" / "asset.json"));
  REQUIRE(count(test::read_file(dir / "assets" / "summary.csv"), ",ok,") == 2);
  std::size_t slurm_logs = 0;
  for (const auto& e : fs::directory_iterator(dir / ".snakemake" / "slurm_logs" / "rule_psmesh"))
    slurm_logs += e.is_regular_file();
  REQUIRE(slurm_logs == 2);
  const auto again = snakemake(dir, "--profile " + test::shell_quote(source_dir() / "workflow" / "profiles" / "slurm"),
                               "manifest.json");
  INFO(again.second);
  REQUIRE(again.first == 0);
  REQUIRE_THAT(again.second, Catch::Contains("Nothing to be done"));
}
