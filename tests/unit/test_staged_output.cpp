#include <catch2/catch.hpp>

#include <unistd.h>

#include <fstream>

#include "pipeline/errors.h"
#include "pipeline/staged_output.h"
#include "support/test_support.h"

using namespace psm;
namespace fs = std::filesystem;

TEST_CASE("staged output: commit replaces, failure leaves the previous output untouched", "[output]") {
  const auto root = test::fresh_dir("staged");
  const auto final_dir = root / "asset";
  {
    StagedOutput out(final_dir);
    REQUIRE(fs::is_directory(out.staging_dir()));
    REQUIRE(!fs::exists(final_dir));
    std::ofstream(out.staging_dir() / "report.json") << "{\"v\": 1}";
    out.commit();
  }
  REQUIRE(test::read_file(final_dir / "report.json") == "{\"v\": 1}");
  fs::path staging;
  {
    StagedOutput out(final_dir);
    staging = out.staging_dir();
    std::ofstream(out.staging_dir() / "report.json") << "{\"v\": 2, half written";
    // no commit: a failed run
  }
  REQUIRE(!fs::exists(staging));
  REQUIRE(test::read_file(final_dir / "report.json") == "{\"v\": 1}");
  {
    StagedOutput out(final_dir);
    std::ofstream(out.staging_dir() / "report.json") << "{\"v\": 3}";
    std::ofstream(out.staging_dir() / "new.txt") << "n";
    out.commit();
  }
  REQUIRE(test::read_file(final_dir / "report.json") == "{\"v\": 3}");
  REQUIRE(fs::exists(final_dir / "new.txt"));
  int leftovers = 0;
  for (const auto& e : fs::directory_iterator(root)) leftovers += e.path() != final_dir;
  REQUIRE(leftovers == 0);
}

TEST_CASE("staged output: refuses foreign folders and files, cleans stale staging of dead runs", "[output]") {
  const auto root = test::fresh_dir("staged-guard");
  fs::create_directories(root / "documents");
  std::ofstream(root / "documents" / "thesis.tex") << "precious";
  REQUIRE_THROWS_WITH(StagedOutput(root / "documents"), Catch::Contains("holds no psmesh report.json"));
  REQUIRE(fs::exists(root / "documents" / "thesis.tex"));
  std::ofstream(root / "file") << "x";
  REQUIRE_THROWS_AS(StagedOutput(root / "file"), OutputError);
  REQUIRE_THROWS_AS(StagedOutput(root / "file" / "sub"), OutputError);
  // a staging folder left by a killed run (pid that cannot exist) is removed
  const auto stale = root / ".asset.psmesh-staging-999999999";
  fs::create_directories(stale);
  StagedOutput out(root / "asset");
  REQUIRE(!fs::exists(stale));
}

TEST_CASE("staged output: a folder that cannot be written is a clear OutputError", "[output]") {
  if (::geteuid() == 0) {
    // root ignores permission bits; /sys refuses new entries to everyone
    REQUIRE_THROWS_WITH(StagedOutput("/sys/psmesh-out"), Catch::Contains("not writable"));
  } else {
    const auto root = test::fresh_dir("staged-ro");
    fs::permissions(root, fs::perms::owner_read | fs::perms::owner_exec);
    REQUIRE_THROWS_WITH(StagedOutput(root / "asset"), Catch::Contains("not writable"));
    fs::permissions(root, fs::perms::owner_all);
  }
}
