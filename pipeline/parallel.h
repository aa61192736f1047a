#pragma once
// The one thread pool pattern of psmesh: a fixed number of workers, each given its index, exceptions carried back to
// the caller. Work splitting stays with the caller, so results can be made independent of the thread count.
#include <algorithm>
#include <atomic>
#include <cstdint>
#include <exception>
#include <thread>
#include <vector>

namespace psm {

//! `requested` threads (0 = hardware concurrency), at most `work_items`, at least 1.
inline int resolve_threads(int requested, std::int64_t work_items) {
  int t = requested > 0 ? requested : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return static_cast<int>(std::max<std::int64_t>(1, std::min<std::int64_t>(t, work_items)));
}

//! Runs worker(t) for t = 0 .. threads-1 (on the calling thread when threads == 1) and joins them. A worker that
//! throws sets `stop` (so the others can end early) and the first exception, by worker index, is rethrown.
template <class Fn>
void run_workers(int threads, std::atomic<bool>& stop, const Fn& worker) {
  std::vector<std::exception_ptr> errors(static_cast<std::size_t>(threads));
  auto guarded = [&](int t) {
    try {
      worker(t);
    } catch (...) {
      errors[static_cast<std::size_t>(t)] = std::current_exception();
      stop = true;
    }
  };
  if (threads == 1) {
    guarded(0);
  } else {
    std::vector<std::thread> pool;
    pool.reserve(static_cast<std::size_t>(threads));
    for (int t = 0; t < threads; ++t) pool.emplace_back(guarded, t);
    for (auto& th : pool) th.join();
  }
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace psm
