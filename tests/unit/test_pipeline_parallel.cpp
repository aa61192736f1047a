// run_workers (pipeline/parallel.h) on its worker pool: every index runs once per call, the caller is worker 0,
// exceptions come back, nested calls and calls from several threads at once fall back to threads of their own, and a
// forked child gets a pool of its own. Also compiled into the TSan suite (tests/tsan), without the fork case.
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <catch2/catch.hpp>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

#include "pipeline/parallel.h"

using namespace psm;

namespace {

//! run_workers(threads) once: the indices that ran (sorted) and the distinct threads that ran them.
struct Ran {
  std::vector<int> indices;
  std::set<std::thread::id> threads;
  bool caller_was_worker_0 = false;
};

Ran run_once(int threads) {
  Ran ran;
  std::mutex m;
  std::atomic<bool> stop{false};
  const auto caller = std::this_thread::get_id();
  run_workers(threads, stop, [&](int t) {
    std::lock_guard lock(m);
    ran.indices.push_back(t);
    ran.threads.insert(std::this_thread::get_id());
    if (t == 0) ran.caller_was_worker_0 = std::this_thread::get_id() == caller;
  });
  std::sort(ran.indices.begin(), ran.indices.end());
  return ran;
}

std::vector<int> iota(int n) {
  std::vector<int> v(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) v[static_cast<std::size_t>(i)] = i;
  return v;
}

}  // namespace

TEST_CASE("run_workers: every worker index runs once per call, on distinct threads, the caller as worker 0",
          "[parallel]") {
  for (int round = 0; round < 50; ++round)
    for (int threads : {1, 2, 3, 8, 2}) {  // the pool grows to 7 threads and is then reused by smaller calls
      const Ran ran = run_once(threads);
      REQUIRE(ran.indices == iota(threads));
      REQUIRE(ran.threads.size() == static_cast<std::size_t>(threads));
      REQUIRE(ran.caller_was_worker_0);
    }
  CHECK(idle_pool_threads() >= 7);  // parked between calls
}

TEST_CASE("run_workers: the first exception by worker index is rethrown and stop is set for the others",
          "[parallel]") {
  for (int round = 0; round < 20; ++round) {
    std::atomic<bool> stop{false};
    std::atomic<int> finished{0};
    try {
      run_workers(4, stop, [&](int t) {
        if (t == 1 || t == 3) throw std::runtime_error(t == 1 ? "worker 1" : "worker 3");
        ++finished;
      });
      FAIL("no exception");
    } catch (const std::runtime_error& e) {
      CHECK(std::string(e.what()) == "worker 1");
    }
    CHECK(stop);
    CHECK(finished == 2);
  }
  // The pool is usable after a throwing call.
  CHECK(run_once(4).indices == iota(4));
}

TEST_CASE("run_workers: nested calls and calls from several threads at once all complete", "[parallel]") {
  std::atomic<int> inner_runs{0};
  std::atomic<bool> stop{false};
  run_workers(3, stop, [&](int) {
    std::atomic<bool> inner_stop{false};
    run_workers(2, inner_stop, [&](int) { ++inner_runs; });  // the pool is busy: threads of its own
  });
  CHECK(inner_runs == 6);

  std::vector<std::thread> callers;
  std::vector<int> ok(6, 0);
  for (int c = 0; c < 6; ++c)
    callers.emplace_back([&, c] {
      bool all = true;
      for (int k = 0; k < 30; ++k) all = all && run_once(2 + c % 3).indices == iota(2 + c % 3);
      ok[static_cast<std::size_t>(c)] = all ? 1 : 0;
    });
  for (auto& t : callers) t.join();
  CHECK(ok == std::vector<int>(6, 1));
}

#if !defined(__SANITIZE_THREAD__)  // TSan does not support new threads in the child of a multi-threaded fork
TEST_CASE("run_workers: a forked child runs workers on a pool of its own", "[parallel]") {
  REQUIRE(run_once(3).indices == iota(3));  // the parent's pool has threads
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {  // the parent's pool threads do not exist here: a call must not wait for them
    const Ran ran = run_once(3);
    ::_exit(ran.indices == iota(3) && ran.threads.size() == 3 ? 0 : 1);
  }
  int status = 0;
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
}
#endif
