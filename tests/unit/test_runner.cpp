#include <catch2/catch.hpp>

#include <atomic>

#include "pipeline/errors.h"
#include "pipeline/pipeline_data.h"
#include "pipeline/runner.h"
#include "support/test_support.h"

using namespace psm;

namespace {

//! A test stage: reports progress in steps, optionally needs a seed count, fails or cancels on request.
class FakeStage final : public Stage {
 public:
  FakeStage(std::string name, std::vector<std::string>& log, bool fail = false) : name_(std::move(name)), log_(log), fail_(fail) {}
  std::string name() const override { return name_; }
  std::string summary() const override { return "fake"; }
  void check_preconditions(const PipelineData& data) const override {
    if (name_ == "needs-seeds" && data.seeds.empty()) throw PreconditionError("needs-seeds: no seeds");
  }
  void run(PipelineData&, StageContext& ctx) const override {
    log_.push_back(name_);
    for (int i = 0; i <= 10; ++i) {
      ctx.progress().check_cancel();
      ctx.progress().report(i / 10.0);
    }
    ctx.metric("answer", 42);
    ctx.warn("something to look at");
    if (fail_) throw SolverError("factorisation failed");
  }

 private:
  std::string name_;
  std::vector<std::string>& log_;
  bool fail_;
};

}  // namespace

TEST_CASE("runner runs stages in order and owns timings, metrics and warnings", "[runner]") {
  std::vector<std::string> log;
  FakeStage a("a", log), b("b", log);
  PipelineData data;
  Console console(ProgressStyle::Quiet);
  RunReport report;
  const auto dir = test::fresh_dir("runner");
  run_stages({&a, &b}, data, dir, console, nullptr, report);
  REQUIRE(log == std::vector<std::string>{"a", "b"});
  REQUIRE(report.status == "ok");
  REQUIRE(report.stages.size() == 2);
  for (const auto& s : report.stages) {
    REQUIRE(s.status == "ok");
    REQUIRE(s.wall_s >= 0.0);
    REQUIRE(s.peak_rss_mb > 0.0);
    REQUIRE(s.metrics["answer"] == 42);
    REQUIRE(s.warnings.size() == 1);
  }
  REQUIRE(report.warnings.size() == 2);
  REQUIRE(report.warnings[0] == "a: something to look at");
}

TEST_CASE("runner: a failing stage is reported and rethrown, later stages not run", "[runner]") {
  std::vector<std::string> log;
  FakeStage a("a", log, /*fail=*/true), b("b", log), n("needs-seeds", log);
  PipelineData data;
  Console console(ProgressStyle::Quiet);
  const auto dir = test::fresh_dir("runner-fail");
  RunReport report;
  REQUIRE_THROWS_AS(run_stages({&a, &b}, data, dir, console, nullptr, report), SolverError);
  REQUIRE(report.status == "failed");
  REQUIRE(report.stages[0].status == "failed");
  REQUIRE(report.stages[0].error == "factorisation failed");
  REQUIRE(report.stages[1].status == "not run");
  REQUIRE(log == std::vector<std::string>{"a"});
  RunReport r2;
  REQUIRE_THROWS_AS(run_stages({&n}, data, dir, console, nullptr, r2), PreconditionError);
  REQUIRE(log.size() == 1);  // preconditions are checked before run()
}

TEST_CASE("runner: cancellation stops at the next check", "[runner]") {
  std::vector<std::string> log;
  FakeStage a("a", log);
  PipelineData data;
  Console console(ProgressStyle::Quiet);
  std::atomic<bool> cancel{true};
  RunReport report;
  REQUIRE_THROWS_AS(run_stages({&a}, data, test::fresh_dir("runner-cancel"), console, &cancel, report), Cancelled);
  REQUIRE(report.status == "cancelled");
  REQUIRE(log.empty());
}

TEST_CASE("progress sub-ranges map into the parent range", "[runner]") {
  std::vector<double> seen;
  Progress p([&](double f) { seen.push_back(f); }, nullptr);
  p.sub(0.5, 1.0).sub(0.0, 0.5).report(0.5);
  p.report(2.0);
  REQUIRE(seen.size() == 2);
  REQUIRE(seen[0] == Approx(0.625));
  REQUIRE(seen[1] == Approx(1.0));
}
