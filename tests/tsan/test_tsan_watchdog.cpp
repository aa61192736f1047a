// ThreadSanitizer tests of RunWatchdog (pipeline/limits.h): its own thread reads the caller's cancel flag, measures
// the resident memory and writes the stop flag and the reason, while several threads of the run poll stop_flag(),
// call set_stage() and throw_reason(). The timeout, cancel and memory paths and the hard stop are each driven to the
// end, and the watchdog is used the way the runner uses it, as the cancel flag of a parallel deformation.
#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "pipeline/errors.h"
#include "pipeline/limits.h"
#include "pipeline/progress.h"
#include "stages/preprocess/preprocess.h"
#include "stages/segment/deform.h"
#include "support/synthetic_volumes.h"

using namespace psm;

namespace {

using Clock = std::chrono::steady_clock;

//! What one polling thread saw.
struct Seen {
  bool stopped = false;
  int kind = 0;  // 0 = throw_reason returned, 1 = TimeoutError, 2 = ResourceLimitError, 3 = something else
  std::string message;
};

//! `threads` threads each poll the stop flag (calling set_stage now and then) until it is set or `patience` has
//! passed, then call throw_reason(). Returns what each saw.
std::vector<Seen> poll_from_threads(RunWatchdog& dog, int threads, std::chrono::seconds patience) {
  std::vector<Seen> seen(static_cast<std::size_t>(threads));
  std::vector<std::thread> pool;
  const auto deadline = Clock::now() + patience;
  for (int t = 0; t < threads; ++t)
    pool.emplace_back([&, t] {
      Seen& s = seen[static_cast<std::size_t>(t)];
      for (long n = 0; Clock::now() < deadline; ++n) {
        if (dog.stop_flag()->load()) {
          s.stopped = true;
          break;
        }
        if (n % 64 == 0) dog.set_stage("stage" + std::to_string(t));
        (void)dog.peak_rss_seen_mb();
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
      try {
        dog.throw_reason();
      } catch (const TimeoutError& e) {
        s.kind = 1, s.message = e.what();
      } catch (const ResourceLimitError& e) {
        s.kind = 2, s.message = e.what();
      } catch (...) {
        s.kind = 3;
      }
    });
  for (auto& th : pool) th.join();
  return seen;
}

}  // namespace

TEST_CASE("tsan watchdog: a timeout stops every polling thread with a TimeoutError", "[tsan][limits]") {
  std::atomic<bool> cancel{false};
  RunWatchdog dog({.max_memory_mb = 0.0, .timeout_s = 0.3}, &cancel);
  const std::vector<Seen> seen = poll_from_threads(dog, 4, std::chrono::seconds(60));
  for (const Seen& s : seen) {
    CHECK(s.stopped);
    CHECK(s.kind == 1);
    CHECK_THAT(s.message, Catch::Contains("time limit of 0.3 s") && Catch::Contains("in the stage"));
  }
  CHECK(dog.peak_rss_seen_mb() > 0.0);
  CHECK_FALSE(cancel.load());  // the watchdog never writes the caller's flag
}

TEST_CASE("tsan watchdog: the caller's cancel flag, set from another thread, is forwarded", "[tsan][limits]") {
  std::atomic<bool> cancel{false};
  RunWatchdog dog({.max_memory_mb = 0.0, .timeout_s = 0.0}, &cancel);
  std::thread canceller([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    cancel = true;
  });
  const std::vector<Seen> seen = poll_from_threads(dog, 3, std::chrono::seconds(60));
  canceller.join();
  for (const Seen& s : seen) {
    CHECK(s.stopped);
    CHECK(s.kind == 0);  // cancelled by the caller, not by a limit: throw_reason returns
  }
}

TEST_CASE("tsan watchdog: resident memory over the budget stops the run with a ResourceLimitError", "[tsan][limits]") {
  // 1 MiB: less than any process's resident set, so the first measurement is over the budget.
  RunWatchdog dog({.max_memory_mb = 1.0, .timeout_s = 0.0}, nullptr);
  const std::vector<Seen> seen = poll_from_threads(dog, 3, std::chrono::seconds(60));
  for (const Seen& s : seen) {
    CHECK(s.stopped);
    CHECK(s.kind == 2);
    CHECK_THAT(s.message, Catch::Contains("over its budget of 1 MiB (--max-memory)"));
  }
}

TEST_CASE("tsan watchdog: a run that does not stop gets the hard stop, once, from the watchdog's thread",
          "[tsan][limits]") {
  // Timeout 0.1 s, grace max(5 s, 10 %) = 5 s: the callback runs on the watchdog's thread while this thread waits.
  std::mutex m;
  std::condition_variable cv;
  int calls = 0;
  std::string why;
  {
    RunWatchdog dog({.max_memory_mb = 0.0, .timeout_s = 0.1}, nullptr, [&](const std::string& text) {
      std::lock_guard lock(m);
      ++calls;
      why = text;
      cv.notify_all();
    });
    dog.set_stage("tetrahedralize");
    std::unique_lock lock(m);
    REQUIRE(cv.wait_for(lock, std::chrono::seconds(60), [&] { return calls > 0; }));
    CHECK(dog.stop_flag()->load());
    lock.unlock();
    std::this_thread::sleep_for(std::chrono::milliseconds(300));  // more watchdog rounds: no second call
  }                                                               // the destructor joins the watchdog's thread
  CHECK(calls == 1);
  CHECK_THAT(why, Catch::Contains("in the tetrahedralize stage"));
}

TEST_CASE("tsan watchdog: watchdogs started and destroyed from several threads at once", "[tsan][limits]") {
  // Construction starts the thread, destruction wakes and joins it; nothing is shared between the watchdogs but
  // the caller's flag, read by all.
  std::atomic<bool> cancel{false};
  std::atomic<int> stopped{0};
  std::vector<std::thread> pool;
  for (int t = 0; t < 4; ++t)
    pool.emplace_back([&] {
      for (int round = 0; round < 5; ++round) {
        RunWatchdog dog({.max_memory_mb = 0.0, .timeout_s = 0.0}, &cancel);
        dog.set_stage("round " + std::to_string(round));
        if (round == 4) {
          while (!dog.stop_flag()->load()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
          ++stopped;
        }
      }
    });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  cancel = true;
  for (auto& th : pool) th.join();
  CHECK(stopped.load() == 4);
}

TEST_CASE("tsan watchdog: its stop flag cancels a parallel deformation at the timeout", "[tsan][limits][deform]") {
  // As the runner does: the stages' Progress polls the watchdog's stop flag; deform runs 2 mesh workers and cannot
  // finish on its own (no convergence, unreachable iteration count), so only the timeout ends it.
  test::SyntheticVolume f = test::make_synthetic_volume("l_shape", {.voxel_mm = 1.5});
  diffuse_perona_malik_with_threads(f.volume, SmoothOptions{}, 2);
  DeformOptions o;
  o.features.window = false;
  o.features.percentile = true;
  o.sphere.side = 8;
  o.iteration.max_iterations = 100000;
  o.iteration.convergence = ConvergenceMeasure::P99;
  o.iteration.convergence_mm = 1e-12;
  o.iteration.threads = 2;
  std::vector<SphereSeed> seeds;
  for (const Vec3& p : f.seeds_lps_mm) seeds.push_back({0, p});
  REQUIRE(seeds.size() == 2);

  std::atomic<bool> caller_cancel{false};
  RunWatchdog dog({.max_memory_mb = 0.0, .timeout_s = 0.5}, &caller_cancel);
  dog.set_stage("segment");
  std::atomic<int> iterations{0};
  const Progress progress([&](double) { ++iterations; }, dog.stop_flag());
  CHECK_THROWS_AS(deform(f.volume, seeds, 1, o, progress), Cancelled);
  CHECK(iterations.load() < 100000);
  CHECK_THROWS_WITH(dog.throw_reason(), Catch::Contains("time limit of 0.5 s") && Catch::Contains("segment stage"));
}
