#include <catch2/catch.hpp>

#include <fstream>

#include "pipeline/config.h"
#include "pipeline/errors.h"
#include "support/test_support.h"

using namespace psm;

TEST_CASE("every parameter has documentation, and numeric ones a range that holds the default", "[config]") {
  Config c;
  int count = 0;
  for (auto& g : c.groups())
    for (auto& p : g.params) {
      ++count;
      INFO(g.name << "." << p.key);
      REQUIRE(!p.doc.empty());
      if (p.kind == ParamKind::Real || p.kind == ParamKind::Integer) {
        const double v = p.get().get<double>();
        REQUIRE((v >= p.min || (p.zero_allowed && v == 0.0)));
        REQUIRE(v <= p.max);
      }
      REQUIRE_NOTHROW(p.set(p.get(), g.name + "." + p.key));  // the default validates
    }
  REQUIRE(count >= 10);
}

TEST_CASE("config JSON: nested and dotted keys, comments, later files override earlier", "[config]") {
  Config c;
  apply_config_json(c, nlohmann::json::parse(R"({"preprocess": {"smooth": {"iterations": 3, "method": "gradient"}},
                                                 "ingest.modality": "MR"})"),
                    "test");
  REQUIRE(c.preprocess.smooth.iterations == 3);
  REQUIRE(c.preprocess.smooth.method == SmoothMethod::GradientAnisotropic);
  REQUIRE(c.ingest.modality == Modality::MR);
  const auto dir = test::fresh_dir("config");
  std::ofstream(dir / "c.json") << "// comment\n{\"preprocess\": {\"crop\": {\"margin_mm\": 12.5}}}\n";
  load_config_file(c, dir / "c.json");
  REQUIRE(c.preprocess.crop.margin_mm == 12.5);
  REQUIRE(c.preprocess.smooth.iterations == 3);
  const auto j = config_to_json(c);
  REQUIRE(j["preprocess"]["crop"]["margin_mm"] == 12.5);
  REQUIRE(j["ingest"]["modality"] == "MR");
}

TEST_CASE("config errors name the parameter, the value and the allowed range", "[config]") {
  Config c;
  REQUIRE_THROWS_AS(apply_override(c, "preprocess.smooth.iteratons=3"), ConfigError);
  REQUIRE_THROWS_WITH(apply_override(c, "preprocess.smooth.iteratons=3"),
                      Catch::Contains("unknown parameter 'preprocess.smooth.iteratons'") &&
                          Catch::Contains("did you mean 'preprocess.smooth.iterations'"));
  REQUIRE_THROWS_WITH(apply_override(c, "preprocess.smooth.iterations=1000"),
                      Catch::Contains("'preprocess.smooth.iterations'") && Catch::Contains("1000") &&
                          Catch::Contains("[0, 100]"));
  REQUIRE_THROWS_WITH(apply_override(c, "preprocess.crop.margin_mm=abc"), Catch::Contains("not a number"));
  REQUIRE_THROWS_WITH(apply_override(c, "preprocess.smooth.iterations=2.5"), Catch::Contains("whole number"));
  REQUIRE_THROWS_WITH(apply_override(c, "preprocess.smooth.method=median"),
                      Catch::Contains("one of: none, curvature, gradient"));
  REQUIRE_THROWS_WITH(apply_override(c, "preprocess.crop.enabled=maybe"), Catch::Contains("true or false"));
  REQUIRE_THROWS_WITH(apply_config_json(c, nlohmann::json::parse(R"({"preprocess": {"crop": {"margin_mm": "5"}}})"),
                                        "file x"),
                      Catch::Contains("file x") && Catch::Contains("not a number"));
  REQUIRE_THROWS_AS(apply_override(c, "no-equals-sign"), ConfigError);
  // A parameter where 0 means "no limit" and anything else must reach its minimum: refused when the configuration is
  // read, not when the assemble stage starts after the stages before it have run.
  REQUIRE_THROWS_WITH(
      apply_override(c, "assemble.mask_max_mvoxels=0.5"),
      Catch::Contains("'assemble.mask_max_mvoxels' = 0.5: out of range") && Catch::Contains("0 or [1, 100000]"));
  REQUIRE_NOTHROW(apply_override(c, "assemble.mask_max_mvoxels=0"));
  REQUIRE(c.assemble.mask_max_mvoxels == 0.0);
  REQUIRE_NOTHROW(apply_override(c, "assemble.mask_max_mvoxels=1"));
  REQUIRE_THROWS_WITH(apply_override(c, "assemble.mask_max_mvoxels=-1"), Catch::Contains("out of range"));
  c.assemble.mask_max_mvoxels = AssembleOptions{}.mask_max_mvoxels;
  REQUIRE(c.preprocess.smooth.iterations == SmoothOptions{}.iterations);  // failed overrides changed nothing
  const auto dir = test::fresh_dir("config-bad");
  std::ofstream(dir / "bad.json") << "{not json";
  REQUIRE_THROWS_AS(load_config_file(c, dir / "bad.json"), ConfigError);
  REQUIRE_THROWS_AS(load_config_file(c, dir / "missing.json"), InputNotFound);
}
