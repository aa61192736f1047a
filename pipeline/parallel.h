#pragma once
// The one thread pool pattern of psmesh: a fixed number of workers, each given its index, exceptions carried back to
// the caller. Work splitting stays with the caller, so results can be made independent of the thread count.
//
// The workers run on a process-wide pool of parked threads (the calling thread is worker 0), not on threads created
// per call: a deformation iteration makes about a dozen parallel calls, and on the 2-core development VM creating and
// joining two threads cost ~85 us per call, and the fresh threads started with cold caches (bench_deform, 2 threads,
// together with the guard's kept grid, interleaved runs: 0.948 / 0.951 -> 0.877 / 0.867 s). A call made while the
// pool is busy (from inside a worker, or from another thread at the same time) falls back to threads of its own, so
// nesting never waits on itself. A forked child starts with a new, empty pool (its parent's threads do not exist in
// it).
#include <pthread.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace psm {

//! `requested` threads (0 = hardware concurrency), at most `work_items`, at least 1.
inline int resolve_threads(int requested, std::int64_t work_items) {
  int t = requested > 0 ? requested : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return static_cast<int>(std::max<std::int64_t>(1, std::min<std::int64_t>(t, work_items)));
}

namespace detail {

//! Parked threads that run worker indices 1 .. n-1 of one call at a time. Never destroyed (a static's destructor could
//! otherwise run while another static's destructor still calls run_workers); its threads are detached and parked on a
//! condition variable, holding no lock, when the process exits.
class WorkerPool {
 public:
  using Task = void (*)(const void* context, int worker);

  //! The process's pool (a new one in a forked child: the child handler drops the parent's, whose lock may be held).
  static WorkerPool& instance() {
    static std::once_flag registered;
    std::call_once(registered, [] {
      ::pthread_atfork(nullptr, nullptr, [] { current().store(nullptr, std::memory_order_relaxed); });
    });
    WorkerPool* p = current().load(std::memory_order_acquire);
    if (p == nullptr) {  // the first callers race: one pool wins, the others' (threadless) are deleted
      auto* fresh = new WorkerPool;
      if (current().compare_exchange_strong(p, fresh, std::memory_order_acq_rel))
        p = fresh;
      else
        delete fresh;
    }
    return *p;
  }

  //! Runs task(context, t) for t in [0, n): 0 on the calling thread, the others on pool threads, and returns once all
  //! have finished. Returns false without running anything when the pool is busy with another call.
  bool run(int n, Task task, const void* context) {
    bool expected = false;
    if (!busy_.compare_exchange_strong(expected, true, std::memory_order_acquire)) return false;
    {
      std::lock_guard lock(mutex_);
      while (static_cast<int>(threads_) < n - 1) {
        std::thread([this, id = static_cast<int>(threads_) + 1, seen = generation_] { park(id, seen); }).detach();
        ++threads_;
      }
      task_ = task;
      context_ = context;
      workers_ = n;
      remaining_ = n - 1;
      ++generation_;
    }
    work_.notify_all();
    task(context, 0);
    {
      std::unique_lock lock(mutex_);
      done_.wait(lock, [&] { return remaining_ == 0; });
    }
    busy_.store(false, std::memory_order_release);
    return true;
  }

  //! Pool threads, when no call is running (they then wait on the condition variable and hold no lock); 0 while busy.
  int idle_threads() const {
    if (busy_.load(std::memory_order_acquire)) return 0;
    std::lock_guard lock(mutex_);
    return static_cast<int>(threads_);
  }

  static std::atomic<WorkerPool*>& current() {
    static std::atomic<WorkerPool*> pool{nullptr};
    return pool;
  }

 private:
  WorkerPool() = default;

  void park(int id, std::uint64_t seen) {
    std::unique_lock lock(mutex_);
    for (;;) {
      work_.wait(lock, [&] { return generation_ != seen; });
      seen = generation_;
      if (id >= workers_) continue;  // not needed by this call
      const Task task = task_;
      const void* context = context_;
      lock.unlock();
      task(context, id);
      lock.lock();
      if (--remaining_ == 0) done_.notify_one();
    }
  }

  std::atomic<bool> busy_{false};
  mutable std::mutex mutex_;
  std::condition_variable work_, done_;
  std::size_t threads_ = 0;
  Task task_ = nullptr;
  const void* context_ = nullptr;
  int workers_ = 0, remaining_ = 0;
  std::uint64_t generation_ = 0;
};

}  // namespace detail

//! Threads of the worker pool that are parked (see the header comment): callers that count the process's threads
//! before a fork can leave these out, as they hold no lock.
inline int idle_pool_threads() {
  detail::WorkerPool* p = detail::WorkerPool::current().load(std::memory_order_acquire);
  return p ? p->idle_threads() : 0;
}

//! Runs worker(t) for t = 0 .. threads-1 (on the calling thread when threads == 1; else the calling thread runs worker
//! 0 and the pool the others) and returns when all have finished. A worker that throws sets `stop` (so the others can
//! end early) and the first exception, by worker index, is rethrown.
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
  using Guarded = decltype(guarded);
  const detail::WorkerPool::Task task = [](const void* g, int t) { (*static_cast<const Guarded*>(g))(t); };
  if (threads == 1) {
    guarded(0);
  } else if (!detail::WorkerPool::instance().run(threads, task, &guarded)) {
    std::vector<std::thread> pool;
    pool.reserve(static_cast<std::size_t>(threads));
    for (int t = 0; t < threads; ++t) pool.emplace_back(guarded, t);
    for (auto& th : pool) th.join();
  }
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace psm
