// The installed package as a build tool sees it: `cmake --install` of this build into a fresh prefix, then a tiny
// consumer project (tests/consumer) that finds psmesh with find_package, runs it through the C++ API and builds two
// assets with psmesh_add_asset; a second build does nothing and a touched or edited input rebuilds only its asset.
#include <catch2/catch.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "psmesh/version.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using namespace psm;

namespace {

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

std::pair<int, std::string> build(const fs::path& build_dir) {
  return test::run_shell("cmake --build " + q(build_dir) + " 2>&1");
}

}  // namespace

TEST_CASE("installed package: find_package(psmesh), the C++ API and psmesh_add_asset with correct dependencies",
          "[install][e2e]") {
  const fs::path dir = test::fresh_dir("install_package");
  const fs::path prefix = dir / "prefix";
  {
    const auto [rc, out] =
        test::run_shell("cmake --install " + q(PSMESH_BUILD_DIR) + " --prefix " + q(prefix) + " 2>&1");
    INFO(out);
    REQUIRE(rc == 0);
  }
  for (const char* f : {"bin/psmesh", "include/psmesh/psmesh.h", "include/psmesh/detail/pipeline/config.h",
                        "lib/cmake/psmesh/psmeshConfig.cmake", "lib/cmake/psmesh/psmeshConfigVersion.cmake",
                        "lib/cmake/psmesh/psmeshTargets.cmake", "lib/cmake/psmesh/PsmeshAddAsset.cmake"})
    CHECK(fs::exists(prefix / f));
  bool have_library = false;
  for (const auto& e : fs::directory_iterator(prefix / "lib"))
    have_library |= e.path().filename().string().starts_with("libpsmesh.so");
  CHECK(have_library);
  {  // the installed CLI runs on its own
    const auto [rc, out] = test::run_shell(q(prefix / "bin" / "psmesh") + " --version");
    CHECK(rc == 0);
    CHECK(out.find(PSMESH_VERSION) != std::string::npos);
  }

  // Two small exams (different noise) and one fast config per asset.
  for (const char* name : {"a", "b"}) {
    const auto r = test::run_cli({"phantom", "-o", (dir / name).string(), "--size", "96", "80", "32", "--spacing",
                                  "1.8", "1.8", "5", "--seed", name[0] == 'a' ? "1" : "2", "--progress", "none"});
    REQUIRE(r.exit_code == 0);
    fs::copy_file(fs::path(PSMESH_SOURCE_DIR) / "tests/fixtures/fast_config.json", dir / name / "config.json");
  }
  const fs::path bdir = dir / "consumer";
  {
    std::string cmd = "cmake -S " + q(fs::path(PSMESH_SOURCE_DIR) / "tests/consumer") + " -B " + q(bdir) +
                      " -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH=" + q(prefix);
    for (const char* name : {"a", "b"}) {
      const std::string up = name[0] == 'a' ? "A" : "B";
      cmd += " -DEXAM_" + up + "=" + q(dir / name / "phantom.nii.gz") + " -DSEEDS_" + up + "=" +
             q(dir / name / "liver_seeds.mrk.json") + " -DCONFIG_" + up + "=" + q(dir / name / "config.json");
    }
    const auto [rc, out] = test::run_shell(cmd + " 2>&1");
    INFO(out);
    REQUIRE(rc == 0);
  }

  // First build: the consumer program compiles against the installed headers and library; both assets are made.
  {
    const auto [rc, out] = build(bdir);
    INFO(out);
    REQUIRE(rc == 0);
    CHECK(out.find("psmesh: asset asset_a") != std::string::npos);
    CHECK(out.find("psmesh: asset asset_b") != std::string::npos);
  }
  for (const char* name : {"a", "b"}) REQUIRE(fs::exists(bdir / "assets" / name / "asset.json"));
  {
    const auto [rc, out] = test::run_shell(q(bdir / "api_consumer") + " " + q(dir / "a" / "phantom.nii.gz") + " " +
                                           q(dir / "a" / "liver_seeds.mrk.json") + " " + q(dir / "a" / "config.json") +
                                           " " + q(dir / "api") + " 2>&1");
    INFO(out);
    CHECK(rc == 0);
    CHECK(out.find("ALL OK") != std::string::npos);
  }

  // Second build: nothing to do.
  const auto times_a = test::file_times(bdir / "assets" / "a"), times_b = test::file_times(bdir / "assets" / "b");
  {
    const auto [rc, out] = build(bdir);
    INFO(out);
    CHECK(rc == 0);
    CHECK(out.find("no work to do") != std::string::npos);
  }

  // Touching exam a re-runs asset a only; psmesh finds the content unchanged and leaves every file as it was.
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));  // a newer mtime on coarse file systems
  fs::last_write_time(dir / "a" / "phantom.nii.gz", fs::file_time_type::clock::now());
  {
    const auto [rc, out] = build(bdir);
    INFO(out);
    CHECK(rc == 0);
    CHECK(out.find("psmesh: asset asset_a") != std::string::npos);
    CHECK(out.find("psmesh: asset asset_b") == std::string::npos);
  }
  CHECK(test::file_times(bdir / "assets" / "a") == times_a);
  CHECK(test::file_times(bdir / "assets" / "b") == times_b);

  // Editing b's config (a tetrahedralize parameter) rebuilds asset b only, and psmesh re-runs only the stages from
  // tetrahedralize on: segment and assemble are restored from the last run.
  {
    std::ofstream(dir / "b" / "config.json")
        << R"({"segment": {"sphere": {"side": 12}, "iteration": {"max_iterations": 30}},
               "tetrahedralize": {"min_dihedral_deg": 9}})";
  }
  {
    const auto [rc, out] = build(bdir);
    INFO(out);
    CHECK(rc == 0);
    CHECK(out.find("psmesh: asset asset_b") != std::string::npos);
    CHECK(out.find("psmesh: asset asset_a") == std::string::npos);
  }
  CHECK(test::file_times(bdir / "assets" / "a") == times_a);
  const auto report = nlohmann::json::parse(test::read_file(bdir / "assets" / "b" / "report.json"));
  std::map<std::string, bool> restored;
  for (const auto& s : report.at("stages")) restored[s.at("name")] = s.at("restored").get<bool>();
  CHECK(restored.at("segment"));
  CHECK(restored.at("assemble"));
  CHECK_FALSE(restored.at("tetrahedralize"));
  CHECK_FALSE(restored.at("export"));
  CHECK(report.at("parameters").at("tetrahedralize").at("min_dihedral_deg") == 9.0);
}
