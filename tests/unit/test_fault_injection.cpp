// Fault injection (issue 9): a run killed with SIGKILL at random points, a full disk and a read-only output folder
// must leave the previous good asset folder byte for byte as it was, leave no temporaries a later run trips over, and
// (disk, read-only) end with a clear one-line error and its exit code. A corrupt cached stage result is detected by
// its checksum and recomputed: test_incremental.cpp ("a byte flipped in segment.bin").
//
// The disk tests mount a small tmpfs in a private mount namespace (unshare -m as root, unshare -rm otherwise), so
// they need util-linux's unshare and either root or unprivileged user namespaces.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "pipeline/errors.h"
#include "pipeline/sha256.h"
#include "psmesh/version.h"
#include "support/test_support.h"

using namespace psm;
namespace fs = std::filesystem;

namespace {

struct Small {
  fs::path dir, exam, seeds, config;
};

//! A small phantom (96 x 80 x 32 at 1.8 x 1.8 x 5 mm) and the fast test configuration: a whole run takes seconds.
const Small& small() {
  static Small s = [] {
    Small x;
    x.dir = test::fresh_dir("fault-" + std::to_string(::getpid()));
    const auto r = test::run_cli({"phantom", "-o", (x.dir / "ph").string(), "--size", "96", "80", "32", "--spacing",
                                  "1.8", "1.8", "5", "--seed", "1", "--progress", "none"});
    if (r.exit_code != 0) FAIL("phantom: " << r.err);
    x.exam = x.dir / "ph" / "phantom.nii.gz";
    x.seeds = x.dir / "ph" / "liver_seeds.mrk.json";
    x.config = fs::path(PSMESH_SOURCE_DIR) / "tests" / "fixtures" / "fast_config.json";
    return x;
  }();
  return s;
}

std::vector<std::string> run_args(const fs::path& out) {
  const Small& s = small();
  return {"run", s.exam.string(), "--seeds", s.seeds.string(), "--config", s.config.string(),
          "-o",  out.string(),    "--quiet", "--force"};
}

std::vector<std::string> entries(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

std::map<std::string, std::string> key_values(const std::string& text) {
  std::map<std::string, std::string> kv;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    const auto eq = line.find('=');
    if (eq != std::string::npos) kv[line.substr(0, eq)] = line.substr(eq + 1);
  }
  return kv;
}

//! Runs `script` (sh) in a private mount namespace; its stdout.
std::string in_mount_namespace(const fs::path& script) {
  const std::string unshare = ::geteuid() == 0 ? "unshare -m" : "unshare -rm";
  const auto [status, out] = test::run_shell(unshare + " sh " + script.string() + " 2>&1");
  INFO("script output:\n" << out);
  if (out.find("mount=ok") == std::string::npos)
    FAIL("cannot mount a tmpfs in a private mount namespace ("
         << unshare
         << "): run as root or enable unprivileged user "
            "namespaces (sysctl kernel.unprivileged_userns_clone=1)");
  REQUIRE(status == 0);
  return out;
}

//! A whole asset: asset.json, report.json and the QA page, and every file asset.json lists with its size and SHA-256.
bool complete_asset(const fs::path& asset) {
  for (const char* name : {"asset.json", "report.json", "qa_report.html"})
    if (!fs::exists(asset / name)) return false;
  std::ifstream in(asset / "asset.json");
  const nlohmann::json manifest = nlohmann::json::parse(in, nullptr, false);
  if (manifest.is_discarded() || !manifest.contains("files") || manifest["files"].empty()) return false;
  for (const auto& f : manifest["files"]) {
    const fs::path file = asset / f.at("path").get<std::string>();
    std::error_code ec;
    if (!fs::is_regular_file(file, ec) || fs::file_size(file, ec) != f.at("bytes").get<std::uintmax_t>() ||
        sha256_file(file) != f.at("sha256").get<std::string>())
      return false;
  }
  return true;
}

}  // namespace

TEST_CASE("a run killed with SIGKILL at random points leaves the previous asset untouched and no stray files",
          "[fault][e2e]") {
  const Small& s = small();
  const fs::path parent = s.dir / "kill";
  fs::create_directories(parent);
  const fs::path asset = parent / "asset";
  const auto t0 = std::chrono::steady_clock::now();
  const auto good = test::run_cli(run_args(asset));
  const double run_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  INFO(good.err);
  REQUIRE(good.exit_code == 0);
  const std::string good_hash = sha256_tree(asset);
  REQUIRE(complete_asset(asset));  // the check a kill after the publish must pass
  const std::vector<std::string> good_entries = entries(parent);  // just "asset"
  REQUIRE(good_entries == std::vector<std::string>{"asset"});

  std::mt19937 rng(20261214);  // fixed: the same kill points on every run of the test
  // Up to 70 % of the measured run: runs vary (load, ASan), and a point after the publish tests less.
  std::uniform_real_distribution<double> when(0.0, 0.7 * run_s);
  int killed_mid_run = 0, killed_after_publish = 0;
  std::string hash = good_hash, report_hash = sha256_file(asset / "report.json");
  for (int k = 0; k < 8; ++k) {
    const double delay = when(rng);
    const pid_t pid = test::spawn_cli(run_args(asset), "/dev/null", "/dev/null");
    REQUIRE(pid > 0);
    std::this_thread::sleep_for(std::chrono::duration<double>(delay));
    ::kill(pid, SIGKILL);
    int status = 0;
    REQUIRE(::waitpid(pid, &status, 0) == pid);
    INFO("kill " << k << " after " << delay << " s of a " << run_s << " s run");
    if (WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) {
      const std::string now = sha256_tree(asset);
      if (now == hash) {
        ++killed_mid_run;  // killed before its publish: the asset was not touched
      } else {
        // Killed after its atomic publish (RENAME_EXCHANGE), while removing the old asset or exiting: the asset is
        // the new run's, and it must be complete, never a mix (every file asset.json lists, with its SHA-256).
        ++killed_after_publish;
        CHECK(complete_asset(asset));
        CHECK(sha256_file(asset / "report.json") != report_hash);  // a new run's report, not an edit in place
        hash = now;
        report_hash = sha256_file(asset / "report.json");
      }
    } else {
      // It finished before the kill: a complete new asset (report.json differs: it holds clock times).
      REQUIRE(WIFEXITED(status));
      REQUIRE(WEXITSTATUS(status) == 0);
      REQUIRE(fs::exists(asset / "asset.json"));
      hash = sha256_tree(asset);
      report_hash = sha256_file(asset / "report.json");
    }
  }
  INFO(killed_mid_run << " kills before the publish, " << killed_after_publish << " after it");
  CHECK(killed_mid_run >= 4);  // at least half the points fall inside the run, before its publish
  // The next run cleans up what the killed ones left (their staging folders) and succeeds.
  const auto after = test::run_cli(run_args(asset));
  INFO(after.err);
  REQUIRE(after.exit_code == 0);
  CHECK(entries(parent) == good_entries);
  CHECK(fs::exists(asset / "asset.json"));
}

TEST_CASE("a full disk and a read-only output folder give clear errors and keep the previous asset", "[fault][e2e]") {
  const Small& s = small();
  // Measure one asset, then size a tmpfs that holds it but not a second copy (the staging folder of a new run).
  const fs::path probe = s.dir / "probe";
  const auto r = test::run_cli(run_args(probe));
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  std::uintmax_t bytes = 0;
  for (const auto& e : fs::recursive_directory_iterator(probe))
    if (e.is_regular_file()) bytes += e.file_size();
  const std::uintmax_t tmpfs_kib = (bytes * 3 / 2) / 1024;  // 1.5 assets
  fs::remove_all(probe);

  const fs::path mnt = s.dir / "mnt";
  fs::create_directories(mnt);
  std::string cli = PSMESH_CLI_PATH;
  auto quoted = [](const std::string& a) { return "'" + a + "'"; };
  std::string args;
  for (const auto& a : run_args(mnt / "asset")) args += " " + quoted(a);
  const fs::path script = s.dir / "disk_faults.sh";
  std::ofstream(script) << "set -u\n"
                        << "M=" << quoted(mnt.string()) << "\n"
                        << "mount -t tmpfs -o size=" << tmpfs_kib << "k tmpfs \"$M\" && echo mount=ok || exit 0\n"
                        << "hash() { (cd \"$M/asset\" && find . -type f -exec sha256sum {} + | sort | sha256sum); }\n"
                        << quoted(cli) << args << " 2>/dev/null; echo good_rc=$?\n"
                        << "echo good_hash=$(hash)\n"
                        << quoted(cli) << args << " 2>\"$M.err\"; echo full_rc=$?\n"
                        << "echo full_err=$(cat \"$M.err\" | tr '\\n' '|')\n"
                        << "echo full_hash=$(hash)\n"
                        << "echo full_entries=$(ls -A \"$M\" | tr '\\n' ' ')\n"
                        << "mount -o remount,ro \"$M\" && echo ro=ok\n"
                        << quoted(cli) << args << " 2>\"$M.err\"; echo ro_rc=$?\n"
                        << "echo ro_err=$(cat \"$M.err\" | tr '\\n' '|')\n"
                        << "echo ro_hash=$(hash)\n"
                        << "umount \"$M\"\n";
  const auto kv = key_values(in_mount_namespace(script));
  REQUIRE(kv.at("good_rc") == "0");
  REQUIRE(kv.at("good_hash").size() > 10);

  // Full disk: exit 9 with the system's reason on one line, the good asset as it was, no staging folder left.
  CHECK(kv.at("full_rc") == std::to_string(static_cast<int>(ExitCode::OutputError)));
  CHECK_THAT(kv.at("full_err"), Catch::StartsWith("psmesh: error: ") && Catch::Contains("No space left on device"));
  CHECK(std::count(kv.at("full_err").begin(), kv.at("full_err").end(), '|') == 1);  // one line
  CHECK(kv.at("full_hash") == kv.at("good_hash"));
  CHECK(kv.at("full_entries") == "asset");

  // Read-only file system: exit 9, "not writable" with the reason, the asset as it was.
  REQUIRE(kv.at("ro") == "ok");
  CHECK(kv.at("ro_rc") == std::to_string(static_cast<int>(ExitCode::OutputError)));
  CHECK_THAT(kv.at("ro_err"), Catch::Contains("not writable") && Catch::Contains("Read-only file system"));
  CHECK(kv.at("ro_hash") == kv.at("good_hash"));
}
