// Resource limits (pipeline/limits.h): the memory estimate made from an exam's header, and the watchdog that stops a
// run at its wall-time limit or memory budget. The CLI side (exit codes 15 and 16, nothing written) is in
// test_bad_input.cpp.
#include <catch2/catch.hpp>
#include <chrono>
#include <thread>

#include "pipeline/errors.h"
#include "pipeline/limits.h"

using namespace psm;

namespace {

Grid mr_grid() {  // mr_chaos_t2spir_02 of ../shared/data: 256 x 256 x 31 at 1.25 x 1.25 x 7.7 mm
  Grid g;
  g.size = {256, 256, 31};
  g.spacing_mm = {1.25, 1.25, 7.7};
  return g;
}

//! Waits up to `seconds` for the watchdog's stop flag.
bool stops_within(const RunWatchdog& w, double seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    if (w.stop_flag()->load()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return w.stop_flag()->load();
}

}  // namespace

TEST_CASE("the memory estimate covers the peaks measured on a real MR liver, without being absurd", "[limits]") {
  // report.json of psmesh on mr_chaos_t2spir_02 (issue 7's evaluation): 10,561,536 work voxels, assemble peak
  // 2215 MiB, preprocess and segment peaks 152 and 163 MiB.
  const MemoryEstimate e = estimate_run_memory(mr_grid(), 2, 10561536, 100000000);
  CHECK(e.exam_voxels == 256 * 256 * 31);
  CHECK(e.assemble_mb >= 2215.0);
  CHECK(e.assemble_mb <= 3.0 * 2215.0);
  CHECK(e.preprocess_mb >= 152.0);
  CHECK(e.segment_mb >= 163.0);
  CHECK(e.peak_mb() == Approx(e.assemble_mb));
  CHECK_THAT(e.describe(), Catch::Contains("assemble") && Catch::Contains("MiB"));
}

TEST_CASE("the assemble estimate is bounded by the mask grid's cap: a liver on a 0.8 mm CT is not refused",
          "[limits]") {
  // ct_totalseg_example resampled to 0.8 x 0.8 x 1.0 mm (457 x 378 x 336 voxels): its ROI grew to 457 x 335 x 420
  // work voxels at 0.8 mm. psmesh run peaked in assemble at 5016 MiB with its mask grid at 0.4 mm (about 114 M
  // voxels), and at 3295 MiB now (capped: 99.9 M at 0.418 mm; dilations kept as levels); with the estimate per work
  // voxel alone it was refused at 18.3 GiB on a 24 GB machine (75 % budget: 17.7 GiB).
  Grid ct;
  ct.size = {457, 378, 336};
  ct.spacing_mm = {0.8, 0.8, 1.0};
  const std::int64_t work = 457LL * 335 * 420;
  const MemoryEstimate capped = estimate_run_memory(ct, 2, work, 100000000);
  const MemoryEstimate uncapped = estimate_run_memory(ct, 2, work, 0);
  CHECK(capped.assemble_mb >= 5016.0);
  CHECK(capped.peak_mb() < 0.75 * 24.0 * 1024.0 * 0.5);  // half the budget of a 24 GB machine
  CHECK(uncapped.assemble_mb > 18.0 * 1024.0);
  CHECK(capped.preprocess_mb == uncapped.preprocess_mb);
  // A small work volume keeps the per-work-voxel figure (the cap does not raise it).
  CHECK(estimate_run_memory(mr_grid(), 2, 10561536, 100000000).assemble_mb ==
        estimate_run_memory(mr_grid(), 2, 10561536, 0).assemble_mb);
}

TEST_CASE("the work-volume estimate is the seeds' box plus the margin, clipped to the exam, at the work spacing",
          "[limits]") {
  const Grid g = mr_grid();  // 320 x 320 x 238.7 mm
  // No crop: the whole exam at 1.25 mm isotropic: 256 x 256 x ceil(31 * 7.7 / 1.25) = 191.
  CHECK(work_voxels_estimate(g, false, {0, 0, 0}, {0, 0, 0}, 60.0, 0.0) == 256LL * 256 * 191);
  // Negative spacing: no resampling, the exam's own voxels.
  CHECK(work_voxels_estimate(g, false, {0, 0, 0}, {0, 0, 0}, 60.0, -1.0) == 256LL * 256 * 31);
  // One seed at (100, 100, 100) mm, 20 mm margin: about 40 mm per axis, i.e. 33 + 1 voxels in i, j and 6-7 slices.
  const std::int64_t small = work_voxels_estimate(g, true, {100, 100, 100}, {100, 100, 100}, 20.0, 0.0);
  CHECK(small >= 32LL * 32 * 32);
  CHECK(small <= 40LL * 40 * 45);
  // A margin larger than the exam is clipped to it.
  CHECK(work_voxels_estimate(g, true, {100, 100, 100}, {100, 100, 100}, 5000.0, 0.0) == 256LL * 256 * 191);
}

TEST_CASE("an estimate over the budget is refused with the figures and the flag named", "[limits]") {
  const MemoryEstimate e = estimate_run_memory(mr_grid(), 2, 10561536, 100000000);
  LimitsOptions limits;
  limits.max_memory_mb = 1000.0;
  try {
    check_memory_estimate(e, limits, "the exam x.nii.gz");
    FAIL("not refused");
  } catch (const ResourceLimitError& err) {
    CHECK(err.exit_code() == 15);
    CHECK_THAT(err.what(), Catch::StartsWith("the exam x.nii.gz would need an estimated") &&
                               Catch::Contains("--max-memory") && Catch::Contains("1000 MiB") &&
                               Catch::Contains("assemble.mask_max_mvoxels"));  // assemble is the peak here
  }
  try {  // without a cap the hint is to set one
    check_memory_estimate(estimate_run_memory(mr_grid(), 2, 10561536, 0), limits, "x");
    FAIL("not refused");
  } catch (const ResourceLimitError& err) {
    CHECK_THAT(err.what(), Catch::Contains("or cap the assemble stage's mask grid (assemble.mask_max_mvoxels)"));
  }
  limits.max_memory_mb = 1e6;
  CHECK_NOTHROW(check_memory_estimate(e, limits, "x"));
  limits.max_memory_mb = 0.0;  // the default: 75 % of physical memory
  CHECK(memory_budget_mb(limits) == Approx(0.75 * physical_memory_mb()));
  CHECK(physical_memory_mb() > 100.0);
  CHECK(current_rss_mb() > 1.0);
}

TEST_CASE("the watchdog stops a run at its time limit and names it", "[limits]") {
  LimitsOptions limits;
  limits.timeout_s = 0.2;
  RunWatchdog w(limits, nullptr);
  w.set_stage("segment");
  CHECK_FALSE(w.stop_flag()->load());
  REQUIRE(stops_within(w, 5.0));
  try {
    w.throw_reason();
    FAIL("no reason thrown");
  } catch (const TimeoutError& e) {
    CHECK(e.exit_code() == 16);
    CHECK_THAT(e.what(), Catch::Contains("0.2 s (--timeout)") && Catch::Contains("segment stage"));
  }
}

TEST_CASE("the watchdog forwards the caller's cancel flag and then throws nothing of its own", "[limits]") {
  std::atomic<bool> cancel{false};
  RunWatchdog w(LimitsOptions{}, &cancel);
  std::this_thread::sleep_for(std::chrono::milliseconds(120));
  CHECK_FALSE(w.stop_flag()->load());
  cancel.store(true);
  REQUIRE(stops_within(w, 5.0));
  CHECK_NOTHROW(w.throw_reason());
}

TEST_CASE("the watchdog stops a run whose resident memory passes the budget", "[limits]") {
  LimitsOptions limits;
  limits.max_memory_mb = 1.0;  // this test process has far more resident
  RunWatchdog w(limits, nullptr);
  REQUIRE(stops_within(w, 5.0));
  CHECK(w.peak_rss_seen_mb() > 1.0);
  CHECK_THROWS_AS(w.throw_reason(), ResourceLimitError);
}

TEST_CASE("a timed-out run that does not stop is ended by the hard stop after the grace period", "[limits]") {
  LimitsOptions limits;
  limits.timeout_s = 0.1;  // grace: max(5 s, 10 %) = 5 s
  std::atomic<int> calls{0};
  std::string why;
  std::mutex m;
  {
    RunWatchdog w(limits, nullptr, [&](const std::string& text) {
      std::lock_guard<std::mutex> lock(m);
      why = text;
      ++calls;
    });
    REQUIRE(stops_within(w, 5.0));
    std::this_thread::sleep_for(std::chrono::milliseconds(2000));
    CHECK(calls.load() == 0);  // still within the grace period
    const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (calls.load() == 0 && std::chrono::steady_clock::now() < end)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  CHECK(calls.load() == 1);
  std::lock_guard<std::mutex> lock(m);
  CHECK_THAT(why, Catch::Contains("--timeout"));
}
