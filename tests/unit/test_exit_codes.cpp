// The README's exit-code table is the documentation build tools rely on: every ExitCode must be in it with its name.
#include <catch2/catch.hpp>

#include <regex>
#include <string>

#include "pipeline/errors.h"
#include "psmesh/version.h"
#include "support/test_support.h"

TEST_CASE("README lists every exit code with its name", "[cli]") {
  const std::string readme = psm::test::read_file(std::string(PSMESH_SOURCE_DIR) + "/README.md");
  REQUIRE(!readme.empty());
  for (int code = 0; code <= static_cast<int>(psm::ExitCode::Timeout); ++code) {
    const std::string name = psm::exit_code_name(static_cast<psm::ExitCode>(code));
    INFO("exit code " << code << " (" << name << ")");
    REQUIRE(name != "unknown");
    REQUIRE(std::regex_search(readme, std::regex("\\n\\| " + std::to_string(code) + " \\| " + name + " \\|")));
  }
}
